"""The one F-curve writer: pose-bone keys into Actions in bulk (a new Action, or punched into one), and read back.

Blender 4.2 keeps an Action's F-curves in Action.fcurves; 4.4 and later in a channelbag per
slot (and 5.0 has no Action.fcurves at all): `channels` finds or makes an object's.
"""

import math

import bpy
import numpy as np

from ..core.errors import ZZError
from ..motion import quaternions as qt
from ..takes import timing

INTERPOLATIONS = ("CONSTANT", "LINEAR", "BEZIER")
PUNCH_HANDLES = "AUTO_CLAMPED"    # handle type of the keys a punch-in writes
FRAME_TOLERANCE = 1e-4            # frames: a key this close to a range's end is on it
READ_TOLERANCE = 1e-3             # frames: a key read back (float32) this close to a frame is on it


def scene_rate(scene):
    """The scene's frames per second (fps / fps_base)."""
    return timing.scene_fps(scene.render.fps, scene.render.fps_base)


def channels(action, obj=None, create=False):
    """(fcurves, groups or None, slot or None) of the action's channels for obj: Action.fcurves on
    4.2; on 4.4+ the channelbag of obj's slot (the one assigned, else the one named after obj,
    else, reading, the first; created with create=True). fcurves is None when there are none."""
    if not hasattr(action, "slots"):
        return action.fcurves, None, None
    from bpy_extras import anim_utils
    anim = getattr(obj, "animation_data", None)
    slot = None
    if anim is not None and anim.action == action and anim.action_slot is not None:
        slot = anim.action_slot
    if slot is None and obj is not None:
        slot = next((s for s in action.slots if s.name_display == obj.name), None)
    if slot is None:
        if create:
            slot = action.slots.new(id_type="OBJECT", name=obj.name)
        elif len(action.slots):
            slot = action.slots[0]
    if slot is None:
        return None, None, None
    bag = (anim_utils.action_ensure_channelbag_for_slot(action, slot) if create
           else anim_utils.action_get_channelbag_for_slot(action, slot))
    return (None if bag is None else bag.fcurves), (None if bag is None else bag.groups), slot


def action_fcurves(action, obj=None):
    """The F-curves of an action for obj (see channels), as a list."""
    fcurves = channels(action, obj)[0]
    return [] if fcurves is None else list(fcurves)


def new_action(obj, name, names, frames, quats, locations=None, located=None, interpolation="LINEAR",
               assign=True, keep_modes=False):
    """A new Action keying the pose bones `names` of obj: quaternions (F, B, 4) w-first on every
    bone, locations (F, B, 3) on the bones `located` (B,) bool marks (default: none), at frames (F,).

    assign=True: the armature's action (through a slot on 4.4+) in place of its current one;
    else kept with a fake user, to pick in the Action editor."""
    frames, quats, locations, located = _checked(obj, names, frames, quats, locations, located, interpolation)
    action = bpy.data.actions.new(name)
    if "id_root" in action.bl_rna.properties:
        action.id_root = "OBJECT"
    slot = write_pose(action, obj, names, frames, qt.continuous(quats, axis=0), locations, located, interpolation,
                      keep_modes=keep_modes)
    if assign:
        anim = obj.animation_data or obj.animation_data_create()
        anim.action = action
        if slot is not None:
            anim.action_slot = slot
    else:
        action.use_fake_user = True
    return action


def punch_in(obj, frame_range, names, frames, quats, locations=None, located=None, interpolation="LINEAR"):
    """Replace the keys of obj's current action on frame_range (a, b) by these, at frames within it (see write_pose)."""
    anim = obj.animation_data
    if anim is None or anim.action is None:
        raise ZZError(f"punch-in needs an action on '{obj.name}' to punch into")
    frames, quats, locations, located = _checked(obj, names, frames, quats, locations, located, interpolation)
    write_pose(anim.action, obj, names, frames, quats, locations, located, interpolation, punch=frame_range)
    return anim.action


def _checked(obj, names, frames, quats, locations, located, interpolation):
    if obj is None or getattr(obj, "type", None) != "ARMATURE":
        raise ZZError("baking needs an armature object")
    _interpolation_value(interpolation)
    frames = np.asarray(frames, dtype=np.float64)
    quats = np.asarray(quats, dtype=np.float64)
    names = list(names)
    if quats.shape != (len(frames), len(names), 4):
        raise ZZError(f"quaternions have shape {quats.shape}, expected ({len(frames)}, {len(names)}, 4)")
    if len(frames) == 0:
        raise ZZError("there are no frames to key")
    if np.any(np.diff(frames) <= 0):
        raise ZZError("frames must increase")
    missing = [b for b in names if b not in obj.pose.bones]
    if missing:
        raise ZZError(f"armature '{obj.name}' has no bones {', '.join(missing)}")
    located = np.zeros(len(names), bool) if located is None else np.asarray(located, bool)
    if located.any():
        locations = np.asarray(locations, dtype=np.float64)
        if locations.shape != (len(frames), len(names), 3):
            raise ZZError(f"locations have shape {locations.shape}, expected ({len(frames)}, {len(names)}, 3)")
    return frames, quats, locations, located


def _rotation_channel(quat_path, mode, quats):
    """The data path and values (C, F) of a bone's rotation in its own mode, from quaternions (F, 4)."""
    from ..motion.rig_avatar import axis_angle_values, euler_values
    if mode == "QUATERNION":
        return quat_path, quats.T
    base = quat_path[:-len("rotation_quaternion")]
    if mode == "AXIS_ANGLE":
        return base + "rotation_axis_angle", axis_angle_values(quats).T
    return base + "rotation_euler", np.unwrap(euler_values(quats[:, None], [mode])[:, 0], axis=0).T


def write_pose(action, obj, names, frames, quats, locations, located, interpolation, punch=None,
               keep_modes=False):
    """Key rotation_quaternion of every bone and location of the located ones; returns the slot.
    keep_modes: bones in an Euler or axis-angle mode keep it and get those channels keyed (not with punch).

    punch=None: the channels must be new or empty, keyed in bulk by fill_keys. punch=(a, b): for
    every channel the keys on frames a..b are replaced by these and those outside are kept
    (channels the action lacks are created); the inserted quaternions take the hemisphere of the
    key before a, the kept keys after b are sign-flipped where needed (the same rotation), so
    interpolation into them stays short."""
    fcurves, groups, slot = channels(action, obj, create=True)
    rot_paths, loc_paths = _paths(names)
    modes = [obj.pose.bones[name].rotation_mode for name in names]
    if punch is not None or not keep_modes:
        for name in names:
            obj.pose.bones[name].rotation_mode = "QUATERNION"
        modes = ["QUATERNION"] * len(names)
    if punch is None:   # every F-curve first, then every key
        curves, values = [], []
        for k, name in enumerate(names):
            path, value = _rotation_channel(rot_paths[k], modes[k], quats[:, k])
            curves += [_fcurve(fcurves, groups, path, i, name) for i in range(len(value))]
            values.append(value)
            if located[k]:
                curves += [_fcurve(fcurves, groups, loc_paths[k], i, name) for i in range(3)]
                values.append(locations[:, k].T)
        fill_keys(curves, frames, np.concatenate(values), interpolation)
        return slot
    a, b = punch
    interp, handle = _interpolation_value(interpolation), _enum("handle_left_type", PUNCH_HANDLES)
    quats = _punch_align(fcurves, rot_paths, quats, a)
    for k, name in enumerate(names):
        keyed = [(rot_paths[k], i, quats[:, k, i]) for i in range(4)]
        if located[k]:
            keyed += [(loc_paths[k], i, locations[:, k, i]) for i in range(3)]
        flip_after = False
        rot = [fcurves.find(rot_paths[k], index=i) for i in range(4)]
        if all(c is not None and len(c.keyframe_points) for c in rot):
            after = np.array([c.evaluate(b + 1) for c in rot])
            last_key_after = max(c.keyframe_points[-1].co[0] for c in rot) > b + FRAME_TOLERANCE
            flip_after = last_key_after and float(np.dot(after, quats[-1, k])) < 0
        for path, index, values in keyed:
            fc = _fcurve(fcurves, groups, path, index, name)
            new = _new_keys(frames, values, interp, handle)
            if len(fc.keyframe_points):
                new = _merge(_keys(fc), new, a, b, flip_after and path == rot_paths[k])
            _write(fc, new)
    return slot


def fill_keys(curves, frames, values, interpolation="LINEAR"):
    """Key F-curves in bulk: curves (C,) new or empty F-curves, frames (N,), values (C, N).

    Per curve: keyframe_points.add, foreach_set of float32 co, and of the interpolation as
    uint8 (the raw type of BezTriple.ipo: about 7 times faster than int32) only where
    keyframe_points.add's default (BEZIER) is not the wanted one.
    LINEAR and CONSTANT: nothing else, as Blender's own bake (bpy_extras.anim_utils) writes
    its LINEAR keys: the keys are in order without duplicates (no fcurve.update() needed) and
    the handles, left as keyframe_points.add makes them, take no part in LINEAR or CONSTANT
    evaluation; an edit that calls fcurve.update() recomputes them. BEZIER: fcurve.update()
    computes the auto-clamped handles with the curve's own auto-smoothing setting."""
    values = np.asarray(values)
    n = len(frames)
    if values.shape != (len(curves), n):
        raise ZZError(f"values have shape {values.shape}, expected ({len(curves)}, {n})")
    if not curves or n == 0:
        return
    interp = _interpolation_value(interpolation)
    co = np.empty((len(curves), n, 2), dtype=np.float32)
    co[:, :, 0] = np.asarray(frames, dtype=np.float64)
    co[:, :, 1] = values
    bezier = interpolation == "BEZIER"
    ipo = None
    for c, fc in enumerate(curves):
        kp = fc.keyframe_points
        if len(kp):
            raise ZZError(f"F-curve {fc.data_path}[{fc.array_index}] already has keys")
        kp.add(n)
        if c == 0:
            # keyframe_points.add ignores the user preference (BEZIER on 4.2 to 5.x): check, do not assume
            if kp[0].interpolation != interpolation:
                ipo = np.full(n, interp, dtype=np.uint8)
        kp.foreach_set("co", co[c].ravel())
        if ipo is not None:
            kp.foreach_set("interpolation", ipo)
        if bezier:
            fc.update()


def action_pose(armature, action):
    """Frames (F,), pose-bone quaternions (F, B, 4) and locations (F, B, 3) of an action, bones in
    armature.pose.bones order (a bone without a channel keeps its current value)."""
    fcurves = channels(action, armature)[0]
    curves = [] if fcurves is None else [c for c in fcurves if len(c.keyframe_points)]
    if not curves:
        raise ZZError(f"action '{action.name}' has no keys for '{armature.name}'")
    lo = min(c.keyframe_points[0].co[0] for c in curves)
    hi = max(c.keyframe_points[-1].co[0] for c in curves)
    frames = np.arange(int(math.floor(lo + FRAME_TOLERANCE)), int(math.ceil(hi - FRAME_TOLERANCE)) + 1,
                       dtype=np.float64)
    rot_paths, loc_paths = _paths([pb.name for pb in armature.pose.bones])
    by_path = {(c.data_path, c.array_index): c for c in curves}
    bones = armature.pose.bones
    quats, locs = np.empty((len(frames), len(bones), 4)), np.empty((len(frames), len(bones), 3))
    for k, pb in enumerate(bones):
        euler_path = rot_paths[k][:-len("rotation_quaternion")] + "rotation_euler"
        if pb.rotation_mode not in ("QUATERNION", "AXIS_ANGLE") and any((euler_path, i) in by_path for i in range(3)):
            from ..motion.rig_avatar import quaternions_from_euler
            angles = np.stack([pb.rotation_euler[i] * np.ones(len(frames)) if (euler_path, i) not in by_path
                               else _curve_values(by_path[(euler_path, i)], frames) for i in range(3)], axis=-1)
            quats[:, k] = quaternions_from_euler(angles, pb.rotation_mode)
            for i in range(3):
                c = by_path.get((loc_paths[k], i))
                locs[:, k, i] = pb.location[i] if c is None else _curve_values(c, frames)
            continue
        for i in range(4):
            c = by_path.get((rot_paths[k], i))
            quats[:, k, i] = pb.rotation_quaternion[i] if c is None else _curve_values(c, frames)
        for i in range(3):
            c = by_path.get((loc_paths[k], i))
            locs[:, k, i] = pb.location[i] if c is None else _curve_values(c, frames)
    return frames, qt.normalize(quats), locs


# --- inside ---------------------------------------------------------------------------------

def _interpolation_value(name):
    if name not in INTERPOLATIONS:
        raise ZZError(f"interpolation must be one of {', '.join(INTERPOLATIONS)}, not '{name}'")
    return _enum("interpolation", name)


def _enum(prop, name):
    return bpy.types.Keyframe.bl_rna.properties[prop].enum_items[name].value


def _paths(names):
    esc = [bpy.utils.escape_identifier(n) for n in names]
    return ([f'pose.bones["{e}"].rotation_quaternion' for e in esc],
            [f'pose.bones["{e}"].location' for e in esc])


def _fcurve(fcurves, groups, path, index, group):
    """The F-curve of path[index], made in the bone's group when there is none."""
    fc = fcurves.find(path, index=index)
    if fc is not None:
        return fc
    if groups is None:
        return fcurves.new(path, index=index, action_group=group)
    fc = fcurves.new(path, index=index)
    fc.group = groups.get(group) or groups.new(group)
    return fc


def _keys(fc):
    """An F-curve's keyframes: co (n, 2), handles (n, 2) x 2, interpolation (n,) and handle types."""
    kp = fc.keyframe_points
    n = len(kp)
    co, hl, hr = np.empty(2 * n, np.float32), np.empty(2 * n, np.float32), np.empty(2 * n, np.float32)
    interp, tl, tr = np.empty(n, np.int32), np.empty(n, np.int32), np.empty(n, np.int32)
    kp.foreach_get("co", co)
    kp.foreach_get("handle_left", hl)
    kp.foreach_get("handle_right", hr)
    kp.foreach_get("interpolation", interp)
    kp.foreach_get("handle_left_type", tl)
    kp.foreach_get("handle_right_type", tr)
    return {"co": co.reshape(n, 2), "hl": hl.reshape(n, 2), "hr": hr.reshape(n, 2),
            "interp": interp, "tl": tl, "tr": tr}


def _write(fc, keys):
    """Set an F-curve's keys to exactly `keys` (resizing it in place, then bulk foreach_set)."""
    kp = fc.keyframe_points
    n, have = len(keys["co"]), len(kp)
    if n > have:
        kp.add(n - have)
    for _ in range(have - n):   # only the surplus of a punch-in shorter than what it replaces
        kp.remove(kp[len(kp) - 1], fast=True)
    kp.foreach_set("handle_left_type", keys["tl"])
    kp.foreach_set("handle_right_type", keys["tr"])
    kp.foreach_set("co", keys["co"].astype(np.float32).ravel())
    kp.foreach_set("handle_left", keys["hl"].astype(np.float32).ravel())
    kp.foreach_set("handle_right", keys["hr"].astype(np.float32).ravel())
    kp.foreach_set("interpolation", keys["interp"])
    fc.update()


def _new_keys(frames, values, interp, handle_type):
    n = len(frames)
    co = np.stack([frames, values], axis=1)
    return {"co": co, "hl": co, "hr": co, "interp": np.full(n, interp, np.int32),
            "tl": np.full(n, handle_type, np.int32), "tr": np.full(n, handle_type, np.int32)}


def _punch_align(fcurves, rot_paths, quats, a):
    """Flip each bone's inserted quaternions to the hemisphere of the existing key before a."""
    quats = quats.copy()
    for k, path in enumerate(rot_paths):
        curves = [fcurves.find(path, index=i) for i in range(4)]
        if any(c is None or len(c.keyframe_points) == 0 for c in curves):
            continue
        before = np.array([c.evaluate(a - 1) for c in curves])
        if np.dot(before, quats[0, k]) < 0:
            quats[:, k] *= -1.0
    return quats


def _merge(old, new, a, b, after_flip):
    """Old keys outside [a, b] with the new keys inside, in frame order."""
    x = old["co"][:, 0]
    before, after = x < a - FRAME_TOLERANCE, x > b + FRAME_TOLERANCE
    parts = {}
    for key in old:
        tail = old[key][after]
        if after_flip and key in ("co", "hl", "hr"):
            tail = tail.copy()
            tail[:, 1] *= -1.0
        parts[key] = np.concatenate([old[key][before], new[key], tail])
    return parts


def _curve_values(fc, frames):
    """An F-curve's values at integer frames: its keys by foreach_get when it has one per frame, else evaluate()."""
    kp = fc.keyframe_points
    co = np.empty(2 * len(kp), np.float32)
    kp.foreach_get("co", co)
    co = co.reshape(-1, 2)
    if len(co) == len(frames) and np.allclose(co[:, 0], frames, atol=READ_TOLERANCE):
        return co[:, 1].astype(np.float64)
    return np.array([fc.evaluate(f) for f in frames])
