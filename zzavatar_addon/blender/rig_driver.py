"""Any humanoid armature as an avatar: its bone map on the object, and a driver writing its own pose channels."""

import bpy
import numpy as np

from ..core.bone_map import BoneMap, auto_map, require_humanoid
from ..core.errors import ZZError
from ..core.gltf_skeleton import node_names, read_gltf_json, vrm_humanoid
from ..core.rig import Rig
from ..core.skeleton import INDEX, JOINTS, template
from ..motion.rig_avatar import RigAvatar, axis_angle_values, euler_values, leg_scale
from .armature import parent_first

QUATERNION, AXIS_ANGLE = "QUATERNION", "AXIS_ANGLE"
_TEMPLATE_HIP = float(template().position("WAIST")[1] - template().position("ANKLE_LEFT")[1])


def armature_rig(obj):
    """(Rig in armature space, parent-first; rest rotations (B, 3, 3); the pose-bone index of each rig bone)."""
    bones = obj.data.bones
    names = [b.name for b in bones]
    index = {n: i for i, n in enumerate(names)}
    parents = [index[b.parent.name] if b.parent else -1 for b in bones]
    order = parent_first(parents)
    slot = {old: new for new, old in enumerate(order)}
    heads = np.array([tuple(bones[i].head_local) for i in order]).reshape(-1, 3)
    tails = np.array([tuple(bones[i].tail_local) for i in order]).reshape(-1, 3)
    rest = np.array([np.array(bones[i].matrix_local.to_3x3().normalized()) for i in order]).reshape(-1, 3, 3)
    rig = Rig([names[i] for i in order], heads, tails, [-1 if parents[i] < 0 else slot[parents[i]] for i in order])
    pose_index = {pb.name: k for k, pb in enumerate(obj.pose.bones)}
    return rig, rest, np.array([pose_index[n] for n in rig.names], dtype=np.int64)


def stored_map(obj):
    """The BoneMap kept on an armature object, or None."""
    items = obj.zzavatar.bone_map
    if not len(items):
        return None
    return BoneMap({i.name: i.bone for i in items if i.bone},
                   {i.name: i.confidence for i in items}, {i.name: i.how for i in items})


def store_map(obj, bone_map):
    """Keep a BoneMap on the armature object (saved with the .blend): one item per template joint."""
    items = obj.zzavatar.bone_map
    items.clear()
    for joint in JOINTS:
        item = items.add()
        item.name = joint
        item.bone = bone_map.bones.get(joint, "")
        item.confidence = bone_map.confidence.get(joint, 0.0)
        item.how = bone_map.how.get(joint, "")


def check_map(obj, bone_map):
    """Raise a ZZError when a map names bones the armature lacks or lacks the essential joints."""
    absent = [f"{k}: '{v}'" for k, v in bone_map.bones.items() if v not in obj.data.bones]
    if absent:
        raise ZZError(f"armature '{obj.name}' has no bone {absent[0]}"
                      + (f" (and {len(absent) - 1} more)" if len(absent) > 1 else ""))
    require_humanoid(bone_map, f"armature '{obj.name}'")


def vrm_map_of(path):
    """{VRM humanoid bone: node name} of a .vrm file (empty for other files)."""
    if path is None or not str(path).lower().endswith(".vrm"):
        return {}
    doc = read_gltf_json(path)
    names = node_names(doc)
    return {k: names[v] for k, v in vrm_humanoid(doc).items() if 0 <= v < len(names)}


def make_rig_avatar(obj, bone_map=None, vrm=None):
    """Map an armature (automatically unless a map is given), check it and store the map on it."""
    if obj is None or obj.type != "ARMATURE":
        raise ZZError("select one armature to make a ZZavatar avatar of")
    rig, _, _ = armature_rig(obj)
    if not len(rig):
        raise ZZError(f"armature '{obj.name}' has no bones")
    deform = [obj.data.bones[n].use_deform for n in rig.names]
    bone_map = bone_map or auto_map(rig, vrm, deform)
    check_map(obj, bone_map)
    store_map(obj, bone_map)
    obj.zzavatar.driven = True
    return bone_map


class RigDriver:
    """Writes solved poses into a mapped armature's own pose channels (any rotation mode), bulk through foreach_set."""

    def __init__(self, obj):
        self.obj = obj
        bone_map = stored_map(obj)
        if bone_map is None:
            raise ZZError(f"armature '{obj.name}' has no bone map: use Make ZZavatar Avatar")
        check_map(obj, bone_map)
        rig, rest, self.pose_index = armature_rig(obj)
        self.avatar = RigAvatar(rig, rest, bone_map)
        self.skeleton = self.avatar.skeleton
        pose_bones = obj.pose.bones
        self.names = [pb.name for pb in pose_bones]
        self.modes = [pose_bones[n].rotation_mode for n in rig.names]
        self.roots = np.zeros(len(self.names), bool)
        self.roots[self.pose_index[self.avatar.top]] = True
        sk = self.skeleton.positions
        rig_hip = sk[INDEX["WAIST"], 1] - min(sk[INDEX["ANKLE_LEFT"], 1], sk[INDEX["ANKLE_RIGHT"], 1])
        self.translation_scale = float(rig_hip / _TEMPLATE_HIP)   # until the source is measured: the template's size
        self.source_measured = False
        self.origin = None
        self.follow = True
        self.rest_values = self._current()

    def _current(self):
        """The pose channels as they are (put back by rest_pose)."""
        pb = self.obj.pose.bones
        n = len(pb)
        out = {}
        for prop, width in (("rotation_quaternion", 4), ("rotation_euler", 3), ("rotation_axis_angle", 4),
                            ("location", 3)):
            a = np.empty(n * width, np.float32)
            pb.foreach_get(prop, a)
            out[prop] = a
        return out

    def measure_source(self, positions):
        """The root motion's scale from the source's hip height in these template points (F, 25, 3)."""
        self.translation_scale = leg_scale(self.avatar, np.asarray(positions, dtype=np.float64))
        self.source_measured = True

    def values(self, local, translation):
        """Pose-bone quaternions (N, P, 4) and locations (N, P, 3) in pose.bones order for solved locals (N, 25, 4)
        and translations (N, 3); the travel is counted from the first frame's (or the origin kept)."""
        local = np.asarray(local, dtype=np.float64)
        q = self.avatar.pose_quaternions(local)
        t = np.asarray(translation, dtype=np.float64).reshape(-1, 3)
        if self.follow and len(t):
            if self.origin is None:
                self.origin = t[0].copy()
            loc = self.avatar.locations(t - self.origin, self.translation_scale)
        else:
            loc = np.zeros(q.shape[:-1] + (3,))
        quats = np.zeros((len(q), len(self.names), 4))
        quats[..., 0] = 1.0
        locs = np.zeros((len(q), len(self.names), 3))
        quats[:, self.pose_index] = q
        locs[:, self.pose_index] = loc
        return quats, locs

    def basis(self, pose):
        q, loc = self.values(pose.local[None], pose.translation[None])
        return q[0], loc[0]

    def apply(self, pose):
        """Set every bone's channel of its own rotation mode, and the moved bone's location."""
        q, loc = self.basis(pose)
        bones = self.obj.pose.bones
        bones.foreach_set("rotation_quaternion", q.astype(np.float32).ravel())
        modes = [bones[n].rotation_mode for n in self.names]
        if any(m != QUATERNION for m in modes):
            orders = [m if m not in (QUATERNION, AXIS_ANGLE) else "XYZ" for m in modes]
            bones.foreach_set("rotation_euler", euler_values(q, orders).astype(np.float32).ravel())
            bones.foreach_set("rotation_axis_angle", axis_angle_values(q).astype(np.float32).ravel())
        bones.foreach_set("location", loc.astype(np.float32).ravel())
        self.obj.update_tag(refresh={"DATA"})

    def rest_pose(self):
        """Back to the pose channels as they were when the driver was made."""
        bones = self.obj.pose.bones
        for prop, values in self.rest_values.items():
            bones.foreach_set(prop, values)
        self.obj.update_tag(refresh={"DATA"})
        self.origin = None


def driver_for(obj):
    """The driver of an avatar armature: a RigDriver for a mapped rig, else the ZZavatar-named AvatarDriver."""
    if len(obj.zzavatar.bone_map):
        return RigDriver(obj)
    from .driver import AvatarDriver
    try:
        return AvatarDriver(obj)
    except ZZError as exc:
        raise ZZError(f"{exc.message}; for a rig made elsewhere select it and use Make ZZavatar Avatar "
                      "(or untick Driven)") from None
