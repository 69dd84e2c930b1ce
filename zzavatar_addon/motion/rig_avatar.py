"""Any mapped humanoid rig as an avatar: its rest pose as a template skeleton, solved poses to its own pose channels.

Rest-pose matching: the solver's skeleton is the 25 template joints placed on the rig's own
rest pose (each mapped bone's head; a joint with no bone along the template's direction), in
the template's facing (up, then the left from the hips: a rig lying Z-up in a Y-up file or
facing +X is turned, never modified). The solver rotates each template bone from that rest
onto the observed direction, so each rig bone turns by the rotation of the template bone
running from its head to the head of its mapped child (its head-to-child direction, whatever
its roll or local axes): a T-pose source straightens an A-pose rig's arms at rest and nothing
else. Bones the map leaves out keep their rest relative to their parent (clavicles, twist
bones, fingers, extra spine bones). The root translation moves the rig's top bone, scaled by
the rig's hip height over the source's.
"""

import numpy as np

from ..core.bvh_format import euler_from_matrices
from ..core.skeleton import INDEX, JOINTS, Skeleton, template, z_up_to_y_up
from . import quaternions as qt
from .pose import Rig as SolverRig

# The template bone (named after its tail joint) whose rotation each mapped role takes.
DRIVE = {"WAIST": "WAIST", "ROOT": "TORSO", "TORSO": "TORSO", "NECK": "NECK", "HEAD": "HEAD"}
for _s in ("LEFT", "RIGHT"):
    DRIVE.update({f"SHOULDER_{_s}": f"ELBOW_{_s}", f"ELBOW_{_s}": f"WRIST_{_s}", f"WRIST_{_s}": f"HAND_{_s}",
                  f"HAND_{_s}": f"INDEX_{_s}", f"INDEX_{_s}": f"INDEX_{_s}", f"THUMB_{_s}": f"THUMB_{_s}",
                  f"HIP_{_s}": f"KNEE_{_s}", f"KNEE_{_s}": f"ANKLE_{_s}", f"ANKLE_{_s}": f"FOOT_{_s}"})
# Limbs whose directions the figures compare: (name, from joint, to joint) on the template skeleton.
LIMBS = (("spine", "ROOT", "TORSO"), ("neck", "TORSO", "NECK"),
         ("upper_arm.L", "SHOULDER_LEFT", "ELBOW_LEFT"), ("forearm.L", "ELBOW_LEFT", "WRIST_LEFT"),
         ("upper_arm.R", "SHOULDER_RIGHT", "ELBOW_RIGHT"), ("forearm.R", "ELBOW_RIGHT", "WRIST_RIGHT"),
         ("thigh.L", "HIP_LEFT", "KNEE_LEFT"), ("shin.L", "KNEE_LEFT", "ANKLE_LEFT"),
         ("thigh.R", "HIP_RIGHT", "KNEE_RIGHT"), ("shin.R", "KNEE_RIGHT", "ANKLE_RIGHT"))
_Y_TO_Z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
# The template's facing in Blender's Z-up: left -X, up +Z, forward +Y.
_CANON = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]).T   # columns left, up, forward


def _unit(v):
    n = np.linalg.norm(v)
    return v / n if n > 1e-12 else v


def _snap(v):
    k = int(np.argmax(np.abs(v)))
    a = np.zeros(3)
    a[k] = np.sign(v[k]) or 1.0
    return a


class RigAvatar:
    """A rig (core.rig.Rig, armature space), its rest rotations (B, 3, 3) and a BoneMap, ready to drive."""

    def __init__(self, rig, rest_rotations, bone_map):
        self.rig = rig
        self.names = list(rig.names)
        self.rest = np.asarray(rest_rotations, dtype=np.float64)
        self.map = {role: rig.index[b] for role, b in bone_map.bones.items() if b in rig.index}
        heads = rig.heads
        m = self.map
        height = float(np.ptp(np.vstack([rig.heads, rig.tails]), axis=0).max()) or 1.0
        self.height = height
        # The rig's own frame: up snapped to an axis, left from the hips (or shoulders) across it.
        top = next((m[r] for r in ("HEAD", "NECK", "TORSO") if r in m), None)
        up = _snap(heads[top] - heads[m["WAIST"]]) if top is not None and "WAIST" in m else np.array([0, 0, 1.0])
        left = np.zeros(3)
        for key in ("HIP", "SHOULDER"):
            if f"{key}_LEFT" in m and f"{key}_RIGHT" in m and not left.any():
                left = heads[m[f"{key}_LEFT"]] - heads[m[f"{key}_RIGHT"]]
        left = _unit(left - up * np.dot(left, up)) if np.linalg.norm(left) > 1e-9 else np.cross(up, [0, -1.0, 0])
        frame = np.stack([left, up, np.cross(left, up)], axis=1)
        self.facing = _CANON @ frame.T               # armature space -> the template's facing (Z-up)
        self.skeleton = Skeleton(JOINTS, template().parents(), z_up_to_y_up(self._points() @ self.facing.T))
        # Per rig bone: the template bone it follows (-1: it keeps its rest relative to its parent).
        self.drive = np.full(len(rig), -1)
        for role, b in m.items():
            if role in DRIVE:
                self.drive[b] = INDEX[DRIVE[role]]
        # ... and so the template bone whose rotation it has: its own, else its nearest driven ancestor's.
        self.follows = self.drive.copy()
        for b, p in enumerate(rig.parents):
            if self.follows[b] < 0 and p >= 0:
                self.follows[b] = self.follows[p]
        # Y-up template space -> armature space, for rotations (as a quaternion) and translations.
        self.to_armature = self.facing.T @ _Y_TO_Z
        self._g = qt.from_matrix(self.to_armature)
        self._b = qt.from_matrix(self.rest)
        self.solver_rig = SolverRig(self.skeleton)
        self.top = self._top_bone()
        self.roots = np.zeros(len(rig), bool)
        self.roots[self.top] = True

    def _top_bone(self):
        """The bone the root motion moves: the top of the hips' ancestry (the root bone, else the hips)."""
        i = self.map.get("WAIST", 0)
        while self.rig.parents[i] >= 0:
            i = self.rig.parents[i]
        return i

    def _end(self, role, toward=None):
        """Where a role's bone ends: its tail, or (a leaf of no length) one tenth of the height along its parent's direction."""
        b = self.map[role]
        head, tail = self.rig.heads[b], self.rig.tails[b]
        if np.linalg.norm(tail - head) > 0.02 * self.height:
            return tail
        p = self.rig.parents[b]
        d = _unit(head - self.rig.heads[p]) if p >= 0 else np.array([0, 0, 1.0])
        return head + d * 0.1 * self.height

    def _points(self):
        """The 25 template joints on the rig's rest pose (armature space)."""
        m, h = self.map, self.rig.heads
        pts = {}
        for role in ("WAIST", "ROOT"):
            if role in m:
                pts[role] = h[m[role]]
        if "NECK" in m:
            pts["TORSO"] = h[m["NECK"]]
        elif "TORSO" in m:
            pts["TORSO"] = self._end("TORSO")
        if "HEAD" in m:
            pts["NECK"] = h[m["HEAD"]]
            pts["HEAD"] = 0.5 * (h[m["HEAD"]] + self._end("HEAD"))
        elif "NECK" in m:
            pts["NECK"] = self._end("NECK")
        for s in ("LEFT", "RIGHT"):
            for role in ("SHOULDER", "ELBOW", "WRIST", "HIP", "KNEE", "ANKLE"):
                if f"{role}_{s}" in m:
                    pts[f"{role}_{s}"] = h[m[f"{role}_{s}"]]
            for role, after in (("HAND", "WRIST"), ("FOOT", "ANKLE")):
                if f"{role}_{s}" in m:
                    pts[f"{role}_{s}"] = h[m[f"{role}_{s}"]]
                elif f"{after}_{s}" in m:
                    pts[f"{role}_{s}"] = self._end(f"{after}_{s}")
            for role in ("INDEX", "THUMB"):
                if f"{role}_{s}" in m:
                    pts[f"{role}_{s}"] = self._end(f"{role}_{s}")
        # Joints without a bone: from their parent along the template's direction, at the rig's scale.
        tpl = template()
        tpl_pos = {n: tpl.positions[i] for i, n in enumerate(tpl.names)}
        canon = self.facing_inverse_template()
        scale = self.height / 1.87
        for name in [tpl.names[i] for i in tpl.order]:
            if name in pts:
                continue
            parent = tpl.parent(name)
            base = pts.get(parent, h[m["WAIST"]] if "WAIST" in m else np.zeros(3))
            offset = tpl_pos[name] - (tpl_pos[parent] if parent else np.zeros(3))
            pts[name] = base + canon @ offset * scale if parent else base
        return np.array([pts[n] for n in JOINTS])

    def facing_inverse_template(self):
        """Y-up template vectors to armature space (the inverse of the facing and of Y-up to Z-up)."""
        return self.facing.T @ _Y_TO_Z

    # -- solved poses to pose channels ----------------------------------------------------------

    def world_quaternions(self, local):
        """Armature-space rotations from rest (..., B, 4) of every rig bone, for template locals (..., 25, 4)."""
        world = self.solver_rig.world_from_local(np.asarray(local, dtype=np.float64))
        g = np.broadcast_to(self._g, world.shape)
        arm = qt.mul(g, qt.mul(world, qt.conj(g)))
        out = arm[..., np.maximum(self.follows, 0), :]
        out[..., self.follows < 0, :] = qt.IDENTITY
        return out

    def pose_quaternions(self, local):
        """Pose-bone rotation_quaternion values (..., B, 4) for template locals (..., 25, 4)."""
        w = self.world_quaternions(local)
        parents = np.array(self.rig.parents)
        pw = np.where((parents >= 0)[:, None], w[..., np.maximum(parents, 0), :], qt.IDENTITY)
        rel = qt.mul(qt.conj(pw), w)
        b = np.broadcast_to(self._b, rel.shape)
        return qt.normalize(qt.mul(qt.conj(b), qt.mul(rel, b)))

    def locations(self, translation, scale=1.0):
        """Pose-bone locations (..., B, 3): the top bone moved by a Y-up template translation (..., 3)."""
        t = np.asarray(translation, dtype=np.float64) * scale
        move = t @ self.to_armature.T
        out = np.zeros(t.shape[:-1] + (len(self.rig), 3))
        out[..., self.top, :] = move @ self.rest[self.top]
        return out


def euler_values(quats, orders):
    """rotation_euler values (..., B, 3) of pose-bone quaternions for Blender Euler orders ('XYZ', ...) per bone."""
    m = qt.to_matrix(np.asarray(quats, dtype=np.float64))
    out = np.zeros(m.shape[:-2] + (3,))
    for order in set(orders):
        cols = [k for k, o in enumerate(orders) if o == order]
        # Blender's 'XYZ' applies X first: R = Rz Ry Rx, the BVH order 'ZYX'.
        angles = euler_from_matrices(m[..., cols, :, :], order[::-1])
        for j, axis in enumerate(order[::-1]):
            out[..., cols, "XYZ".index(axis)] = angles[..., j]
    return out


def quaternions_from_euler(angles, order):
    """Quaternions (..., 4) of rotation_euler values (..., 3) in a Blender order (its first letter applied first)."""
    angles = np.asarray(angles, dtype=np.float64)
    q = np.broadcast_to(qt.IDENTITY, angles.shape[:-1] + (4,)).copy()
    for axis in order:
        k = "XYZ".index(axis)
        unit = np.zeros(angles.shape[:-1] + (3,))
        unit[..., k] = 1.0
        q = qt.mul(qt.from_axis_angle(unit, angles[..., k]), q)
    return q


def axis_angle_values(quats):
    """rotation_axis_angle values (..., 4): angle, then the axis."""
    q = qt.normalize(np.asarray(quats, dtype=np.float64))
    q = np.where(q[..., :1] < 0, -q, q)
    angle = 2.0 * np.arccos(np.clip(q[..., 0], -1.0, 1.0))
    s = np.sqrt(np.maximum(1.0 - q[..., 0] ** 2, 0.0))
    axis = np.where(s[..., None] > 1e-9, q[..., 1:] / np.maximum(s, 1e-12)[..., None], [0.0, 1.0, 0.0])
    return np.concatenate([angle[..., None], axis], axis=-1)


def leg_scale(rig_avatar, positions):
    """The root motion's scale: the rig's hip height over the source's (template points (F, 25, 3), Y-up)."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, len(JOINTS), 3)
    hip = p[:, INDEX["WAIST"], 1]
    feet = np.fmin(p[:, INDEX["ANKLE_LEFT"], 1], p[:, INDEX["ANKLE_RIGHT"], 1])
    legs = []
    for s in ("LEFT", "RIGHT"):
        a, b, c = (p[:, INDEX[f"{j}_{s}"]] for j in ("HIP", "KNEE", "ANKLE"))
        legs.append(np.linalg.norm(b - a, axis=-1) + np.linalg.norm(c - b, axis=-1))
    with np.errstate(all="ignore"):
        source = float(np.nanmedian(hip - feet)) if np.isfinite(hip - feet).any() else float("nan")
    sk = rig_avatar.skeleton
    rig_hip = sk.positions[INDEX["WAIST"], 1] - min(sk.positions[INDEX["ANKLE_LEFT"], 1],
                                                    sk.positions[INDEX["ANKLE_RIGHT"], 1])
    if not (np.isfinite(source) and source > 1e-6):
        return 1.0
    return float(rig_hip / source)
