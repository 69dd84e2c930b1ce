"""Drive an armature from solved poses: the thin bpy apply step, bulk through foreach_set."""

import numpy as np

from ..core.errors import ZZError
from ..core.rig import Rig, rig_to_skeleton
from ..core.skeleton import INDEX
from ..motion.pose import pose_bone_maps

# Y-up (x, y, z) to Blender's Z-up (x, -z, y) as a matrix (core.skeleton.y_up_to_z_up).
_vecdot = getattr(np, "vecdot", None)    # numpy >= 2
_Y_TO_Z_MATRIX = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def armature_skeleton(obj):
    """The armature's rest skeleton in armature space, Y-up (Kinect camera axes), as a .sk."""
    bones = obj.data.bones
    names = [b.name for b in bones]
    bad = [n for n in names if n not in INDEX]
    if bad:
        raise ZZError(f"armature '{obj.name}': bone '{bad[0]}' is not one of the 25 ZZavatar joints "
                      "(bones are named after the joint at their tail)")
    index = {n: i for i, n in enumerate(names)}
    heads = np.array([b.head_local for b in bones], dtype=np.float64)
    tails = np.array([b.tail_local for b in bones], dtype=np.float64)
    parents = [index[b.parent.name] if b.parent else -1 for b in bones]
    return rig_to_skeleton(Rig(names, heads, tails, parents))


class AvatarDriver:
    """Writes SolvedPoses (Y-up, skeleton joint order) into an armature's pose bones."""

    def __init__(self, obj):
        self.obj = obj
        self.skeleton = armature_skeleton(obj)
        pose_bones = obj.pose.bones
        self.names = [pb.name for pb in pose_bones]
        self.order = np.array([self.skeleton.index[n] for n in self.names])
        self.rest = np.array([np.array(pb.bone.matrix_local.to_3x3().normalized()) for pb in pose_bones])
        self.roots = np.array([pb.parent is None for pb in pose_bones])
        for pb in pose_bones:
            pb.rotation_mode = "QUATERNION"
        self.origin = None
        self.follow = True   # the avatar's position follows the user's torso
        # Constants of the per-tick conversion, computed once: per pose bone the 4x4 map
        # local (Y-up, skeleton order) -> rotation_quaternion, conj(D) * local * D with
        # D = C^-1 * B (C: Y-up to Z-up, B: the bone's rest rotation); the root bones'
        # B^T for their locations.
        self._maps = pose_bone_maps(self.rest)
        self._root_rt = np.ascontiguousarray(np.swapaxes(self.rest[self.roots], 1, 2))
        self._locations = np.zeros((len(self.names), 3))
        self._root_index = np.flatnonzero(self.roots)
        # apply()'s location rows: a slice for the usual single root (a cheaper write).
        r = self._root_index
        self._root_rows = slice(int(r[0]), int(r[0]) + 1) if len(r) == 1 else r
        self._locations32 = np.zeros((len(self.names), 3), np.float32)
        # apply()'s buffers: the gathered locals, the pose-bone quaternions as foreach_set takes them
        self._local_buf = np.zeros((len(self.names), 4, 1))
        self._local_view = self._local_buf[:, :, 0]
        self._quats32 = np.zeros((len(self.names), 4, 1), np.float32)
        self._quats32_flat = self._quats32.reshape(-1)
        self._locations32_flat = self._locations32.reshape(-1)
        self._root_rt_rows = [m.tolist() for m in self._root_rt]     # for the usual single root, in floats

    def basis(self, pose):
        """Pose-bone rotation_quaternion (B, 4) and location (B, 3) values for a solved pose."""
        quats = self._quaternions(pose)
        locations = self._locations.copy()
        move = self._root_locations(pose)
        if move is not None:
            locations[self._root_index] = move
        return quats, locations

    def _quaternions(self, pose):
        local = pose.local.take(self.order, 0)
        if _vecdot is not None:
            return _vecdot(self._maps, local[:, None, :])
        return (self._maps @ local[:, :, None])[:, :, 0]

    def _root_locations(self, pose):
        """The root bones' locations (R, 3) following the user's torso, or None when not following."""
        if not self.follow:
            return None
        move = _Y_TO_Z_MATRIX.dot(pose.translation)
        if self.origin is None:
            self.origin = move.copy()
        move -= self.origin
        return self._root_rt.dot(move)

    def apply(self, pose):
        """Set every pose bone in one foreach_set per property (the others' locations stay 0)."""
        locations = self._locations32
        if len(self._root_index) == 1 and self.follow:
            # _root_locations in floats (numpy's per-call cost dominates on 3-vectors)
            x, y, z = pose.translation.tolist()
            if self.origin is None:
                self.origin = np.array([x, -z, y])
            ox, oy, oz = self.origin.tolist()
            mx, my, mz = x - ox, -z - oy, y - oz
            locations[self._root_rows] = [[r[0] * mx + r[1] * my + r[2] * mz for r in self._root_rt_rows[0]]]
        else:
            move = self._root_locations(pose)
            locations[self._root_rows] = 0.0 if move is None else move
        bones = self.obj.pose.bones
        # _quaternions, written straight into the float32 buffer foreach_set reads
        pose.local.take(self.order, 0, out=self._local_view)
        np.matmul(self._maps, self._local_buf, out=self._quats32)
        bones.foreach_set("rotation_quaternion", self._quats32_flat)
        bones.foreach_set("location", self._locations32_flat)
        self.obj.update_tag(refresh={"DATA"})

    def rest_pose(self):
        """Back to the rest pose."""
        count = len(self.names)
        quats = np.tile(np.array([1, 0, 0, 0], dtype=np.float32), count)
        self.obj.pose.bones.foreach_set("rotation_quaternion", quats)
        self.obj.pose.bones.foreach_set("location", np.zeros(count * 3, dtype=np.float32))
        self.obj.update_tag(refresh={"DATA"})
        self.origin = None
