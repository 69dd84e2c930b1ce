"""Gauss-Newton fit of the capsule body to the user's points, started from a predicted pose."""

import math

import numpy as np

from .body import CAP_A, CAP_B, F, PAIR_A, PAIR_B, PAIR_KIND

N_FIT = len(F)
KNEES = [(F[f"HIP_{s}"], F[f"KNEE_{s}"], F[f"ANKLE_{s}"]) for s in ("LEFT", "RIGHT")]
FEET = [(F[f"ANKLE_{s}"], F[f"FOOT_{s}"]) for s in ("LEFT", "RIGHT")]
ELBOWS = [(F[f"SHOULDER_{s}"], F[f"ELBOW_{s}"], F[f"WRIST_{s}"]) for s in ("LEFT", "RIGHT")]
_FOLDS = ((ELBOWS[0], 0.55), (ELBOWS[1], 0.55), (KNEES[0], 0.5), (KNEES[1], 0.5))
# free-space samples: (joint a, joint b, t) along every capsule axis
_T = np.array([0.0, 0.5, 1.0])
FS_A = np.repeat(CAP_A, len(_T))
FS_B = np.repeat(CAP_B, len(_T))
FS_T = np.tile(_T, len(CAP_A))


def closest_on_capsules(q, x, qq=None):
    """Per point: parameter t (N, C) of the closest point on every capsule axis, and the
    distances (N, C) to those axes (by matrix products: no (N, C, 3) temporaries).
    qq: the points' squared norms (N,), when the caller has them."""
    a = x[CAP_A]
    ab = x[CAP_B] - a
    ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    qab = q @ ab.T - np.einsum("ij,ij->i", a, ab)          # (q - a) . ab
    t = np.clip(qab / ab2, 0.0, 1.0)
    if qq is None:
        qq = np.einsum("ij,ij->i", q, q)
    qa2 = qq[:, None] - 2.0 * (q @ a.T) + np.einsum("ij,ij->i", a, a)
    d2 = qa2 - t * (2.0 * qab - t * ab2)
    return t, np.sqrt(np.maximum(d2, 0.0))


_ONE_HOT = np.eye(len(CAP_A))
_EYE3 = np.eye(3)
_DIAG = np.arange(N_FIT * 3) * (N_FIT * 3 + 1)          # flat indices of a (63, 63) diagonal
# the free-space rows' Jacobian (S*3, 63) at unit weight: fixed, as the samples sit at fixed t
_FS_J = np.zeros((len(FS_T), 3, N_FIT, 3))
_FS_J[np.arange(len(FS_T)), :, FS_A] += (1 - FS_T)[:, None, None] * _EYE3
_FS_J[np.arange(len(FS_T)), :, FS_B] += FS_T[:, None, None] * _EYE3


def _data_normal(k, t, nrm, w, d):
    """The data rows' share of the normal equations (J^T J, J^T r), summed per capsule: a
    point's row holds -w (1 - t) n at the capsule's first joint and -w t n at its second."""
    m = _ONE_HOT[k]                                         # (N, C) which capsule
    o = (nrm[:, :, None] * nrm[:, None, :]).reshape(-1, 9) * (w * w)[:, None]
    per = m.T @ np.concatenate([o * ((1 - t) ** 2)[:, None], o * ((1 - t) * t)[:, None],
                                o * (t * t)[:, None], nrm * (-(w * w) * d * (1 - t))[:, None],
                                nrm * (-(w * w) * d * t)[:, None]], 1)
    aa, ab, bb = (per[:, 9 * i:9 * i + 9].reshape(-1, 3, 3) for i in range(3))
    H = np.zeros((N_FIT, N_FIT, 3, 3))
    np.add.at(H, (CAP_A, CAP_A), aa)
    np.add.at(H, (CAP_A, CAP_B), ab)
    np.add.at(H, (CAP_B, CAP_A), np.swapaxes(ab, 1, 2))
    np.add.at(H, (CAP_B, CAP_B), bb)
    g = np.zeros((N_FIT, 3))
    np.add.at(g, CAP_A, per[:, 27:30])
    np.add.at(g, CAP_B, per[:, 30:33])
    return H.transpose(0, 2, 1, 3).reshape(N_FIT * 3, N_FIT * 3), g.ravel()


class FitParams:
    """Weights (1 / standard deviation, metres) and settings of the fit."""

    data_sigma = 0.02
    data_outlier = 0.12
    length_sigma = 0.004
    rigid_sigma = 0.01
    soft_sigma = 0.04
    foot_sigma = 0.03
    temporal_sigma = 0.06
    freespace_sigma = 0.03
    knee_sigma = 0.01
    iterations = 5
    damping = 1e-3


def fit_pose(x0, q, shape, prior, params=FitParams, frame=None, iterations=None,
             length_scale=1.0, targets=None):
    """Refine joints x0 (21, 3) to the points q (N, 3); returns joints, per-capsule support, stats.

    frame: a FreeSpace (silhouette lookup) or None; prior: predicted joints (21, 3) or None;
    targets: (joint indices (K,), positions (K, 3), sigmas (K,) m) the joints are drawn to
    (the body parts found in this frame), or None."""
    x = x0.copy()
    iters = params.iterations if iterations is None else iterations
    n = len(q)
    ar = np.arange(n)
    qq = np.einsum("ij,ij->i", q, q)
    lengths = shape.lengths
    radii = shape.radii
    lw = 1.0 / (np.array([params.length_sigma, params.rigid_sigma, params.soft_sigma])[PAIR_KIND]
                * length_scale)
    m = len(PAIR_A)
    rows_m = np.arange(m)
    fs_w = 1.0 / params.freespace_sigma
    fs_J = (_FS_J * fs_w).reshape(len(FS_T), 3, N_FIT * 3)
    if targets is not None and len(targets[0]):
        ti, tp, ts = targets
        kt = len(ti)
        Jt = np.zeros((kt, 3, N_FIT, 3))
        Jt[np.arange(kt), :, ti] = _EYE3[None] / ts[:, None, None]
        Jt = Jt.reshape(kt * 3, -1)
    else:
        ti = None
    stats = {}
    for it in range(iters):
        rows_J, rows_r = [], []
        # data term: every point to its nearest capsule surface (robust Cauchy weights)
        t, dist = closest_on_capsules(q, x, qq)
        sd = dist - radii[None]
        k = np.argmin(np.abs(sd), 1)
        d = sd[ar, k]
        inl = np.abs(d) < params.data_outlier
        tt = t[ar, k]
        xa = x[CAP_A[k]]
        cc = xa + tt[:, None] * (x[CAP_B[k]] - xa)
        nrm = q - cc
        nrm /= np.maximum(np.sqrt(np.einsum("ij,ij->i", nrm, nrm)), 1e-9)[:, None]
        wr = 1.0 / np.sqrt(1.0 + (d / params.data_sigma) ** 2)
        wr = np.where(inl, wr, 0.0) / params.data_sigma
        H_data, g_data = _data_normal(k, tt, nrm, wr, d)
        # pair distances (bones and rigid blocks)
        v = x[PAIR_B] - x[PAIR_A]
        ln = np.sqrt(np.einsum("ij,ij->i", v, v))
        u = v * (lw / np.maximum(ln, 1e-9))[:, None]
        Jp = np.zeros((m, N_FIT, 3))
        Jp[rows_m, PAIR_B] += u
        Jp[rows_m, PAIR_A] -= u
        rows_J.append(Jp.reshape(m, -1))
        rows_r.append((ln - lengths) * lw)
        # body parts found in this frame
        if ti is not None:
            rows_J.append(Jt)
            rows_r.append(((x[ti] - tp) / ts[:, None]).ravel())
        # temporal prior (its rows are the identity: added to H and g directly below)
        # knees bend backwards only (forward = the pelvis's facing direction)
        fwd = _forward(x)
        for h, kn, an in KNEES:
            mid = 0.5 * (x[h] + x[an])
            g = fwd @ (x[kn] - mid)         # > 0: knee bent forward (allowed)
            if g < 0:
                Jk = np.zeros((N_FIT, 3))
                Jk[kn] = fwd
                Jk[h] = -0.5 * fwd
                Jk[an] = -0.5 * fwd
                rows_J.append(Jk.reshape(1, -1) / params.knee_sigma)
                rows_r.append(np.array([g / params.knee_sigma]))
        # elbows and knees cannot fold completely: a minimum root-to-end distance per limb
        for (ra, mi, en), fold in _FOLDS:
            v = x[en] - x[ra]
            dist_re = _norm(v)
            dmin = fold * (_norm(x[mi] - x[ra]) + _norm(x[en] - x[mi]))
            if dist_re < dmin:
                u = v / max(dist_re, 1e-9)
                Jl = np.zeros((N_FIT, 3))
                Jl[en] = u
                Jl[ra] = -u
                rows_J.append(Jl.reshape(1, -1) / params.knee_sigma)
                rows_r.append(np.array([(dist_re - dmin) / params.knee_sigma]))
        # feet point forward, not sideways
        left = x[F["HIP_LEFT"]] - x[F["HIP_RIGHT"]]
        left /= max(_norm(left), 1e-9)
        for an, ft in FEET:
            Jf = np.zeros((N_FIT, 3))
            Jf[ft] = left
            Jf[an] = -left
            rows_J.append(Jf.reshape(1, -1) / params.foot_sigma)
            rows_r.append(np.array([left @ (x[ft] - x[an]) / params.foot_sigma]))
        # free space: axis samples must project onto the user and not in front of the surface
        if frame is not None:
            s = (1 - FS_T)[:, None] * x[FS_A] + FS_T[:, None] * x[FS_B]
            target, wz = frame.lookup(s, radii)
            res = s - target
            active = np.flatnonzero(np.any(res != 0, axis=1))
            if len(active):
                rows_J.append(fs_J[active].reshape(-1, N_FIT * 3))
                rows_r.append(res[active].ravel() * fs_w)
        J = np.concatenate(rows_J)
        r = np.concatenate(rows_r)
        H = J.T @ J + H_data
        g = J.T @ r + g_data
        if prior is not None:
            w2 = 1.0 / params.temporal_sigma ** 2
            H.flat[_DIAG] += w2
            g += (x - prior).ravel() * w2
        H.flat[_DIAG] += params.damping * (H.flat[_DIAG].mean() + 1.0)
        delta = np.linalg.solve(H, -g)
        step = delta.reshape(N_FIT, 3)
        mx = np.abs(step).max()
        if mx > 0.15:
            step *= 0.15 / mx
        x = x + step
    # final association for support and quality
    t, dist = closest_on_capsules(q, x, qq)
    sd = dist - radii[None]
    k = np.argmin(np.abs(sd), 1)
    d = sd[ar, k]
    inl = np.abs(d) < 0.05
    support = np.bincount(k[inl], minlength=len(CAP_A))
    stats["inlier_share"] = float(inl.mean()) if n else 0.0
    stats["rms"] = float(np.sqrt(np.mean(np.minimum(d, 0.1) ** 2))) if n else 1.0
    stats["assign"] = k
    stats["dist"] = d
    if frame is not None:
        s = (1 - FS_T)[:, None] * x[FS_A] + FS_T[:, None] * x[FS_B]
        target, _ = frame.lookup(s, radii)
        stats["outside"] = float(np.mean(np.linalg.norm(s - target, axis=1) > 0.05))
    return x, support, stats


def _forward(x):
    """Unit facing direction of the pelvis (toward the sensor when facing it)."""
    lx, ly, lz = (x[F["HIP_LEFT"]] - x[F["HIP_RIGHT"]]).tolist()
    ux, uy, uz = (x[F["ROOT"]] - x[F["WAIST"]]).tolist()
    f = np.array([ly * uz - lz * uy, lz * ux - lx * uz, lx * uy - ly * ux])
    return f / max(_norm(f), 1e-9)


def _norm(v):
    """Length of one 3-vector (np.linalg.norm's overhead is most of the time for one)."""
    a, b, c = v.tolist()
    return math.sqrt(a * a + b * b + c * c)
