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
        self._uv_t = np.ascontiguousarray(self.uv.T)
        self._z = np.ascontiguousarray(z).ravel()               # looked up by flat pixel index
        self._on = np.ascontiguousarray(user_mask).ravel()
        self._radii = (None, None)

    def lookup(self, s, radii, tol=0.03):
        """Targets (S, 3) for axis samples s: themselves where allowed, else the nearest allowed point."""
        cam = self.camera
        target = s.copy()
        if self._radii[0] is not radii:                          # one fit asks with the same radii
            self._radii = (radii, np.repeat(radii, len(FS_T)))
        r = self._radii[1]
        sz = s[:, 2]
        uv = np.empty((len(s), 2))
        uv[:, 0] = cam.cx - cam.fx * s[:, 0] / sz
        uv[:, 1] = cam.cy - cam.fy * s[:, 1] / sz
        ui, vi = np.rint(uv).astype(np.int64).T
        # (unsigned: a negative index is out of range too)
        k = np.flatnonzero((ui.view(np.uint64) < cam.width) & (vi.view(np.uint64) < cam.height) & (sz > 0.3))
        if not len(k) or not len(self.uv):
            return target, None
        pix = vi[k] * cam.width + ui[k]
        zo = self._z[pix]
        on_user = self._on[pix]
        sk = sz[k]
        # seen through: the pixel shows something well behind the model point and not the user
        kb = k[~on_user & (zo > sk + 0.12)]
        if len(kb):
            # the nearest silhouette pixel (|uv|^2 - 2 uv.p: the point's own |p|^2 orders nothing)
            nearest = self.uv[np.argmin(self._uv2[None] - 2.0 * (uv[kb] @ self._uv_t), 1)]
            zb = sz[kb]
            target[kb, 0] = -(nearest[:, 0] - cam.cx) / cam.fx * zb
            target[kb, 1] = -(nearest[:, 1] - cam.cy) / cam.fy * zb
        # in front of the observed surface of the user by more than its radius
        rk = r[k]
        front = on_user & (zo > 0) & (sk - rk < zo - tol) & (sk + rk < zo + 0.3)
        kf = k[front]
        if len(kf):
            target[kf, 2] = zo[front] - tol + rk[front]
        return target, None
