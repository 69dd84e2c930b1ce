"""Gauss-Newton fit of the capsule body to the user's points, started from a predicted pose."""

import math
from dataclasses import dataclass

import numpy as np

from .body import CAP_A, CAP_B, F, PAIR_A, PAIR_B, PAIR_KIND
from .freespace import Pulls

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


def closest_on_capsules(q, x):
    """Per point of q (N, 3): parameter t (C, N) of the closest point on every capsule axis
    of joints x (21, 3), and the distances (C, N) to those axes."""
    q1 = np.vstack([q.T, np.ones(len(q))])[None]
    t, dist = _closest_many(q1, np.einsum("ij,ij->i", q, q)[None], x[None], np.empty((4, 1, len(CAP_A), len(q))))
    return t[0], dist[0]


def _closest_many(q1, qq, x, work):
    """closest_on_capsules for B fits at once: points as (B, 4, N) rows x, y, z, 1, their squared
    norms (B, N), joints (B, 21, 3); work: a (4, B, C, N) array the results are views of (by
    matrix products: no (C, N, 3) temporaries; capsules first, so that each capsule's row is
    one contiguous run for numpy's loops; a fit's iterations allocate nothing)."""
    a = x[:, CAP_A]
    ab = x[:, CAP_B] - a
    # one product gives (q - a) . ab and |q - a|^2 - |q|^2 = -2 a . q + |a|^2
    coef = np.empty((2,) + a.shape[:2] + (4,))
    coef[0, ..., :3] = ab
    coef[1, ..., :3] = a
    prods = coef[..., :3] * a                               # a . ab, |a|^2 by rows
    coef[0, ..., 3] = -prods[0].sum(-1)
    coef[1, ..., 3] = prods[1].sum(-1)
    coef[1, ..., :3] *= -2.0
    ab2 = np.maximum((ab * ab).sum(-1), 1e-12)[..., None]
    prod = np.matmul(coef, q1, out=work[:2])
    qab = prod[0]
    t = np.divide(qab, ab2, out=work[2])
    np.minimum(np.maximum(t, 0.0, out=t), 1.0, out=t)     # np.clip's wrapper costs more
    # |q - a|^2 - t (2 (q - a) . ab - t |ab|^2), in place
    d2 = prod[1]
    d2 += qq[:, None]
    u = np.multiply(t, ab2, out=work[3])
    u -= qab
    u -= qab
    u *= t
    d2 += u
    np.maximum(d2, 0.0, out=d2)
    return t, np.sqrt(d2, out=d2)


_M = N_FIT * 3                                          # unknowns: 21 joints x 3
_R3 = np.arange(3)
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


def _data_sums(k, t, nrm, w, d, rows, one_hot, fit_i, point_i):
    """The data rows' share of the normal equations (J^T J, J^T r) of B fits, summed per capsule
    (B, 24, C), for _SRC and _DST to scatter: a point's row holds -w (1 - t) n at the capsule's
    first joint and -w t n at its second (nrm: the normals as (B, 3, N); rows (B, 4, 6, N) and
    one_hot (B, N, C) zeros: work arrays; fit_i, point_i: (B, 1) and (N,) aranges)."""
    b, n = k.shape
    ww = w * w
    o = nrm[:, _I6] * nrm[:, _J6]                           # (B, 6, N): n n^T's distinct entries
    o *= ww[:, None]
    s = 1.0 - t
    np.multiply(np.stack([s * s, s * t, t * t], 1)[:, :, None], o[:, None], out=rows[:, :3])
    np.multiply((np.stack([s, t], 1) * (-ww * d)[:, None])[:, :, None], nrm[:, None],
                out=rows[:, 3].reshape(b, 2, 3, n))
    one_hot[fit_i, point_i, k] = 1.0
    per = rows.reshape(b, 24, n) @ one_hot
    one_hot[fit_i, point_i, k] = 0.0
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


@dataclass
class FitJob:
    """One fit: start joints x0 (21, 3), points q (N, 3), the user's BodyShape, predicted joints
    (21, 3) or None, a FreeSpace (silhouette lookup) or None, the bone-length sigma factor and
    (joint indices (K,), positions (K, 3), sigmas (K,) m) the joints are drawn to (the body parts
    found in this frame), or None."""

    x0: np.ndarray
    q: np.ndarray
    shape: object
    prior: np.ndarray = None
    frame: object = None
    length_scale: float = 1.0
    targets: tuple = None


def fit_many(jobs, params=FitParams, iterations=None):
    """Gauss-Newton fits of the capsule body to points, each from its start joints, several at
    once (the users of a frame share numpy's per-call costs, each fit as it would run alone);
    returns (joints (21, 3), per-capsule support, stats) per FitJob."""
    iters = params.iterations if iterations is None else iterations
    nb, c, block = len(jobs), len(CAP_A), _M * _M + _M
    ns = [len(j.q) for j in jobs]
    n = max(max(ns), 1)
    # the points as (B, 4, N) rows x, y, z, 1; a fit with fewer than N: the rest weigh nothing
    q1 = np.zeros((nb, 4, n))
    qq = np.zeros((nb, n))
    valid = np.zeros((nb, n), bool)
    for b, j in enumerate(jobs):
        q1[b, :3, :ns[b]] = j.q.T
        q1[b, 3, :ns[b]] = 1.0
        qq[b, :ns[b]] = np.einsum("ij,ij->i", j.q, j.q)
        valid[b, :ns[b]] = True
    qt = q1[:, :3]
    fit_i, point_i = np.arange(nb)[:, None], np.arange(n)
    flat_c = fit_i * (c * n) + point_i                    # + k * N: a point's entry in (B, C, N)
    base3 = ((fit_i * 3 + _R3) * N_FIT)[:, :, None]        # a joint's x, y, z in (B, 3, 21)
    work, rows, one_hot = np.empty((4, nb, c, n)), np.empty((nb, 4, 6, n)), np.zeros((nb, n, c))
    x = np.stack([j.x0 for j in jobs])
    lengths = np.stack([j.shape.lengths for j in jobs])
    radii = np.stack([j.shape.radii for j in jobs])
    # the free-space test "in front of the surface by more than the radius" takes the pelvis's
    # radius for every sample, as it always has: each capsule's own fitted worse (wave 47.9 ->
    # 55.6 mm, upper body 63.6 -> 72.6, two touching 62.6 / 67.0 -> 68.0 / 68.4)
    radii_fs = np.repeat(radii[:, :1], len(FS_T), axis=1)
    lw = 1.0 / (np.array([params.length_sigma, params.rigid_sigma, params.soft_sigma])[PAIR_KIND][None]
                * np.array([j.length_scale for j in jobs])[:, None])
    fs_w2 = (1.0 / params.freespace_sigma) ** 2
    offset = np.arange(nb) * block
    fixed_dst = (np.concatenate([_DST, _PAIR_DST])[None] + offset[:, None]).ravel()
    frames = [j.frame for j in jobs]
    use_fs = any(f is not None for f in frames)
    if use_fs:
        pulls = Pulls(frames, radii_fs)
    # found parts: their rows are the identity over their sigma, on the diagonal and the gradient
    tj = [(b, j.targets) for b, j in enumerate(jobs) if j.targets is not None and len(j.targets[0])]
    if tj:
        t_diag = np.concatenate([offset[b] + ((3 * t[0])[:, None] + _R3).ravel() * (_M + 1) for b, t in tj])
        t_grad = np.concatenate([offset[b] + _M * _M + ((3 * t[0])[:, None] + _R3).ravel() for b, t in tj])
        t_w = np.concatenate([np.repeat(1.0 / t[2] ** 2, 3) for _, t in tj])
        t_joint = np.concatenate([b * N_FIT + t[0] for b, t in tj])
        t_pos = np.concatenate([t[1] for _, t in tj])
        t_s2 = np.concatenate([t[2][:, None] ** 2 for _, t in tj])
    w_prior = np.array([0.0 if j.prior is None else 1.0 / params.temporal_sigma ** 2 for j in jobs])[:, None]
    prior = np.stack([x[b] if j.prior is None else j.prior for b, j in enumerate(jobs)])
    for it in range(iters):
        # data term: every point to its nearest capsule surface (robust Cauchy weights)
        t, k, at, d = _nearest_surfaces(q1, qq, x, radii, work, flat_c)
        inl = (np.abs(d) < params.data_outlier) & valid
        tt = t.ravel()[at]
        xt = np.ascontiguousarray(x.transpose(0, 2, 1)).ravel()
        xa = xt[base3 + CAP_A[k][:, None]]
        nrm = xt[base3 + CAP_B[k][:, None]]
        nrm -= xa
        nrm *= tt[:, None]
        nrm += xa
        np.subtract(qt, nrm, out=nrm)                       # q - its closest axis point (B, 3, N)
        nrm /= np.maximum(np.sqrt(np.einsum("bij,bij->bj", nrm, nrm)), 1e-9)[:, None]
        wr = 1.0 / np.sqrt(1.0 + (d / params.data_sigma) ** 2)
        wr = np.where(inl, wr, 0.0) / params.data_sigma
        per = _data_sums(k, tt, nrm, wr, d, rows, one_hot, fit_i, point_i)
        # pair distances (bones and rigid blocks)
        v = x[:, PAIR_B] - x[:, PAIR_A]
        ln = np.sqrt(np.einsum("bij,bij->bi", v, v))
        u = v * (lw / np.maximum(ln, 1e-9))[..., None]
        ru = u * ((ln - lengths) * lw)[..., None]
        uu = (u[..., :, None] * u[..., None, :]).reshape(nb, -1, 1, 9) * _PAIR_SIGN.reshape(1, 1, 4, 9)
        per = per.reshape(nb, -1)
        weights = [np.concatenate([per[:, _SRC],
                                   np.concatenate([uu.reshape(nb, -1, 36), ru, -ru], 2).reshape(nb, -1)], 1).ravel()]
        dst = [fixed_dst]
        # free space: axis samples must project onto the user and not in front of the surface
        if use_fs:
            s = _axis_samples(x)
            res = s - pulls.targets(s)
            fb, fi = np.nonzero(np.any(res != 0, axis=2))
            if len(fb):
                dst += [(_FS_DST[fi] + offset[fb, None]).ravel(), (_FS_GDST[fi] + offset[fb, None, None]).ravel()]
                weights += [(_FS_VAL[fi] * fs_w2).ravel(),
                            (_FS_GW[fi][:, :, None] * (res[fb, fi] * fs_w2)[:, None, :]).ravel()]
        out = np.bincount(np.concatenate(dst), weights=np.concatenate(weights), minlength=nb * block)
        # body parts found in this frame
        if tj:
            out[t_diag] += t_w
            out[t_grad] += ((x.reshape(-1, 3)[t_joint] - t_pos) / t_s2).ravel()
        out = out.reshape(nb, block)
        H = out[:, :_M * _M].reshape(nb, _M, _M)
        g = out[:, _M * _M:]
        # knees bend backwards only, elbows and knees cannot fold completely, feet point
        # forward: a few rows, reckoned on Python floats (numpy's call costs dominate for 3-vectors)
        for b, xb in enumerate(x.tolist()):
            joint_J, joint_r = _joint_rows(xb, params)
            H[b] += joint_J.T @ joint_J
            g[b] += joint_J.T @ joint_r
        # temporal prior (its rows are the identity)
        diag = out[:, :_M * _M:_M + 1]
        diag += w_prior
        g += (x - prior).reshape(nb, -1) * w_prior
        diag += params.damping * (diag.sum(1, keepdims=True) / _M + 1.0)      # (np.mean's wrapper costs)
        step = np.linalg.solve(H, -g[..., None]).reshape(nb, N_FIT, 3)
        mx = np.abs(step).max((1, 2))
        step *= np.where(mx > 0.15, 0.15 / np.maximum(mx, 1e-300), 1.0)[:, None, None]
        x = x + step
    # final association for support and quality
    _, k, _, d = _nearest_surfaces(q1, qq, x, radii, work, flat_c)
    inl = np.abs(d) < 0.05
    outside = [None] * nb
    if use_fs:
        s = _axis_samples(x)
        far = np.linalg.norm(s - pulls.targets(s), axis=2) > 0.05
        outside = far.mean(1).tolist()
    results = []
    for b, m in enumerate(ns):
        kb, ib = k[b, :m], inl[b, :m]
        stats = {"inlier_share": float(ib.mean()) if m else 0.0, "assign": kb, "dist": d[b, :m]}
        if frames[b] is not None:
            stats["outside"] = outside[b]
        results.append((x[b], np.bincount(kb[ib], minlength=c), stats))
    return results


def _nearest_surfaces(q1, qq, x, radii, work, flat_c):
    """Per point of every fit: the parameters t (B, C, N) on all capsule axes, its nearest
    capsule surface k (B, N), that entry's flat index in (B, C, N) and the signed distance
    to it (B, N) (negative inside)."""
    t, sd = _closest_many(q1, qq, x, work)
    sd -= radii[:, :, None]
    k = np.argmin(np.abs(sd, out=work[3]), 1)
    at = flat_c + k * sd.shape[2]
    return t, k, at, sd.ravel()[at]


def _axis_samples(x):
    """The free-space samples (B, S, 3) along every capsule axis of joints x (B, 21, 3)."""
    return (1 - FS_T)[:, None] * x[:, FS_A] + FS_T[:, None] * x[:, FS_B]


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
