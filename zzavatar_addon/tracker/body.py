"""The tracker's body model: fitted joints, capsules around bones, length and rigidity constraints."""

import numpy as np

from ..core.skeleton import INDEX, JOINTS, template

REST = template().positions
PALM = 0.55              # the palm's centre: this share of the way from the wrist to the fingertips
HEAD_TOP = 0.10          # the top of the head above the HEAD joint, template metres

# Joints the fit moves (the others follow the hands)
FIT = ("WAIST", "ROOT", "TORSO", "NECK", "HEAD",
       "SHOULDER_LEFT", "ELBOW_LEFT", "WRIST_LEFT", "INDEX_LEFT",
       "SHOULDER_RIGHT", "ELBOW_RIGHT", "WRIST_RIGHT", "INDEX_RIGHT",
       "HIP_LEFT", "KNEE_LEFT", "ANKLE_LEFT", "FOOT_LEFT",
       "HIP_RIGHT", "KNEE_RIGHT", "ANKLE_RIGHT", "FOOT_RIGHT")
FIT_INDEX = np.array([INDEX[n] for n in FIT])
F = {n: i for i, n in enumerate(FIT)}

# (joint a, joint b, default radius m) of the body volumes
CAPSULES = (
    ("ROOT", "WAIST", 0.13), ("ROOT", "TORSO", 0.14),
    ("WAIST", "HIP_LEFT", 0.09), ("WAIST", "HIP_RIGHT", 0.09),
    ("TORSO", "SHOULDER_LEFT", 0.06), ("TORSO", "SHOULDER_RIGHT", 0.06),
    ("TORSO", "NECK", 0.05), ("NECK", "HEAD", 0.09),
    ("SHOULDER_LEFT", "ELBOW_LEFT", 0.05), ("ELBOW_LEFT", "WRIST_LEFT", 0.04),
    ("WRIST_LEFT", "INDEX_LEFT", 0.03),
    ("SHOULDER_RIGHT", "ELBOW_RIGHT", 0.05), ("ELBOW_RIGHT", "WRIST_RIGHT", 0.04),
    ("WRIST_RIGHT", "INDEX_RIGHT", 0.03),
    ("HIP_LEFT", "KNEE_LEFT", 0.075), ("KNEE_LEFT", "ANKLE_LEFT", 0.055),
    ("ANKLE_LEFT", "FOOT_LEFT", 0.04),
    ("HIP_RIGHT", "KNEE_RIGHT", 0.075), ("KNEE_RIGHT", "ANKLE_RIGHT", 0.055),
    ("ANKLE_RIGHT", "FOOT_RIGHT", 0.04),
)
CAP_A = np.array([F[a] for a, _, _ in CAPSULES])
CAP_B = np.array([F[b] for _, b, _ in CAPSULES])
CAP_R = np.array([r for _, _, r in CAPSULES])

# Distances held (nearly) fixed: the bones, and the pelvis and chest as rigid blocks
BONES = tuple((a, b) for a, b, _ in CAPSULES)
RIGID = (("HIP_LEFT", "HIP_RIGHT"), ("HIP_LEFT", "ROOT"), ("HIP_RIGHT", "ROOT"),
         ("SHOULDER_LEFT", "SHOULDER_RIGHT"), ("SHOULDER_LEFT", "ROOT"),
         ("SHOULDER_RIGHT", "ROOT"), ("SHOULDER_LEFT", "NECK"), ("SHOULDER_RIGHT", "NECK"))
# Distances that may change a little: spine bend, foot at the shin's end, straight wrists
SOFT = (("WAIST", "TORSO"), ("KNEE_LEFT", "FOOT_LEFT"), ("KNEE_RIGHT", "FOOT_RIGHT"),
        ("ELBOW_LEFT", "INDEX_LEFT"), ("ELBOW_RIGHT", "INDEX_RIGHT"))
PAIRS = BONES + RIGID + SOFT
PAIR_A = np.array([F[a] for a, _ in PAIRS])
PAIR_B = np.array([F[b] for _, b in PAIRS])
PAIR_KIND = np.array([0] * len(BONES) + [1] * len(RIGID) + [2] * len(SOFT))
PAIR_IS_BONE = PAIR_KIND == 0

ARM_JOINTS = ("ELBOW", "WRIST", "INDEX")
LEG_JOINTS = ("KNEE", "ANKLE", "FOOT")


class BodyShape:
    """A user's measurements: the template pose scaled, pair distances and capsule radii."""

    def __init__(self, scale=1.0, arm_scale=None, radii=None):
        self.scale = float(scale)
        self.arm_scale = float(scale if arm_scale is None else arm_scale)
        self.rest = self._scaled_rest()
        self.lengths = np.linalg.norm(self.rest[PAIR_A] - self.rest[PAIR_B], axis=1)
        self.radii = CAP_R * self.scale if radii is None else np.asarray(radii, np.float64)

    def _scaled_rest(self):
        """Fitted joints (21, 3) of the T-pose, feet on y = 0, arms scaled from the shoulders."""
        p = REST[FIT_INDEX] * self.scale
        for side in ("LEFT", "RIGHT"):
            sh = p[F[f"SHOULDER_{side}"]]
            for j in ARM_JOINTS:
                k = F[f"{j}_{side}"]
                p[k] = sh + (REST[INDEX[f"{j}_{side}"]] - REST[INDEX[f"SHOULDER_{side}"]]) * self.arm_scale
        return p

    @property
    def stature(self):
        return (REST[INDEX["HEAD"], 1] + HEAD_TOP) * self.scale

    def copy(self):
        out = BodyShape.__new__(BodyShape)
        out.scale, out.arm_scale = self.scale, self.arm_scale
        out.rest, out.lengths, out.radii = self.rest.copy(), self.lengths.copy(), self.radii.copy()
        return out


_SIDES = ("LEFT", "RIGHT")
_WRISTS = np.array([INDEX[f"WRIST_{s}"] for s in _SIDES])
_TIPS = np.array([INDEX[f"INDEX_{s}"] for s in _SIDES])
_HANDS = np.array([INDEX[f"HAND_{s}"] for s in _SIDES])
_THUMBS = [INDEX[f"THUMB_{s}"] for s in _SIDES]
_REST_DIR = REST[_TIPS] - REST[_WRISTS]
_REST_LEN = np.linalg.norm(_REST_DIR, axis=1)
# per side: the rest hand direction (unit), the thumb's rest offset from the wrist over the
# rest hand length, and the axis of a half turn about that direction
_THUMB_REST = []
for _s, (_t, _w) in enumerate(zip(_THUMBS, _WRISTS)):
    _a = _REST_DIR[_s] / _REST_LEN[_s]
    _o = np.cross(_a, [1.0, 0.0, 0.0] if abs(_a[0]) < 0.9 else [0.0, 1.0, 0.0])
    _THUMB_REST.append((_a.tolist(), ((REST[_t] - REST[_w]) / _REST_LEN[_s]).tolist(),
                        (_o / np.linalg.norm(_o)).tolist()))


def _turned(a, v, b, half):
    """v turned by the shortest arc from unit a to unit b (half: the axis of a half turn)."""
    wx, wy, wz = a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]
    c = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    if wx * wx + wy * wy + wz * wz <= 1e-18 and c < 0:
        k = half[0] * v[0] + half[1] * v[1] + half[2] * v[2]
        return [2 * k * half[i] - v[i] for i in range(3)]
    f = (wx * v[0] + wy * v[1] + wz * v[2]) / (1.0 + c)
    return [c * v[0] + wy * v[2] - wz * v[1] + f * wx, c * v[1] + wz * v[0] - wx * v[2] + f * wy,
            c * v[2] + wx * v[1] - wy * v[0] + f * wz]


def full_skeleton(x):
    """All 25 joints (25, 3) from the fitted joints (21, 3): hand and thumb follow the hand bone."""
    out = np.zeros((len(JOINTS), 3))
    out[FIT_INDEX] = x
    wrist, cur = out[_WRISTS], out[_TIPS] - out[_WRISTS]
    # the hand joint at the palm's centre (the template's sits almost on the wrist)
    out[_HANDS] = wrist + PALM * cur
    # the thumb turned with the hand bone, scaled with its length (Python floats: two 3-vectors)
    for (a, off, half), t, w, d in zip(_THUMB_REST, _THUMBS, wrist.tolist(), cur.tolist()):
        n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) ** 0.5
        if n > 1e-12:
            r = _turned(a, off, [d[0] / n, d[1] / n, d[2] / n], half)
            out[t] = [w[0] + n * r[0], w[1] + n * r[1], w[2] + n * r[2]]
        else:
            out[t] = w
    return out
