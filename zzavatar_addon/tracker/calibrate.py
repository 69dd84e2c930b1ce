"""The optional T-pose calibration (the user's stature and arm span) and body radii from the points."""

import numpy as np

from .body import CAP_A, CAP_B, HEAD_TOP, REST, BodyShape
from ..core.skeleton import INDEX


def body_frame(points, floor):
    """Heights above the floor and lateral coordinates (toward the sensor's left) of points."""
    n, d = floor
    h = points @ n + d
    side = np.array([1.0, 0.0, 0.0]) - n * n[0]
    side /= np.linalg.norm(side)
    return h, points @ side, side


def detect_tpose(points, floor):
    """Measurements {stature, span, centre...} if the points show a T-pose, else None (with reason)."""
    if floor is None or len(points) < 150:
        return None, "no floor or too few points"
    h, lat, side = body_frame(points, floor)
    stature = float(np.percentile(h, 99.5))
    if not 1.2 < stature < 2.3:
        return None, f"height {stature:.2f} m"
    pelvis = (h > 0.45 * stature) & (h < 0.6 * stature)
    if pelvis.sum() < 20:
        return None, "no pelvis"
    centre = float(np.median(lat[pelvis]))
    band = (h > 0.72 * stature) & (h < 0.92 * stature)
    off = lat[band] - centre
    left, right = np.percentile(off, 0.1), np.percentile(off, 99.9)
    span = float(right - left)
    if not (span > 0.85 * stature and min(-left, right) > 0.38 * stature
            and abs(-left - right) < 0.15 * stature):
        return None, f"no T-pose (span {span:.2f}, stature {stature:.2f})"
    arms = band & (np.abs(lat - centre) > 0.3 * stature)
    ha = h[arms]
    if len(ha) < 10 or np.std(ha) > 0.04 * stature:
        return None, "arms not level"
    low_arm = (h < 0.65 * stature) & (h > 0.2 * stature) & (np.abs(lat - centre) > 0.28 * stature)
    if low_arm.sum() > 0.02 * len(h):
        return None, "something beside the legs"
    chest = (h > 0.7 * stature) & (h < 0.8 * stature) & (np.abs(lat - centre) < 0.08 * stature)
    depth = float(np.median(points[chest, 2])) if chest.sum() > 5 else float(np.median(points[:, 2]))
    return {"stature": stature, "span": span, "centre": centre, "front_z": depth,
            "arm_height": float(np.median(ha)), "side": side}, "T-pose"


def shape_from_tpose(m):
    """A BodyShape scaled to a detected T-pose's stature and arm span."""
    s = m["stature"] / (REST[INDEX["HEAD"], 1] + HEAD_TOP)
    half = m["span"] / 2
    tip = abs(REST[INDEX["INDEX_LEFT"], 0]) + 0.015
    sh = abs(REST[INDEX["SHOULDER_LEFT"], 0])
    arm = (half - sh * s) / (tip - sh)
    return BodyShape(s, float(np.clip(arm, 0.75 * s, 1.3 * s)))


def measure_radii(x, q, assign, dist, radii, default, min_points=8):
    """Capsule radii from the silhouette: the spread of assigned points across each axis (the
    90th percentile of their distance from it, across the view)."""
    radii = radii.copy()
    sel = np.abs(dist) < 0.06
    k, p = assign[sel], q[sel]
    count = np.bincount(k, minlength=len(radii))
    ok = count >= min_points
    if not ok.any():
        return radii
    a, b = x[CAP_A], x[CAP_B]
    axis = b - a
    axis /= np.maximum(np.linalg.norm(axis, axis=1), 1e-9)[:, None]
    view = np.stack([np.bincount(k, p[:, i], len(radii)) for i in range(3)], 1) / np.maximum(count, 1)[:, None]
    across = np.cross(axis, view)
    across /= np.maximum(np.linalg.norm(across, axis=1), 1e-9)[:, None]
    lateral = np.abs(np.einsum("ij,ij->i", p - a[k], across[k]))
    # each capsule's 90th percentile (linear between the two nearest ranks, as np.percentile)
    order = np.lexsort((lateral, k))
    lateral = lateral[order]
    first = np.concatenate([[0], np.cumsum(count)[:-1]])
    pos = 0.9 * (count - 1)
    lo = np.floor(pos).astype(np.int64)
    hi = np.minimum(lo + 1, count - 1)
    c = np.flatnonzero(ok)
    v_lo, v_hi = lateral[first[c] + lo[c]], lateral[first[c] + hi[c]]
    r = (v_lo + (pos[c] - lo[c]) * (v_hi - v_lo)) / 0.9
    radii[c] = np.clip(r, 0.6 * default[c], 1.6 * default[c])
    return radii
