"""Gauss-Newton fit of the capsule body to the user's points, started from a predicted pose."""

import math

import numpy as np

from .body import CAP_A, CAP_B, F, PAIR_A, PAIR_B, PAIR_KIND

N_FIT = len(F)
_HIP_L, _HIP_R, _ROOT, _WAIST = F["HIP_LEFT"], F["HIP_RIGHT"], F["ROOT"], F["WAIST"]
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
    # one product gives (q - a) . ab and |q - a|^2 - |q|^2 = -2 a . q + |a|^2
    coef = np.empty((2 * c, 4))
    coef[:c, :3] = ab
    coef[c:, :3] = a
    prods = coef[:, :3] * np.concatenate([a, a])            # a . ab, |a|^2 by rows
    coef[:c, 3] = -prods[:c].sum(1)
    coef[c:, 3] = prods[c:].sum(1)
    coef[c:, :3] *= -2.0
    ab2 = np.maximum((ab * ab).sum(1), 1e-12)[:, None]
    prod = np.matmul(coef, q1, out=work[:2 * c])
    qab = prod[:c]
    t = np.divide(qab, ab2, out=work[2 * c:3 * c])
    np.minimum(np.maximum(t, 0.0, out=t), 1.0, out=t)     # np.clip's wrapper costs more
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


_M = N_FIT * 3                                          # unknowns: 21 joints x 3
_R3 = np.arange(3)
_DIAG = np.arange(_M) * (_M + 1)                        # flat indices of the (63, 63) diagonal
# n n^T has six distinct entries; _SYM[r][s] is the one at (r, s)
_I6, _J6 = np.array([0, 0, 0, 1, 1, 2]), np.array([0, 1, 2, 1, 2, 2])
_SYM = ((0, 1, 2), (1, 3, 4), (2, 4, 5))


def _scatter():
    """Where each capsule's sums (see _data_sums) go in the flat (63 * 63 + 63) normal
    equations: (source column, destination) pairs, for one np.bincount."""
    src, dst = [], []
    n = _M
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


def _blocks(i, j):
    """Flat indices (9,) of the 3x3 block (i, j) of the (63, 63) normal matrix."""
    return ((3 * i + _R3)[:, None] * _M + 3 * j + _R3[None]).ravel()


# a pair's row holds u at its joint b and -u at a: u u^T to the blocks (a, a) and (b, b), -u u^T
# to (a, b) and (b, a); r u to b's gradient and -r u to a's
_PAIR_DST = np.concatenate([np.concatenate([_blocks(a, a), _blocks(b, b), _blocks(a, b), _blocks(b, a),
                                            _M * _M + 3 * b + _R3, _M * _M + 3 * a + _R3])
                            for a, b in zip(PAIR_A.tolist(), PAIR_B.tolist())])
_PAIR_SIGN = np.repeat([1.0, 1.0, -1.0, -1.0], 9)
# a free-space sample's rows hold (1 - t) at its joint a and t at b (per axis): fixed values
_FS_DST = np.array([np.concatenate([(3 * a + _R3) * (_M + 1), (3 * b + _R3) * (_M + 1),
                                    (3 * a + _R3) * _M + 3 * b + _R3, (3 * b + _R3) * _M + 3 * a + _R3])
                    for a, b in zip(FS_A.tolist(), FS_B.tolist())])
_FS_VAL = np.repeat(np.stack([(1 - FS_T) ** 2, FS_T ** 2, (1 - FS_T) * FS_T, (1 - FS_T) * FS_T], 1), 3, axis=1)
_FS_GDST = _M * _M + np.stack([3 * FS_A[:, None] + _R3, 3 * FS_B[:, None] + _R3], 1)   # (S, 2, 3)
_FS_GW = np.stack([1 - FS_T, FS_T], 1)                                      # (S, 2)


def _data_sums(k, t, nrm, w, d, rows, one_hot):
    """The data rows' share of the normal equations (J^T J, J^T r), summed per capsule (24, C),
    for _SRC and _DST to scatter: a point's row holds -w (1 - t) n at the capsule's first joint
    and -w t n at its second (nrm: the normals as (3, N); rows (24, N) and one_hot (N, C)
    zeros: work arrays)."""
    n = len(k)
    ww = w * w
    o = nrm[_I6] * nrm[_J6]                                 # (6, N): n n^T's distinct entries
    o *= ww
    s = 1.0 - t
    np.multiply(np.stack([s * s, s * t, t * t])[:, None], o[None], out=rows[:18].reshape(3, 6, n))
    np.multiply((np.stack([s, t]) * (-ww * d))[:, None], nrm[None], out=rows[18:].reshape(2, 3, n))
    ar = np.arange(n)
    one_hot[ar, k] = 1.0
    per = rows @ one_hot
    one_hot[ar, k] = 0.0
    return per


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
    fs_w = 1.0 / params.freespace_sigma
    fixed_dst = np.concatenate([_DST, _PAIR_DST])
    diag_t = None
    if targets is not None and len(targets[0]):
        # a found part's rows are the identity over its sigma: the diagonal and the gradient only
        ti, tp, ts = targets
        diag_t = ((3 * ti)[:, None] + _R3).ravel()
        w_t = np.repeat(1.0 / ts ** 2, 3)
    stats = {}
    for it in range(iters):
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
        per = _data_sums(k, tt, nrm, wr, d, rows, one_hot)
        # pair distances (bones and rigid blocks)
        v = x[PAIR_B] - x[PAIR_A]
        ln = np.sqrt(np.einsum("ij,ij->i", v, v))
        u = v * (lw / np.maximum(ln, 1e-9))[:, None]
        ru = u * ((ln - lengths) * lw)[:, None]
        uu = (u[:, :, None] * u[:, None, :]).reshape(-1, 1, 9) * _PAIR_SIGN.reshape(1, 4, 9)
        weights = [per.ravel()[_SRC], np.concatenate([uu.reshape(-1, 36), ru, -ru], 1).ravel()]
        dst = [fixed_dst]
        # free space: axis samples must project onto the user and not in front of the surface
        if frame is not None:
            s = (1 - FS_T)[:, None] * x[FS_A] + FS_T[:, None] * x[FS_B]
            target, wz = frame.lookup(s, radii)
            res = s - target
            active = np.flatnonzero(np.any(res != 0, axis=1))
            if len(active):
                dst += [_FS_DST[active].ravel(), _FS_GDST[active].ravel()]
                weights += [(_FS_VAL[active] * fs_w ** 2).ravel(),
                            (_FS_GW[active][:, :, None] * (res[active] * fs_w ** 2)[:, None, :]).ravel()]
        out = np.bincount(np.concatenate(dst), weights=np.concatenate(weights), minlength=_M * _M + _M)
        H = out[:_M * _M].reshape(_M, _M)
        g = out[_M * _M:]
        # body parts found in this frame
        if diag_t is not None:
            H.flat[diag_t * (_M + 1)] += w_t
            g[diag_t] += ((x[ti] - tp) / ts[:, None] ** 2).ravel()
        # knees bend backwards only, elbows and knees cannot fold completely, feet point
        # forward: a few rows, reckoned on Python floats (numpy's call costs dominate for 3-vectors)
        joint_J, joint_r = _joint_rows(x.tolist(), params)
        H += joint_J.T @ joint_J
        g += joint_J.T @ joint_r
        # temporal prior (its rows are the identity)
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
    stats["assign"] = k
    stats["dist"] = d
    if frame is not None:
        s = (1 - FS_T)[:, None] * x[FS_A] + FS_T[:, None] * x[FS_B]
        target, _ = frame.lookup(s, radii)
        stats["outside"] = float(np.mean(np.linalg.norm(s - target, axis=1) > 0.05))
    return x, support, stats


def _joint_rows(xl, params):
    """The knee, fold and foot rows (K, 63) and residuals (K,) at joints xl (21 lists of 3)."""
    entries, res = [], []                 # per row: (joint, 3-vector, weight) triples
    hl, hr, root, waist = xl[_HIP_L], xl[_HIP_R], xl[_ROOT], xl[_WAIST]
    lx, ly, lz = hl[0] - hr[0], hl[1] - hr[1], hl[2] - hr[2]
    ux, uy, uz = root[0] - waist[0], root[1] - waist[1], root[2] - waist[2]
    fx, fy, fz = ly * uz - lz * uy, lz * ux - lx * uz, lx * uy - ly * ux
    n = max(math.sqrt(fx * fx + fy * fy + fz * fz), 1e-9)
    fwd = (fx / n, fy / n, fz / n)
    ks = 1.0 / params.knee_sigma
    # knees bend backwards only (forward = the pelvis's facing direction)
    for h, kn, an in KNEES:
        a, k, b = xl[h], xl[kn], xl[an]
        g = (fwd[0] * (k[0] - 0.5 * (a[0] + b[0])) + fwd[1] * (k[1] - 0.5 * (a[1] + b[1]))
             + fwd[2] * (k[2] - 0.5 * (a[2] + b[2])))        # > 0: knee bent forward (allowed)
        if g < 0:
            entries.append(((kn, fwd, ks), (h, fwd, -0.5 * ks), (an, fwd, -0.5 * ks)))
            res.append(g * ks)
    # elbows and knees cannot fold completely: a minimum root-to-end distance per limb
    for (ra, mi, en), fold in _FOLDS:
        r, m, e = xl[ra], xl[mi], xl[en]
        dist_re = math.dist(e, r)
        dmin = fold * (math.dist(m, r) + math.dist(e, m))
        if dist_re < dmin:
            inv = 1.0 / max(dist_re, 1e-9)
            u = ((e[0] - r[0]) * inv, (e[1] - r[1]) * inv, (e[2] - r[2]) * inv)
            entries.append(((en, u, ks), (ra, u, -ks)))
            res.append((dist_re - dmin) * ks)
    # feet point forward, not sideways
    n = max(math.sqrt(lx * lx + ly * ly + lz * lz), 1e-9)
    left = (lx / n, ly / n, lz / n)
    fs = 1.0 / params.foot_sigma
    for an, ft in FEET:
        f, a = xl[ft], xl[an]
        entries.append(((ft, left, fs), (an, left, -fs)))
        res.append((left[0] * (f[0] - a[0]) + left[1] * (f[1] - a[1]) + left[2] * (f[2] - a[2])) * fs)
    out = np.zeros((len(entries), N_FIT * 3))
    flat = out.ravel()
    cols, vals = [], []
    for i, row in enumerate(entries):
        base = i * N_FIT * 3
        for j, vec, w in row:
            cols += (base + 3 * j, base + 3 * j + 1, base + 3 * j + 2)
            vals += (vec[0] * w, vec[1] * w, vec[2] * w)
    flat[cols] = vals
    return out, np.array(res)
