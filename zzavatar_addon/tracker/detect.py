"""A person's body parts from one depth image, without a start pose.

The torso is the thick part of the silhouette (pixels far from its edge); head, hands and
feet are the surface points geodesically farthest from it (Plagemann et al., ICRA 2010),
found one after the other, each limb's path back to the torso becoming a source so that
the next extremity is another limb. Each limb's pixels, ordered by their geodesic distance
from the torso, give its medial curve, on which elbows and knees are placed."""

from dataclasses import dataclass, field

import numpy as np

from .body import F, FIT_INDEX, REST
from ..core.geodesic import FAR
from ..core.quantiles import percentiles
from ..core.vectors import norms

CORE_DEPTH = 0.08        # m from the silhouette's edge: the torso's core
LIMB_MIN = 0.2           # m beyond the torso and the limbs found: shorter bumps are not limbs
MAX_LIMBS = 6
SAME_LIMB = 0.3          # m: a tip this near another, and as near the limbs found, is the same limb
BAND = 0.03              # m: geodesic bands of the medial curves


@dataclass
class Limb:
    """One extremity: its tip node, its pixels, its medial curve from the torso outwards."""

    tip: int
    nodes: np.ndarray
    length: float                      # geodesic distance of the tip from the torso (m)
    curve: np.ndarray                  # (K, 3) points from the torso to the tip
    cut: bool                          # touches the image border: the limb leaves the picture
    kind: str = "?"
    side: str = ""


@dataclass
class Parts:
    """The torso core, the limbs and the frame they were found in."""

    core: np.ndarray                   # core node indices
    limbs: list = field(default_factory=list)
    centre: np.ndarray = None
    d_core: np.ndarray = None


def find_parts(g, border, core, geodesic=None):
    """Limbs of one person's surface graph around its torso core (geodesic: the distances and
    predecessors from the core, when known)."""
    d_core, pred = g.dijkstra(core) if geodesic is None else geodesic
    d = d_core.copy()
    d_list, p_list = d.tolist(), pred.tolist()          # lowered in place by each limb's path
    label = np.full(g.n, -1)
    tips, paths, owner = [], [], []
    for _ in range(MAX_LIMBS + 2):
        reach = np.where(d < FAR, d, -1.0)
        e = int(np.argmax(reach))
        if reach[e] < LIMB_MIN:
            break
        path = g.path(pred, e)
        # a second tip on a blob already found (the other side of a head) is not a new limb
        near = [k for k, t in enumerate(tips)
                if np.linalg.norm(g.points[t] - g.points[e]) < SAME_LIMB and reach[e] < SAME_LIMB]
        if near:
            owner.append(near[0])
        else:
            owner.append(len(tips))
            tips.append(e)
        paths.append(path)
        lowered = []
        g.relax(path, d_list, p_list, changed=lowered)
        d[lowered] = [d_list[i] for i in lowered]
        # a node the new sources brought nearer is nearest to this limb now
        label[lowered] = owner[-1]
        if len(tips) == MAX_LIMBS:
            break
    parts = Parts(core, centre=g.points[core].mean(0), d_core=d_core)
    if not tips:
        return parts
    # every non-core node belongs to the limb whose path is geodesically nearest (label)
    for k, tip in enumerate(tips):
        nodes = np.flatnonzero(label == k)
        curve = medial_curve(g.points[nodes], d_core[nodes])
        limb = Limb(tip, nodes, float(d_core[tip]), curve, bool(border[nodes].sum() >= 2))
        limb.points = g.points[nodes]
        parts.limbs.append(limb)
    return parts


def medial_curve(points, dist, band=BAND):
    """Centroids of the points in successive geodesic bands (K, 3), from the torso outwards."""
    ok = dist < FAR
    points, dist = points[ok], dist[ok]
    if not len(points):
        return np.zeros((0, 3))
    b = (dist / band).astype(np.int64)
    b -= b.min()
    inv = (np.cumsum(np.bincount(b) > 0) - 1)[b]          # the bands present, numbered in order
    cnt = np.bincount(inv)
    out = np.stack([np.bincount(inv, points[:, k]) / cnt for k in range(3)], 1)
    return out


# ---------------------------------------------------------------------------- labelling
HEAD_LENGTH = (0.12, 0.55)   # m beyond the torso core: neck and head
HEAD_OFF_CENTRE, HEAD_OFF_MIN = 0.6, 0.08   # the neck leaves the torso this near its middle
HEAD_RISE = 0.12             # m the top of the head rises above the torso core at least
HEAD_FAR_LENGTH, HEAD_FAR_RISE = 1.0, 0.3   # m: a head reached from a core low on the belly ...
HEAD_COLUMN = 0.12           # ... stays this near the core's middle across, all the way up ...
HEAD_FAR_CORE = 0.045        # ... from a core this narrow at most (m, half its width)
ARM_MIN = 0.38
FAR_HAND = 0.08          # m: a limb point this much farther from the shoulder than the curve's end is the hand
LEG_DROP = 0.2               # a leg's tip lies this far below the torso core at least


def body_axes(up, camera_x=(1.0, 0.0, 0.0)):
    """Unit up and lateral (toward the sensor's left, the user's right) axes of a standing user."""
    up = np.asarray(up, np.float64)
    up = up / np.linalg.norm(up)
    lat = np.asarray(camera_x, np.float64) - up * (up @ camera_x)
    return up, lat / np.linalg.norm(lat)


def label_limbs(parts, points, up, lat):
    """Name the limbs head, arm or leg, and left or right (the user's), in place."""
    core = points[parts.core]
    c = parts.centre
    hc = (core - c) @ up
    lc = (core - c) @ lat
    bottom, top = percentiles(hc, (3, 97))
    lat_low, lat_high = percentiles(lc, (3, 97))
    half = 0.5 * (lat_high - lat_low)
    parts.top, parts.bottom, parts.half_width = float(top), float(bottom), float(half)
    cand_head = []
    for limb in parts.limbs:
        root, tip = limb.curve[0], limb.curve[-1]
        hr, ht = (root - c) @ up, (tip - c) @ up
        lr = (root - c) @ lat
        limb.root_height, limb.tip_height, limb.root_lateral = float(hr), float(ht), float(lr)
        # a head leaves the torso near its middle and rises well above it
        if (HEAD_LENGTH[0] <= limb.length <= HEAD_LENGTH[1] and hr > top - 0.1
                and abs(lr) < max(HEAD_OFF_CENTRE * half, HEAD_OFF_MIN) and ht > top + HEAD_RISE):
            cand_head.append(limb)
    head = min(cand_head, key=lambda l: abs(l.root_lateral)) if cand_head else None
    if head is None and half < HEAD_FAR_CORE:
        # a torso half hidden (by someone in front) leaves a narrow core low on the belly: the
        # head is then a longer limb, rising straight above the core's middle all the way
        offs = [(float(np.abs((l.curve - c) @ lat).max()), k) for k, l in enumerate(parts.limbs)
                if l.length <= HEAD_FAR_LENGTH and l.tip_height > top + HEAD_FAR_RISE]
        off, k = min(offs, default=(np.inf, None))
        head = parts.limbs[k] if off < HEAD_COLUMN else None
    if head is not None:
        head.kind = "head"
    found = {"arm": [], "leg": []}
    for limb in parts.limbs:
        if limb is head:
            continue
        if limb.tip_height < bottom - LEG_DROP and limb.root_height < 0:
            found["leg"].append(limb)
        elif limb.length >= ARM_MIN and limb.root_height > bottom:
            found["arm"].append(limb)
    for kind, limbs in found.items():
        # the two longest, left (-lat) and right by where they leave the torso
        pair = sorted(sorted(limbs, key=lambda l: -l.length)[:2], key=lambda l: l.root_lateral)
        if len(pair) == 2:
            sides = ("LEFT", "RIGHT")
        else:
            sides = ("RIGHT" if l.root_lateral > 0 else "LEFT" for l in pair)
        for limb, side in zip(pair, sides):
            limb.kind, limb.side = kind, side
    return parts


# ---------------------------------------------------------------------------- first pose
def _back(p, r):
    """A surface point moved r metres away from the camera along its ray (to the limb's axis)."""
    return p + r * p / max(np.linalg.norm(p), 1e-9)


def _along(curve, start, length):
    """The point `length` metres of arc from curve[start] towards curve[0]."""
    seg = np.linalg.norm(np.diff(curve[::-1], axis=0), axis=1)
    acc = np.concatenate([[0.0], np.cumsum(seg)])
    k = np.searchsorted(acc, length)
    rev = curve[::-1]
    if k >= len(rev):
        return rev[-1]
    t = (length - acc[k - 1]) / max(seg[k - 1], 1e-9)
    return rev[k - 1] + t * (rev[k] - rev[k - 1])


def _middle(curve, a, b, la, lb):
    """The curve point whose distances to a and b best match la and lb (an elbow, a knee)."""
    da = np.linalg.norm(curve - a, axis=1) - la
    db = np.linalg.norm(curve - b, axis=1) - lb
    k = int(np.argmin(da ** 2 + db ** 2))
    return curve[k]


TEMPLATE_STATURE = 1.9707
CROWN_TO_SHOULDERS = 0.32   # m (x scale) from the top of the head down to the shoulders
LOW_CORE = 0.15             # m (x scale): a core top this far below that is low on the belly


def estimate_scale(parts, up):
    """The user's size relative to the template (1.0: 1.97 m tall): from the stature when the
    whole body stands on a floor in view, else from the torso and head."""
    if getattr(parts, "stature", None):
        return float(np.clip(parts.stature / TEMPLATE_STATURE, 0.6, 1.15))
    cues = [(2 * parts.half_width + 2 * CORE_DEPTH) / 0.42]
    head = next((l for l in parts.limbs if l.kind == "head"), None)
    if head is not None and not head.cut:
        cues.append((head.tip_height - parts.top) / 0.36)
    return float(np.clip(np.median(cues), 0.7, 1.15))


def initial_pose(parts, up, lat):
    """Fitted joints (21, 3) and a (21,) bool of those seen, from labelled parts."""
    rest = REST[FIT_INDEX]
    s = estimate_scale(parts, up)
    back = np.cross(lat, up)
    rot = np.stack([lat, up, back], 1)                   # template axes -> camera axes
    c = parts.centre
    seen = np.zeros(len(F), bool)
    x = np.empty((len(F), 3))
    depth = 0.1 * s                                      # torso axis behind its front
    head = next((l for l in parts.limbs if l.kind == "head"), None)
    shoulders = parts.top + 0.03 * s                     # their height above the core's centre
    if head is not None and not head.cut and head.tip_height - CROWN_TO_SHOULDERS * s > shoulders + LOW_CORE * s:
        # a core low on the belly (the chest half hidden): the shoulders hang below the head
        shoulders = head.tip_height - CROWN_TO_SHOULDERS * s
    sh = c + up * shoulders
    # the shoulder joints: beside the torso core's top (a guess the fit corrects: a raised
    # arm or a turn narrows the core)
    width = parts.half_width + 0.06 * s
    x[F["SHOULDER_LEFT"]] = _back(sh - lat * width, depth * 0.6)
    x[F["SHOULDER_RIGHT"]] = _back(sh + lat * width, depth * 0.6)
    mid = _back(sh, depth)
    x[F["TORSO"]] = mid - up * 0.02 * s
    x[F["NECK"]] = mid + up * 0.12 * s
    seen[[F["SHOULDER_LEFT"], F["SHOULDER_RIGHT"], F["TORSO"]]] = True
    # the spine and hips follow the template below the shoulders
    for name in ("ROOT", "WAIST", "HIP_LEFT", "HIP_RIGHT"):
        x[F[name]] = x[F["TORSO"]] + s * rot @ (rest[F[name]] - rest[F["TORSO"]])
    # hips from the legs found: a thigh leaves the torso core just under its hip joint
    legs = [l for l in parts.limbs if l.kind == "leg" and len(l.curve)]
    for limb in legs:
        x[F[f"HIP_{limb.side}"]] = _back(limb.curve[0] + up * 0.05 * s, 0.07 * s)
    if len(legs) == 2:
        mid = 0.5 * (x[F["HIP_LEFT"]] + x[F["HIP_RIGHT"]])
        x[F["WAIST"]] = mid + up * (0.03 * s)
        x[F["ROOT"]] = x[F["WAIST"]] + 0.4 * (x[F["TORSO"]] - x[F["WAIST"]])
        seen[[F["WAIST"], F["HIP_LEFT"], F["HIP_RIGHT"]]] = True
    seen[F["ROOT"]] = parts.bottom < -0.1
    limbs = {(l.kind, l.side): l for l in parts.limbs if l.kind in ("arm", "leg")}
    if head is not None:
        top = head.curve[-1]
        x[F["HEAD"]] = _back(top - up * 0.1 * s, 0.07 * s)
        seen[[F["HEAD"], F["NECK"]]] = True
    else:
        x[F["HEAD"]] = x[F["NECK"]] + s * rot @ (rest[F["HEAD"]] - rest[F["NECK"]])
    for side in ("LEFT", "RIGHT"):
        names = [f"{j}_{side}" for j in ("SHOULDER", "ELBOW", "WRIST", "INDEX")]
        limb = limbs.get(("arm", side))
        root = x[F[names[0]]]
        if limb is None:
            _hang(x, F, rest, rot, s, names, down=True)
            continue
        curve = limb.curve
        # the hand is the limb's point farthest from the shoulder: a hand resting on the hip
        # is nearer the torso geodesically than the elbow is, but not in space
        far = limb.points[np.argmax(norms(limb.points - root))]
        end = curve[-1]
        if np.linalg.norm(far - root) > np.linalg.norm(end - root) + FAR_HAND:
            tip_point = far
            near = curve[np.argmin(np.linalg.norm(curve - far, axis=1))]
            wrist = far + (near - far) * min(1.0, 0.13 * s / max(np.linalg.norm(near - far), 1e-9))
            curve = np.vstack([curve, far[None]])
        else:
            tip_point = end
            wrist = _along(curve, 0, 0.13 * s)
        tip = _back(tip_point, 0.03 * s)
        wrist = _back(wrist, 0.035 * s)
        la = s * np.linalg.norm(rest[F[names[1]]] - rest[F[names[0]]])
        lb = s * np.linalg.norm(rest[F[names[2]]] - rest[F[names[1]]])
        elbow = _back(_middle(curve, root, wrist, la, lb), 0.04 * s)
        x[F[names[1]]], x[F[names[2]]], x[F[names[3]]] = elbow, wrist, tip
        seen[[F[n] for n in names[1:]]] = not limb.cut
        if limb.cut:
            seen[F[names[1]]] = True
    for side in ("LEFT", "RIGHT"):
        names = [f"{j}_{side}" for j in ("HIP", "KNEE", "ANKLE", "FOOT")]
        limb = limbs.get(("leg", side))
        if limb is None:
            _hang(x, F, rest, rot, s, names, down=False)
            continue
        curve = limb.curve
        foot = _back(curve[-1], 0.04 * s)
        ankle = _back(_along(curve, 0, 0.12 * s), 0.05 * s)
        la = s * np.linalg.norm(rest[F[names[1]]] - rest[F[names[0]]])
        lb = s * np.linalg.norm(rest[F[names[2]]] - rest[F[names[1]]])
        knee = _back(_middle(curve, x[F[names[0]]], ankle, la, lb), 0.06 * s)
        x[F[names[1]]], x[F[names[2]]], x[F[names[3]]] = knee, ankle, foot
        seen[[F[n] for n in names]] = not limb.cut
    return x, seen, s


def _hang(x, F, rest, rot, s, names, down):
    """A limb not found: its joints from the template below its root (arms turned down)."""
    root = x[F[names[0]]]
    offs = [s * (rest[F[n]] - rest[F[names[0]]]) for n in names[1:]]
    if down:                     # the template's arms are straight out: turn them down 75 deg
        from .rotations import rot_axis
        sign = 1.0 if names[0].endswith("LEFT") else -1.0
        r = rot_axis(np.array([0.0, 0.0, 1.0]), sign * np.radians(75))
        offs = [r @ o for o in offs]
    for n, o in zip(names[1:], offs):
        x[F[n]] = root + rot @ o
