"""VMC frames: Unity's axes to ours, local bone transforms to world joints, template samples.

Unity is left-handed, Y up, metres, and a humanoid faces +Z with its left hand towards -X.
Our samples are in Kinect camera space (right-handed, Y up, the template faces -Z with
its left towards -X), so a point maps by negating z, (x, y, z) -> (x, y, -z), and a
rotation by the same reflection on both sides, M R M, which for a quaternion
(x, y, z, w) is (-x, -y, z, w). Blender's Z-up frame is then core.skeleton.y_up_to_z_up
of that: (x, y, z)_Unity -> (x, z, y)_Blender (`unity_to_blender`).
"""

import numpy as np

from ..core.skeleton import INDEX, JOINTS, y_up_to_z_up
from ..motion import quaternions as qt
from ..motion.sample import INFERRED, NOT_TRACKED, TRACKED, RichSample
from .bones import BLEND_SHAPES, BONE_COUNT, DEPTH, PARENT_CANDIDATES, TEMPLATE_RULES

_FLIP = np.array([1.0, 1.0, -1.0])
# Bones by depth in the humanoid tree: every parent a bone can have lies in an earlier level.
LEVELS = tuple(np.flatnonzero(DEPTH == d) for d in range(int(DEPTH.max()) + 1))


def unity_point(p):
    """Unity (x, y, z) to Kinect camera space (x, y, -z); works on (..., 3)."""
    return np.asarray(p, dtype=np.float64) * _FLIP


def unity_quaternion(q):
    """Unity (x, y, z, w) to a camera-space (w, x, y, z) quaternion; works on (..., 4)."""
    q = np.asarray(q, dtype=np.float64)
    return np.stack([q[..., 3], -q[..., 0], -q[..., 1], q[..., 2]], axis=-1)


def to_unity_quaternion(q):
    """A camera-space (w, x, y, z) quaternion to Unity (x, y, z, w); the inverse of unity_quaternion."""
    q = np.asarray(q, dtype=np.float64)
    return np.stack([-q[..., 1], -q[..., 2], q[..., 3], q[..., 0]], axis=-1)


def unity_to_blender(p):
    """Unity (x, y, z) to Blender's Z-up (x, z, y)."""
    return y_up_to_z_up(unity_point(p))


class VmcFrame:
    """One frame as received: bones (55, 7) local p.xyz q.xyzw in Unity's axes with a sent
    mask, the root transform (7,) or None, blend-shape values {index: value}, and times."""

    __slots__ = ("bones", "sent", "root", "blends", "arrival", "sender_time")

    def __init__(self, arrival=0.0):
        self.bones = np.zeros((BONE_COUNT, 7))
        self.sent = np.zeros(BONE_COUNT, bool)
        self.root = None
        self.blends = {}
        self.arrival = arrival
        self.sender_time = None


def world_transforms(frame):
    """World positions (55, 3) and rotations (55, 4, w first) in camera space of the bones
    sent (NaN for the others), composing each bone's local transform onto its parent's."""
    local_p = unity_point(frame.bones[:, :3])
    local_q = qt.normalize(unity_quaternion(frame.bones[:, 3:]))
    pos = np.full((BONE_COUNT, 3), np.nan)
    rot = np.full((BONE_COUNT, 4), np.nan)
    if frame.root is not None:
        root_p = unity_point(frame.root[:3])
        root_q = qt.normalize(unity_quaternion(frame.root[3:]))
    else:
        root_p, root_q = np.zeros(3), qt.IDENTITY
    sent = frame.sent
    parents = parent_indices(sent)
    for level in LEVELS:
        ids = level[sent[level]]
        if not ids.size:
            continue
        par = parents[ids]
        top = par < 0
        pp = np.where(top[:, None], root_p, pos[np.maximum(par, 0)])
        pq = np.where(top[:, None], root_q, rot[np.maximum(par, 0)])
        pos[ids] = pp + qt.rotate(pq, local_p[ids])
        rot[ids] = qt.mul(pq, local_q[ids])
    return pos, rot, local_p


def parent_indices(sent):
    """Each bone's parent among the bones sent (-1: the root transform, or not sent itself)."""
    out = np.full(BONE_COUNT, -1)
    for i in range(BONE_COUNT):
        for p in PARENT_CANDIDATES[i]:
            if sent[p]:
                out[i] = p
                break
    return out


def to_sample(frame, timestamp, user_id=0):
    """The frame as a template sample (camera space) with joint orientations, or None without
    Hips (nothing to stand on); joints without their bones: not tracked. It is a RichSample:
    every HumanBodyBone's world position and rotation (fingers, eyes, jaw too) and the
    blend-shape values in force (vmc.bones.TAKE_LAYOUT's order), for takes."""
    if not frame.sent[0]:
        return None
    pos, rot, local_p = world_transforms(frame)
    out_p = np.full((len(JOINTS), 3), np.nan)
    out_o = np.tile(qt.IDENTITY, (len(JOINTS), 1))
    states = np.zeros(len(JOINTS), np.int8)
    sent = frame.sent
    for name, rule in TEMPLATE_RULES.items():
        j = INDEX[name]
        at = [b for b in rule.at if sent[b]]
        if rule.mid and len(at) == len(rule.at):
            out_p[j] = pos[list(at)].mean(axis=0)
            states[j] = TRACKED
        elif at and not rule.mid:
            out_p[j] = pos[at[0]]
            states[j] = TRACKED
        elif rule.extend is not None and sent[rule.extend]:
            e = rule.extend
            out_p[j] = pos[e] + rule.factor * qt.rotate(rot[e], local_p[e])
            states[j] = INFERRED
        orient = next((b for b in rule.orient if sent[b]), None)
        if orient is not None:
            out_o[j] = rot[orient]
    bad = ~np.isfinite(out_p).all(axis=1)
    states[bad] = NOT_TRACKED
    blends = np.full(len(BLEND_SHAPES), np.nan)
    if frame.blends:
        blends[list(frame.blends)] = list(frame.blends.values())
    s = RichSample.of_arrays(float(timestamp), out_p, states, out_o, int(user_id))
    s.bones, s.blends = np.concatenate([pos, rot], axis=1), blends
    return s
