"""The body's own frame: up axis, facing and height, found from its shape (or given).

Fitted joints are placed in the template's frame (the .sk's: Y up, the body faces -Z, its left
side at -X, the floor at y = 0, the symmetry plane x = 0); `Frame` maps the file's coordinates
there and back.
"""

import numpy as np

from ..core.errors import ZZError

AXES = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0),
        "+z": (0, 0, 1), "-z": (0, 0, -1)}
UNITS = ((1.0, "metres"), (0.1, "decimetres"), (0.01, "centimetres"), (0.001, "millimetres"),
         (0.0254, "inches"))
TYPICAL_HEIGHT = 1.7        # metres, to guess the file's unit
SNAP_DEGREES = 8.0          # principal axes this close to the file's axes are taken as them
SLAB = 0.04                 # share of the height in the slabs at the head and the soles
FEET_GAP = 0.03             # the soles leave this share of the height free around the symmetry plane
AGREES = 12.0               # degrees: a body standing along its long axis is balanced within this


class Frame:
    """File coordinates p -> template frame (R @ (p - origin)) * scale; scale makes metres."""

    def __init__(self, rotation, origin, height, unit, unit_name, found):
        self.rotation = np.asarray(rotation, float)
        self.origin = np.asarray(origin, float)
        self.height = float(height)          # in the file's units
        self.unit = float(unit)              # metres per file unit
        self.unit_name = unit_name
        self.found = found                   # how up and facing were decided, for the report

    def to_body(self, p):
        """File coordinates to the template frame, in file units (not scaled)."""
        return (np.asarray(p, float) - self.origin) @ self.rotation.T

    def to_file(self, q):
        """Template-frame coordinates in file units back to the file's coordinates."""
        return np.asarray(q, float) @ self.rotation + self.origin

    def up(self):
        return self.rotation[1]

    def front(self):
        return -self.rotation[2]


def rotation_from(up, front):
    """Rows right, up, back of a body standing along `up` and facing `front`."""
    up = np.asarray(up, float) / np.linalg.norm(up)
    front = np.asarray(front, float) - np.dot(front, up) * up
    front /= np.linalg.norm(front)
    right = np.cross(front, up)
    return np.array([right, up, -front])


def find_frame(points, area, up="auto", facing="auto"):
    """The frame of a standing body from its surface samples (points (n, 3), their areas)."""
    w = area / area.sum()
    centre = w @ points
    q = points - centre
    cov = (q * w[:, None]).T @ q
    _, vecs = np.linalg.eigh(cov)
    axes = _snapped(vecs.T[::-1])
    found = []
    standing = None
    if up != "auto":
        up_axis = np.array(AXES[up if up[0] in "+-" else "+" + up], float)
        rest = [a for a in axes if abs(np.dot(a, up_axis)) < 0.9]
        if len(rest) < 2:
            rest = [a for a in np.eye(3) if abs(np.dot(a, up_axis)) < 0.9]
        lateral = max(rest, key=lambda a: _symmetry(q, w, a))
        found.append(f"up {up} (given)")
    else:
        scores = [_symmetry(q, w, a) for a in axes]
        k = int(np.argmax(scores))
        lateral = axes[k]
        others = [axes[i] for i in range(3) if i != k]
        extent = [np.ptp(q @ a) for a in others]
        up_axis = others[int(np.argmax(extent))]
        found.append(f"symmetry plane across {_name(lateral)} (mirror overlap {scores[k]:.2f})")
        standing = _standing_up(q, w, lateral, others)
        if standing is not None:
            up_axis, how = standing
            lateral, up_axis = _snapped_pair(lateral, up_axis)
            found.append(how)
    # The symmetry plane through the mesh's centre of area along the lateral axis.
    side = q @ lateral
    along = q @ up_axis
    if up == "auto" and standing is None and _head_down(side, along, w):
        up_axis = -up_axis
        along = -along
    depth_axis = np.cross(up_axis, lateral)
    depth = q @ depth_axis
    if facing != "auto":
        front = np.array(AXES[facing], float)
        if abs(np.dot(front, up_axis)) > 0.9:
            raise ZZError(f"the facing given ({facing}) is along the up axis")
        found.append(f"facing {facing} (given)")
    else:
        front = depth_axis * _toes_sign(depth, along, w)
        found.append(f"up {_name(up_axis)}, facing {_name(front)} (from the head, the soles and the toes)")
    rotation = rotation_from(up_axis, front)
    body = q @ rotation.T
    height = float(np.ptp(body[:, 1]))
    if height <= 0:
        raise ZZError("the mesh is flat along its up axis")
    origin = centre + rotation.T @ np.array([w @ body[:, 0], body[:, 1].min(), _mid(body, w, height)])
    unit, unit_name = min(UNITS, key=lambda u: abs(np.log(height * u[0] / TYPICAL_HEIGHT)))
    found.append(f"height {height:.4g} file units, read as {unit_name} ({height * unit:.2f} m)")
    return Frame(rotation, origin, height, unit, unit_name, found)


def _standing_up(q, w, lateral, others):
    """(up, how) of a body standing on two feet, or None: of the directions in the symmetry plane along
    the other principal axes, those with two soles at their low end (two clusters, one each side of the
    plane); up from there is the axis when the body is balanced on its soles along it (its centre of
    area above them), else the balanced direction itself (a body held level, such as a creature's)."""
    side = q @ lateral
    side = side - w @ side
    best = None
    for axis in others:
        for u in (axis, -axis):
            if not _two_feet(q @ u, side, w):
                continue
            b = _balanced(q, w, u, side, lateral)
            if b is None:
                continue
            angle = float(np.degrees(np.arccos(np.clip(b @ u, -1.0, 1.0))))
            if best is None or angle < best[0]:
                best = (angle, u, b)
    if best is None:
        return None
    angle, u, b = best
    if angle < AGREES:
        return u, f"up along the long axis {_name(u)}, two feet at its low end"
    return b, f"up {_name(b)}: balanced on two feet ({angle:.0f} degrees off the principal axis)"


def _two_feet(along, side, w):
    """Whether the lowest slab along `along` is two soles: apart from the plane, on both sides of it."""
    span = np.ptp(along)
    low = along < along.min() + SLAB * span
    total = w[low].sum()
    near = w[low & (np.abs(side) < FEET_GAP * span)].sum()
    left = w[low & (side < 0)].sum()
    return near < 0.05 * total and min(left, total - left) > 0.3 * total


def _balanced(q, w, u, side, lateral, rounds=8):
    """The direction from the soles' contact up to the centre of area (q is centred on it), found again
    from the soles along each new estimate; None when the lowest slab stops being two feet."""
    for _ in range(rounds):
        along = q @ u
        low = along < along.min() + 0.5 * SLAB * np.ptp(along)
        contact = np.average(q[low], axis=0, weights=w[low] + 1e-300)
        b = -contact - (-contact @ lateral) * lateral
        b /= np.linalg.norm(b)
        if not _two_feet(q @ b, side, w):
            return None
        if np.degrees(np.arccos(np.clip(b @ u, -1.0, 1.0))) < 0.05:
            return b
        u = b
    return u


def _snapped_pair(lateral, up):
    """The lateral and up axes replaced by the file's own when both lie within SNAP_DEGREES of them."""
    eye = np.eye(3)
    out = []
    for a in (lateral, up):
        k = int(np.argmax(np.abs(a)))
        if abs(a[k]) < np.cos(np.radians(SNAP_DEGREES)):
            return lateral, up
        out.append(eye[k] * np.sign(a[k]))
    return (out[0], out[1]) if abs(out[0] @ out[1]) < 0.5 else (lateral, up)


def _mid(body, w, height):
    """Depth of the body's middle: the centre of area of its trunk (from hips to shoulders)."""
    band = (body[:, 1] - body[:, 1].min() > 0.45 * height) & (body[:, 1] - body[:, 1].min() < 0.75 * height)
    if not band.any():
        return float(w @ body[:, 2])
    return float(np.average(body[band, 2], weights=w[band] + 1e-300))


def _snapped(axes):
    """Principal axes, replaced by the file's own when all three are within SNAP_DEGREES of them."""
    eye = np.eye(3)
    out = []
    for a in axes:
        k = int(np.argmax(np.abs(a)))
        if abs(a[k]) < np.cos(np.radians(SNAP_DEGREES)):
            return axes
        out.append(eye[k] * np.sign(a[k]))
    if len({int(np.argmax(np.abs(a))) for a in out}) < 3:
        return axes
    return np.array(out)


def _symmetry(q, w, normal, cells=40):
    """Overlap (0..1) of the surface and its mirror image across the plane through its centre."""
    side = q @ normal
    mirrored = q - 2.0 * np.outer(side - w @ side, normal)
    size = np.ptp(q, axis=0).max() / cells
    lo = q.min(0) - size
    a = set(map(tuple, np.floor((q - lo) / size).astype(np.int64)))
    b = set(map(tuple, np.floor((mirrored - lo) / size).astype(np.int64)))
    return len(a & b) / max(len(a | b), 1)


def _head_down(side, along, w):
    """True when the end of `along` that is low is the head: the end nearer the symmetry plane."""
    span = np.ptp(along)
    plane = w @ side
    low = along < along.min() + SLAB * span
    high = along > along.max() - SLAB * span
    spread_low = np.average(np.abs(side[low] - plane), weights=w[low] + 1e-300)
    spread_high = np.average(np.abs(side[high] - plane), weights=w[high] + 1e-300)
    return spread_low < spread_high


def _toes_sign(depth, along, w):
    """+1 when the feet point along +depth: the soles reach further that way than the ankles."""
    span = np.ptp(along)
    base = along.min()
    sole = along < base + 0.03 * span
    ankle = (along > base + 0.06 * span) & (along < base + 0.10 * span)
    if not sole.any() or not ankle.any():
        raise ZZError("no feet found at the bottom of the mesh: not a standing body")
    d_sole = np.average(depth[sole], weights=w[sole] + 1e-300)
    d_ankle = np.average(depth[ankle], weights=w[ankle] + 1e-300)
    return 1.0 if d_sole > d_ankle else -1.0


def _name(axis):
    k = int(np.argmax(np.abs(axis)))
    if abs(axis[k]) > 0.999:
        return ("+" if axis[k] > 0 else "-") + "xyz"[k]
    return "(" + ", ".join(f"{c:.2f}" for c in axis) + ")"
