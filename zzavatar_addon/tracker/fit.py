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


def closest_on_capsules(q, x, qq=None, work=None, q1=None):
    """Per point: parameter t (C, N) of the closest point on every capsule axis, and the
    distances (C, N) to those axes (by matrix products: no (C, N, 3) temporaries; capsules
    first, so that each capsule's row is one contiguous run for numpy's loops).
    qq: the points' squared norms (N,), when the caller has them; work: a (4 C, N) array to
    compute in (the results are views of it), so that a fit's iterations allocate nothing;
    q1: the points as (4, N) rows x, y, z, 1, when the caller has them."""
    c = len(CAP_A)
    if work is None:
        work = np.empty((4 * c, len(q)))
    if q1 is None:
        q1 = np.vstack([q.T, np.ones(len(q))])
    if qq is None:
        qq = np.einsum("ij,ij->i", q, q)
    a = x[CAP_A]
    ab = x[CAP_B] - a
    ab2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)[:, None]
    # one product gives (q - a) . ab and |q - a|^2 - |q|^2 = -2 a . q + |a|^2
    coef = np.empty((2 * c, 4))
    coef[:c, :3] = ab
    coef[:c, 3] = -np.einsum("ij,ij->i", a, ab)
    coef[c:, :3] = -2.0 * a
    coef[c:, 3] = np.einsum("ij,ij->i", a, a)
    prod = np.matmul(coef, q1, out=work[:2 * c])
    qab = prod[:c]
    t = np.divide(qab, ab2, out=work[2 * c:3 * c])
    np.clip(t, 0.0, 1.0, out=t)
    # |q - a|^2 - t (2 (q - a) . ab - t |ab|^2), in place
    d2 = prod[c:]
    d2 += qq
    u = np.multiply(t, ab2, out=work[3 * c:])
    u -= qab
    u -= qab
    u *= t
    d2 += u
    np.maximum(d2, 0.0, out=d2)
    return t, np.sqrt(d2, out=d2)


_EYE3 = np.eye(3)
_DIAG = np.arange(N_FIT * 3) * (N_FIT * 3 + 1)          # flat indices of a (63, 63) diagonal
# the free-space rows' Jacobian (S*3, 63) at unit weight: fixed, as the samples sit at fixed t
_FS_J = np.zeros((len(FS_T), 3, N_FIT, 3))
_FS_J[np.arange(len(FS_T)), :, FS_A] += (1 - FS_T)[:, None, None] * _EYE3
_FS_J[np.arange(len(FS_T)), :, FS_B] += FS_T[:, None, None] * _EYE3
# n n^T has six distinct entries; _SYM[r][s] is the one at (r, s)
_I6, _J6 = np.array([0, 0, 0, 1, 1, 2]), np.array([0, 1, 2, 1, 2, 2])
_SYM = ((0, 1, 2), (1, 3, 4), (2, 4, 5))


def _scatter():
    """Where each capsule's sums (see _data_normal) go in the flat (63 * 63 + 63) normal
    equations: (source column, destination) pairs, for one np.bincount."""
    src, dst = [], []
    n = N_FIT * 3
    for c, (a, b) in enumerate(zip(CAP_A.tolist(), CAP_B.tolist())):
        for blk, i, j in ((0, a, a), (1, a, b), (1, b, a), (2, b, b)):
            for r in range(3):
                for s in range(3):
                    src.append((blk * 6 + _SYM[r][s]) * len(CAP_A) + c)
                    dst.append((3 * i + r) * n + 3 * j + s)
        for blk, i in ((0, a), (1, b)):
            for r in range(3):
                src.append((18 + blk * 3 + r) * len(CAP_A) + c)
                dst.append(n * n + 3 * i + r)
    return np.array(src), np.array(dst)


_SRC, _DST = _scatter()


def _data_normal(k, t, nrm, w, d, rows, one_hot):
    """The data rows' share of the normal equations (J^T J, J^T r), summed per capsule: a
    point's row holds -w (1 - t) n at the capsule's first joint and -w t n at its second
    (nrm: the normals as (3, N); rows (24, N) and one_hot (N, C) zeros: work arrays)."""
    n = len(k)
    ww = w * w
    o = nrm[_I6] * nrm[_J6]                                 # (6, N): n n^T's distinct entries
    o *= ww
    s = 1.0 - t
    np.multiply(np.stack([s * s, s * t, t * t])[:, None], o[None], out=rows[:18].reshape(3, 6, n))
    np.multiply((np.stack([s, t]) * (-ww * d))[:, None], nrm[None], out=rows[18:].reshape(2, 3, n))
    ar = np.arange(n)
    one_hot[ar, k] = 1.0
    per = rows @ one_hot                                    # (24, C) sums per capsule
    one_hot[ar, k] = 0.0
    m = N_FIT * 3
    out = np.bincount(_DST, weights=per.ravel()[_SRC], minlength=m * m + m)
    return out[:m * m].reshape(m, m), out[m * m:]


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
    q1 = np.vstack([q.T, np.ones(n)])                     # (4, N): x, y, z, 1
    qt = q1[:3]
    work, rows, one_hot = np.empty((4 * len(CAP_A), n)), np.empty((24, n)), np.zeros((n, len(CAP_A)))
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
        t, sd = closest_on_capsules(q, x, qq, work, q1)
        sd -= radii[:, None]
        k = np.argmin(np.abs(sd, out=work[3 * len(CAP_A):]), 0)
        d = sd[k, ar]
        inl = np.abs(d) < params.data_outlier
        tt = t[k, ar]
        xt = np.ascontiguousarray(x.T)
        xa = xt.take(CAP_A[k], 1)
        nrm = xt.take(CAP_B[k], 1)
        nrm -= xa
        nrm *= tt
        nrm += xa
        np.subtract(qt, nrm, out=nrm)                       # q - its closest axis point (3, N)
        nrm /= np.maximum(np.sqrt(np.einsum("ij,ij->j", nrm, nrm)), 1e-9)
        wr = 1.0 / np.sqrt(1.0 + (d / params.data_sigma) ** 2)
        wr = np.where(inl, wr, 0.0) / params.data_sigma
        H_data, g_data = _data_normal(k, tt, nrm, wr, d, rows, one_hot)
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
        # knees bend backwards only, elbows and knees cannot fold completely, feet point
        # forward: a few rows, reckoned on Python floats (numpy's call costs dominate for 3-vectors)
        joint_J, joint_r = _joint_rows(x.tolist(), params)
        rows_J.append(joint_J)
        rows_r.append(joint_r)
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
    _, sd = closest_on_capsules(q, x, qq, work, q1)
    sd -= radii[:, None]
    k = np.argmin(np.abs(sd, out=work[3 * len(CAP_A):]), 0)
    d = sd[k, ar]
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


def _joint_rows(xl, params):
    """The knee, fold and foot rows (K, 63) and residuals (K,) at joints xl (21 lists of 3)."""
    rows, res = [], []
    lx, ly, lz = _sub(xl[F["HIP_LEFT"]], xl[F["HIP_RIGHT"]])
    ux, uy, uz = _sub(xl[F["ROOT"]], xl[F["WAIST"]])
    fwd = _unit((ly * uz - lz * uy, lz * ux - lx * uz, lx * uy - ly * ux))
    # knees bend backwards only (forward = the pelvis's facing direction)
    for h, kn, an in KNEES:
        off = [k - 0.5 * (a + b) for k, a, b in zip(xl[kn], xl[h], xl[an])]
        g = _dot(fwd, off)                  # > 0: knee bent forward (allowed)
        if g < 0:
            rows.append(((kn, fwd, 1.0 / params.knee_sigma), (h, fwd, -0.5 / params.knee_sigma),
                         (an, fwd, -0.5 / params.knee_sigma)))
            res.append(g / params.knee_sigma)
    # elbows and knees cannot fold completely: a minimum root-to-end distance per limb
    for (ra, mi, en), fold in _FOLDS:
        v = _sub(xl[en], xl[ra])
        dist_re = math.sqrt(_dot(v, v))
        dmin = fold * (math.dist(xl[mi], xl[ra]) + math.dist(xl[en], xl[mi]))
        if dist_re < dmin:
            u = [c / max(dist_re, 1e-9) for c in v]
            rows.append(((en, u, 1.0 / params.knee_sigma), (ra, u, -1.0 / params.knee_sigma)))
            res.append((dist_re - dmin) / params.knee_sigma)
    # feet point forward, not sideways
    left = _unit((lx, ly, lz))
    for an, ft in FEET:
        rows.append(((ft, left, 1.0 / params.foot_sigma), (an, left, -1.0 / params.foot_sigma)))
        res.append(_dot(left, _sub(xl[ft], xl[an])) / params.foot_sigma)
    out = np.zeros((len(rows), N_FIT * 3))
    for i, row in enumerate(rows):
        for j, vec, w in row:
            out[i, 3 * j:3 * j + 3] = [c * w for c in vec]
    return out, np.array(res)


def _sub(a, b):
    return a[0] - b[0], a[1] - b[1], a[2] - b[2]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _unit(v):
    n = max(math.sqrt(_dot(v, v)), 1e-9)
    return v[0] / n, v[1] / n, v[2] / n
