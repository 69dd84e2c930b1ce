"""Free-space lookup: model points seen against the background are pulled back onto the user."""

import numpy as np


class FreeSpace:
    """The user's silhouette on a camera grid, its depth, and the depth of everything else."""

    def __init__(self, camera, z, user_mask, max_user_pixels=600):
        self.camera = camera
        self.z = z
        vv, uu = np.nonzero(user_mask)
        if len(uu) > max_user_pixels:
            pick = np.linspace(0, len(uu) - 1, max_user_pixels).astype(np.int64)
            uu, vv = uu[pick], vv[pick]
        self.uv = np.stack([uu, vv], 1).astype(np.float64)
        self._uv2 = np.einsum("ij,ij->i", self.uv, self.uv)
        self._uv_t = np.ascontiguousarray(self.uv.T)
        self._z = np.ascontiguousarray(z).ravel()               # looked up by flat pixel index
        self._on = np.ascontiguousarray(user_mask).ravel()


class Pulls:
    """Free-space targets for the axis samples of several fits (one FreeSpace or None each):
    a sample stays where it is where allowed, else goes to the nearest allowed point. Fits on
    one depth frame are looked up together."""

    def __init__(self, frames, radii, tol=0.03):
        self.radii = radii                  # (B, S): each sample's capsule radius
        self.tol = tol
        groups = {}
        for b, f in enumerate(frames):
            if f is not None and len(f.uv):   # no silhouette: nothing to pull towards
                groups.setdefault((id(f.z), f.camera), []).append(b)
        self.groups = [(np.array(idx), [frames[b] for b in idx], np.stack([frames[b]._on for b in idx]))
                       for idx in groups.values()]

    def targets(self, s):
        """Targets (B, S, 3) for the fits' axis samples s (B, S, 3)."""
        if len(self.groups) == 1 and len(self.groups[0][0]) == len(s):      # the usual case
            _, frames, on = self.groups[0]
            return self._pull(s, self.radii.ravel(), frames, on)
        out = s.copy()
        for idx, frames, on in self.groups:
            out[idx] = self._pull(s[idx], self.radii[idx].ravel(), frames, on)
        return out

    def _pull(self, s, r, frames, on):
        nb, ns = s.shape[:2]
        cam, zf = frames[0].camera, frames[0]._z
        target = s.reshape(-1, 3).copy()
        sz = target[:, 2].copy()
        uv = np.empty((len(target), 2))
        uv[:, 0] = cam.cx - cam.fx * target[:, 0] / sz
        uv[:, 1] = cam.cy - cam.fy * target[:, 1] / sz
        ui, vi = np.rint(uv).astype(np.int64).T
        # (unsigned: a negative index is out of range too)
        k = np.flatnonzero((ui.view(np.uint64) < cam.width) & (vi.view(np.uint64) < cam.height) & (sz > 0.3))
        if not len(k):
            return target.reshape(s.shape)
        pix = vi[k] * cam.width + ui[k]
        zo = zf[pix]
        on_user = on.ravel()[k // ns * on.shape[1] + pix]
        sk = sz[k]
        # seen through: the pixel shows something well behind the model point and not the user
        kb = k[~on_user & (zo > sk + 0.12)]
        if len(kb):
            # the nearest silhouette pixel (|uv|^2 - 2 uv.p: the point's own |p|^2 orders nothing)
            nearest = np.empty((len(kb), 2))
            fit = kb // ns
            for b, f in enumerate(frames):
                sel = fit == b if nb > 1 else slice(None)
                if nb == 1 or sel.any():
                    nearest[sel] = f.uv[np.argmin(f._uv2[None] - 2.0 * (uv[kb[sel]] @ f._uv_t), 1)]
            zb = sz[kb]
            target[kb, 0] = -(nearest[:, 0] - cam.cx) / cam.fx * zb
            target[kb, 1] = -(nearest[:, 1] - cam.cy) / cam.fy * zb
        # in front of the observed surface of the user by more than its radius
        rk = r[k]
        front = on_user & (zo > 0) & (sk - rk < zo - self.tol) & (sk + rk < zo + 0.3)
        kf = k[front]
        if len(kf):
            target[kf, 2] = zo[front] - self.tol + rk[front]
        return target.reshape(s.shape)
