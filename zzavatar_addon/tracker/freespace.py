"""Free-space lookup: model points seen against the background are pulled back onto the user."""

import numpy as np

from .fit import FS_T


class FreeSpace:
    """The user's silhouette on a camera grid, its depth, and the depth of everything else."""

    def __init__(self, camera, z, user_mask, max_user_pixels=600, rng=None):
        self.camera = camera
        self.z = z
        self.mask = user_mask
        vv, uu = np.nonzero(user_mask)
        if len(uu) > max_user_pixels:
            pick = np.linspace(0, len(uu) - 1, max_user_pixels).astype(np.int64)
            uu, vv = uu[pick], vv[pick]
        self.uv = np.stack([uu, vv], 1).astype(np.float64)
        self._uv2 = np.einsum("ij,ij->i", self.uv, self.uv)

    def lookup(self, s, radii, tol=0.03):
        """Targets (S, 3) for axis samples s: themselves where allowed, else the nearest allowed point."""
        cam = self.camera
        target = s.copy()
        r = np.repeat(radii, len(FS_T))
        sz = s[:, 2]
        u = cam.cx - cam.fx * s[:, 0] / sz
        v = cam.cy - cam.fy * s[:, 1] / sz
        ui = np.rint(u).astype(np.int64)
        vi = np.rint(v).astype(np.int64)
        inside = (ui >= 0) & (ui < cam.width) & (vi >= 0) & (vi < cam.height) & (sz > 0.3)
        if not inside.any() or not len(self.uv):
            return target, None
        k = np.flatnonzero(inside)
        zo = self.z[vi[k], ui[k]]
        on_user = self.mask[vi[k], ui[k]]
        sk = sz[k]
        # seen through: the pixel shows something well behind the model point and not the user
        behind = ~on_user & (zo > sk + 0.12)
        if behind.any():
            kb = k[behind]
            # the nearest silhouette pixel (|uv|^2 - 2 uv.p: the point's own |p|^2 orders nothing)
            p = np.stack([u[kb], v[kb]], 1)
            nearest = self.uv[np.argmin(self._uv2[None] - 2.0 * (p @ self.uv.T), 1)]
            zb = sz[kb]
            target[kb, 0] = -(nearest[:, 0] - cam.cx) / cam.fx * zb
            target[kb, 1] = -(nearest[:, 1] - cam.cy) / cam.fy * zb
        # in front of the observed surface of the user by more than its radius
        rk = r[k]
        front = on_user & (zo > 0) & (sk - rk < zo - tol) & (sk + rk < zo + 0.3)
        if front.any():
            kf = k[front]
            target[kf, 2] = zo[front] - tol + r[kf]
        return target, None
