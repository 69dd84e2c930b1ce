"""Re-solve a recorded take onto any avatar as an Action (optionally zero-phase, or punched in), and export Actions to BVH.

The take is solved without Blender (session/offline.py: the live session's pipeline, or the
solver over the whole take), converted with the avatar's rest rotations exactly as the
session's AvatarDriver writes pose bones, resampled to one key per scene frame over the
take's duration, and keyed by keyframes.py: quaternion rotations for every bone and
locations for the root-level bones. This module makes the data-blocks.

Where the result goes:

* ``replace=True`` (default): a new Action named after the take, assigned to the
  armature (through a slot on Blender 4.4+) in place of its current action, which loses
  that user (Blender drops it on save unless something else uses it or it has a fake user).
* ``replace=False``: a new Action with a fake user, not assigned; the armature keeps its
  current action and the new one is there to pick in the Action editor.
* ``frame_range=(a, b)``: punch-in. The armature's current action is edited in place:
  for every baked channel, the keys on frames a..b are replaced by the take's keys on
  those frames and the keys outside are kept (channels the action lacks are created). The
  take starts at ``start_frame`` (default ``a``). The inserted quaternions take the
  hemisphere of the key before ``a``; the kept keys after ``b`` are sign-flipped if needed
  (same rotation) so interpolation into them stays short. Returns that action.
"""

import bpy
import numpy as np

from ..core import kinematics
from ..core.bvh_format import write_bvh
from ..core.errors import ZZError
from ..core.rig import Rig, posed_rig_to_bvh
from ..motion import quaternions as qt
from ..motion.pose import pose_bone_values
from ..session import catalog, offline
from .rig_driver import RigDriver, driver_for
from .keyframes import INTERPOLATIONS, action_pose, new_action, punch_in, scene_rate

RESAMPLED = 0.85    # of the progress: the take solved and resampled to frames; keying takes the rest


def solve_take(armature, take, *, solver=catalog.DEFAULT_SOLVER, filters=None, zero_phase=False, user_id=None,
               facing=catalog.DEFAULT_FACING, progress=None, per_sample=False):
    """Timestamps (N,), pose-bone quaternions (N, B, 4), locations (N, B, 3) and the driver (AvatarDriver or
    RigDriver) of a take on an armature (offline.solve_take on the armature's skeleton, then the driver's conversion)."""
    driver = driver_for(armature)
    motion = offline.motion_of(take)
    times, local, translation = offline.solve_take(motion, driver.skeleton, solver=solver, filters=filters,
                                                   zero_phase=zero_phase, user_id=user_id, facing=facing,
                                                   progress=progress, per_sample=per_sample)
    if isinstance(driver, RigDriver):
        # The root's travel scaled by the rig's hip height over the source's.
        driver.measure_source(motion.positions)
        quats, locs = driver.values(local, translation)
        return times, quats, locs, driver
    quats, locs, driver.origin = pose_bone_values(local, translation, driver.order, driver.rest, driver.roots,
                                                  driver.origin, driver.follow)
    return times, quats, locs, driver


def bake_take(armature, take, *, scene, solver=catalog.DEFAULT_SOLVER, filters=None, zero_phase=False,
              interpolation="LINEAR", name=None, start_frame=None, replace=True, frame_range=None,
              progress=None, user_id=None, facing=catalog.DEFAULT_FACING):
    """Re-solve a take (Take, Recording or .zztake/.csv/.bvh path) onto an armature as an Action; see the module docstring."""
    if armature is None or getattr(armature, "type", None) != "ARMATURE":
        raise ZZError("baking needs an armature object")
    if interpolation not in INTERPOLATIONS:
        raise ZZError(f"interpolation must be one of {', '.join(INTERPOLATIONS)}, not '{interpolation}'")
    report = progress or (lambda fraction: None)
    punch = None
    if frame_range is not None:
        a, b = (int(round(v)) for v in frame_range)
        if b < a:
            raise ZZError(f"punch-in frame range {a}..{b} is empty")
        anim = armature.animation_data
        if anim is None or anim.action is None:
            raise ZZError(f"punch-in needs an action on '{armature.name}' to punch into")
        punch = (a, b)
    motion = offline.motion_of(take)
    report(0.0)
    times, quats, locs, driver = solve_take(armature, motion, solver=solver, filters=filters,
                                            zero_phase=zero_phase, user_id=user_id, facing=facing,
                                            progress=report)
    start = (scene.frame_start if punch is None else punch[0]) if start_frame is None else start_frame
    frames, q, loc = offline.on_frames(times, quats, locs, scene_rate(scene), start, punch)
    report(RESAMPLED)
    if punch is not None:
        action = punch_in(armature, punch, driver.names, frames, q, loc, driver.roots, interpolation)
    else:
        action = new_action(armature, name or getattr(motion, "name", None) or "Take", driver.names, frames,
                            q, loc, driver.roots, interpolation, assign=replace,
                            keep_modes=isinstance(driver, RigDriver))
    report(1.0)
    return action


def posed_armature(armature, quats, locs):
    """Armature-space bone rotations from rest (F, B, 3, 3) and posed heads (F, B, 3) of pose-bone values."""
    bones = [pb.bone for pb in armature.pose.bones]
    index = {b.name: k for k, b in enumerate(bones)}
    parents = [index[b.parent.name] if b.parent else -1 for b in bones]
    rest = np.array([np.array(b.matrix_local.to_3x3().normalized()) for b in bones])
    heads = np.array([tuple(b.head_local) for b in bones])
    local = rest @ qt.to_matrix(quats) @ np.swapaxes(rest, 1, 2)      # each bone's basis in armature axes
    offsets = heads - heads[np.maximum(parents, 0)] * (np.array(parents) >= 0)[:, None]
    offsets = offsets + np.einsum("bij,fbj->fbi", rest, locs)
    return kinematics.forward(parents, offsets, local)


def export_action_bvh(armature, action, path, *, scene=None):
    """Write an action on an armature to a BVH (armature space, Blender's Z-up, metres); returns the frame count."""
    scene = scene or bpy.context.scene
    frames, quats, locs = action_pose(armature, action)
    world, heads = posed_armature(armature, quats, locs)
    bones = [pb.bone for pb in armature.pose.bones]
    names = [b.name for b in bones]
    index = {n: k for k, n in enumerate(names)}
    rig = Rig(names, [tuple(b.head_local) for b in bones], [tuple(b.tail_local) for b in bones],
              [index[b.parent.name] if b.parent else -1 for b in bones])
    bvh = posed_rig_to_bvh(rig, world, heads, frame_time=1.0 / scene_rate(scene))
    try:
        write_bvh(bvh, path)
    except OSError as exc:
        raise ZZError(f"cannot write: {exc}", path) from None
    return len(frames)
