"""Rigs made elsewhere as avatars: imported through Blender's importers, mapped, baked with CMU motion and measured
from Blender's evaluated pose; bad input refused with the scene unchanged."""

import json

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from zzavatar_addon.blender.bake import bake_take  # noqa: E402
from zzavatar_addon.blender.character import import_character  # noqa: E402
from zzavatar_addon.blender.rig_driver import driver_for, make_rig_avatar, stored_map  # noqa: E402
from zzavatar_addon.core.errors import ZZError  # noqa: E402
from zzavatar_addon.core.skeleton import INDEX, z_up_to_y_up  # noqa: E402
from zzavatar_addon.motion.rig_avatar import LIMBS, leg_scale  # noqa: E402
from zzavatar_addon.session import offline  # noqa: E402
from zzavatar_addon.takes import timing  # noqa: E402

from ..conftest import shared_file  # noqa: E402
from .conftest import datablock_counts  # noqa: E402

RIGS = {"metarig": ("rigs", "metarig_male_base_mesh.glb"), "kaykit": ("rigs", "kaykit_manny"),
        "vrm": ("rigs", "vrm1_debug_robot.vrm"), "makehuman": ("rigs", "makehuman_cmu_rig.dae")}
MOTIONS = {"wave": "cmu_13_26_wave.bvh", "walk": "cmu_12_01_walk.bvh"}
RATE = 25                     # PAL: frames fall between the 120 fps samples, keys are interpolated
FIGURES = {}     # (rig, motion) -> figures, printed at the end of the module


def rig_path(which):
    path = shared_file(*RIGS[which])
    if path.is_dir():
        path = next(path.glob("*.gltf"))
    if path.suffix == ".dae" and bpy.app.version >= (5, 0, 0):
        pytest.skip("Collada import was removed in Blender 5.0")
    return path


# Where each template joint of a limb sits on the rig: the bone carrying it and whether it is the bone's head.
def _carrier(avatar, joint):
    m = avatar.map
    if joint == "TORSO":
        return m.get("NECK", m.get("TORSO"))
    if joint == "NECK":
        return m.get("HEAD", m.get("NECK"))
    return m[joint]


def _posed_points(arm, avatar, joints):
    """Armature-space posed positions of template joints, from Blender's evaluated pose bones."""
    out = {}
    rest_pts = avatar._points()
    for j in joints:
        b = _carrier(avatar, j)
        pb = arm.pose.bones[avatar.names[b]]
        posed = np.array(pb.matrix)
        rest = np.array(pb.bone.matrix_local)
        p = np.append(rest_pts[INDEX[j]], 1.0)
        out[j] = (posed @ np.linalg.inv(rest) @ p)[:3]
    return out


def measure(arm, motion_path, scene, step=2):
    """Limb direction errors (degrees) per limb, the hips path error (fraction of the path) and mesh motion."""
    driver = driver_for(arm)
    avatar = driver.avatar
    motion = offline.motion_of(motion_path)
    times = np.asarray(motion.timestamps)
    pos = np.asarray(motion.positions).reshape(len(times), -1, 3)
    frames, ftimes = timing.frame_grid(times, RATE, scene.frame_start)
    joints = sorted({j for _, a, b in LIMBS for j in (a, b)})
    # A limb counts where the rig has its bone (a rig without a neck bone has no neck to measure).
    limbs = [limb for limb in LIMBS if limb[0] != "neck" or "NECK" in avatar.map]
    errors = {name: [] for name, _, _ in limbs}
    hips, src_root = [], []
    meshes = [o for o in bpy.data.objects if o.type == "MESH" and o.find_armature() is arm]
    verts = []
    scale = leg_scale(avatar, pos)
    for k in range(0, len(frames), step):
        scene.frame_set(int(frames[k]))
        src = np.array([[np.interp(ftimes[k], times, pos[:, j, c]) for c in range(3)] for j in range(pos.shape[1])])
        pts = _posed_points(arm, avatar, joints)
        for name, a, b in limbs:
            d = z_up_to_y_up(avatar.facing @ (pts[b] - pts[a]))
            e = src[INDEX[b]] - src[INDEX[a]]
            cos = np.dot(d, e) / (np.linalg.norm(d) * np.linalg.norm(e))
            errors[name].append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
        top = arm.pose.bones[avatar.names[avatar.top]]
        hips.append(z_up_to_y_up(avatar.facing @ np.array(top.head)))
        src_root.append(src[INDEX["ROOT"]])
        if meshes and k in (0, (len(frames) // 2) // step * step):
            dg = bpy.context.evaluated_depsgraph_get()
            ev = meshes[0].evaluated_get(dg)
            verts.append(np.array([tuple(v.co) for v in ev.data.vertices]))
    hips = np.array(hips) - hips[0]
    path = (np.array(src_root) - src_root[0]) * scale
    length = max(float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()), 1e-9)
    moved = float(np.abs(verts[1] - verts[0]).max()) if len(verts) == 2 else None
    return errors, float(np.abs(hips - path).max() / max(length, avatar.height * 0.05)), moved


@pytest.mark.parametrize("motion", sorted(MOTIONS))
@pytest.mark.parametrize("which", sorted(RIGS))
def test_bake_follows_the_source(which, motion):
    scene = bpy.context.scene
    scene.render.fps = RATE
    arm, bone_map = import_character(bpy.context, rig_path(which))
    rest_modes = [pb.rotation_mode for pb in arm.pose.bones]
    rest_local = {b.name: (tuple(b.head_local), tuple(b.tail_local)) for b in arm.data.bones}
    source = shared_file("bvh", MOTIONS[motion])
    action = bake_take(arm, source, scene=scene)
    assert arm.animation_data.action is action
    errors, hips, moved = measure(arm, source, scene)
    every = np.concatenate(list(errors.values()))
    FIGURES[(which, motion, bpy.app.version_string)] = (float(np.median(every)), float(np.percentile(every, 95)),
                                                        hips, moved)
    print(f"\n{which} {motion} Blender {bpy.app.version_string}: limb error median {np.median(every):.4f} "
          f"p95 {np.percentile(every, 95):.4f} max {np.max(every):.3f} deg, hips path {100 * hips:.3f}% of the path, mesh moved {moved}")
    for name, v in errors.items():
        assert np.median(v) < 2.0 and np.percentile(v, 95) < 5.0, name
    assert hips < 0.05
    if which != "vrm":             # the VRM robot is not skinned
        assert moved is not None and moved > 0.05 * driver_for(arm).avatar.height
    # Nothing of the character changed: its rest bones and rotation modes are the file's.
    assert [pb.rotation_mode for pb in arm.pose.bones] == rest_modes
    assert {b.name: (tuple(b.head_local), tuple(b.tail_local)) for b in arm.data.bones} == rest_local


def test_euler_bones_are_driven_in_their_own_mode():
    scene = bpy.context.scene
    scene.render.fps = RATE
    arm, _ = import_character(bpy.context, rig_path("kaykit"))
    for pb in arm.pose.bones:
        pb.rotation_mode = "YXZ" if "arm" in pb.name else "QUATERNION"
    source = shared_file("bvh", MOTIONS["wave"])
    bake_take(arm, source, scene=scene)
    assert arm.pose.bones["upperarm.l"].rotation_mode == "YXZ"
    paths = {c.data_path for c in arm.animation_data.action.fcurves} if hasattr(
        arm.animation_data.action, "fcurves") else set()
    errors, _, _ = measure(arm, source, scene, step=6)
    for name in ("upper_arm.L", "forearm.L", "upper_arm.R", "forearm.R"):
        assert np.percentile(errors[name], 95) < 5.0, name
    if paths:
        assert 'pose.bones["upperarm.l"].rotation_euler' in paths


def test_map_is_stored_edited_and_saved_as_preset(tmp_path):
    arm, bone_map = import_character(bpy.context, rig_path("metarig"))
    assert stored_map(arm).bones == bone_map.bones
    # Edited with the picker: the neck moved to another bone, kept on the object.
    item = next(i for i in arm.zzavatar.bone_map if i.name == "NECK")
    item.bone = "spine.003"
    assert stored_map(arm).bones["NECK"] == "spine.003"
    path = tmp_path / "metarig.json"
    bpy.ops.zzavatar.save_bone_map(filepath=str(path))
    assert json.loads(path.read_text())["bones"]["NECK"] == "spine.003"
    item.bone = "spine.004"
    assert bpy.ops.zzavatar.load_bone_map(filepath=str(path)) == {"FINISHED"}
    assert stored_map(arm).bones["NECK"] == "spine.003"
    blend = tmp_path / "saved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    arm = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    assert stored_map(arm).bones["NECK"] == "spine.003"


def _chain_armature(name, n):
    data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, data)
    bpy.context.collection.objects.link(obj)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    prev = None
    for i in range(n):
        eb = data.edit_bones.new(f"Bone.{i:03d}")
        eb.head, eb.tail = (0, 0, 0.3 * i), (0, 0, 0.3 * (i + 1))
        eb.parent = prev
        prev = eb
    bpy.ops.object.mode_set(mode="OBJECT")
    return obj


def test_bad_input_one_line_and_scene_unchanged(tmp_path):
    chain = _chain_armature("chain", 4)
    for o in bpy.context.view_layer.objects:
        o.select_set(o is chain)
    before = datablock_counts()
    with pytest.raises(RuntimeError, match="no humanoid structure"):
        bpy.ops.zzavatar.make_rig_avatar()
    assert not len(chain.zzavatar.bone_map)
    other = _chain_armature("other", 3)
    chain.select_set(True)
    other.select_set(True)
    with pytest.raises(RuntimeError, match="2 armatures are selected"):
        bpy.ops.zzavatar.make_rig_avatar()
    before = datablock_counts()
    for bad, message in ((tmp_path / "missing.glb", "no such file"), (tmp_path / "notes.txt", "not a character")):
        if bad.suffix == ".txt":
            bad.write_text("hello")
        with pytest.raises(ZZError, match=message):
            import_character(bpy.context, bad)
    empty = tmp_path / "empty.gltf"
    empty.write_text(json.dumps({"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}],
                                 "nodes": [{"name": "lamp"}]}))
    with pytest.raises(ZZError, match="no armature"):
        import_character(bpy.context, empty)
    assert datablock_counts() == before
    preset = tmp_path / "bad.json"
    preset.write_text(json.dumps({"format": "zzavatar-bone-map", "bones": {"HEAD": "no_such_bone"}}))
    for o in bpy.context.view_layer.objects:
        o.select_set(o is chain)
    with pytest.raises(RuntimeError, match="no bone HEAD: 'no_such_bone'"):
        bpy.ops.zzavatar.load_bone_map(filepath=str(preset))


RIGIFY_SCRIPT = """
import json, sys
import bpy
try:
    import rigify
except ImportError:
    print(json.dumps({"skip": "Rigify is not importable in this bpy module"}))
    sys.exit(0)
bpy.context.preferences.addons.new().module = "rigify"
rigify.register()
bpy.ops.object.armature_human_metarig_add()
bpy.ops.pose.rigify_generate()
rig = max((o for o in bpy.data.objects if o.type == "ARMATURE"), key=lambda o: len(o.data.bones))
from zzavatar_addon.blender.rig_driver import armature_rig
from zzavatar_addon.core.bone_map import auto_map
r, _, _ = armature_rig(rig)
bone_map = auto_map(r, deform=[rig.data.bones[n].use_deform for n in r.names])
print(json.dumps({"bones": bone_map.bones, "count": len(r)}), flush=True)
import os
os._exit(0)     # Blender 4.2's bpy module crashes at exit with Rigify still registered
"""


def test_rigify_rig_is_mapped():
    """A rig generated by the Rigify add-on inside Blender (in its own process: Rigify stays registered)."""
    import subprocess
    import sys

    from ..conftest import REPO
    done = subprocess.run([sys.executable, "-c", RIGIFY_SCRIPT], cwd=REPO, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    if "skip" in result:
        pytest.skip(result["skip"])
    bone_map = result["bones"]
    assert result["count"] > 500
    want = {"HEAD": "DEF-spine.006", "NECK": "DEF-spine.004", "TORSO": "DEF-spine.003", "ROOT": "DEF-spine.001",
            "SHOULDER_LEFT": "DEF-upper_arm.L", "ELBOW_LEFT": "DEF-forearm.L", "WRIST_LEFT": "DEF-hand.L",
            "SHOULDER_RIGHT": "DEF-upper_arm.R", "ELBOW_RIGHT": "DEF-forearm.R", "WRIST_RIGHT": "DEF-hand.R",
            "HIP_LEFT": "DEF-thigh.L", "KNEE_LEFT": "DEF-shin.L", "ANKLE_LEFT": "DEF-foot.L",
            "HIP_RIGHT": "DEF-thigh.R", "KNEE_RIGHT": "DEF-shin.R", "ANKLE_RIGHT": "DEF-foot.R"}
    assert {k: bone_map.get(k) for k in want} == want


def _twist_deg(q_local_change, axis):
    """Twist (degrees) of a rotation about a unit axis (swing-twist decomposition)."""
    w, v = q_local_change[0], np.asarray(q_local_change[1:])
    return abs(np.degrees(2.0 * np.arctan2(np.dot(v, axis), w)))


@pytest.mark.parametrize("which", ["metarig", "makehuman"])
def test_t_pose_source_onto_an_a_pose_rig(which):
    """CMU 12_01's first frame is a T-pose; an A-pose rig's arms go straight out, elbows not bent, no twist."""
    from mathutils import Matrix
    scene = bpy.context.scene
    scene.render.fps = RATE
    arm, _ = import_character(bpy.context, rig_path(which))
    source = shared_file("bvh", MOTIONS["walk"])
    bake_take(arm, source, scene=scene)
    avatar = driver_for(arm).avatar
    scene.frame_set(scene.frame_start)
    m, names = avatar.map, avatar.names
    pts = _posed_points(arm, avatar, ["SHOULDER_LEFT", "ELBOW_LEFT", "WRIST_LEFT", "SHOULDER_RIGHT",
                                      "ELBOW_RIGHT", "WRIST_RIGHT"])
    rest = avatar.skeleton.positions              # the rig's rest in the template's facing, Y-up
    for s in ("LEFT", "RIGHT"):
        upper = z_up_to_y_up(avatar.facing @ (pts[f"ELBOW_{s}"] - pts[f"SHOULDER_{s}"]))
        fore = z_up_to_y_up(avatar.facing @ (pts[f"WRIST_{s}"] - pts[f"ELBOW_{s}"]))
        rest_upper = rest[INDEX[f"ELBOW_{s}"]] - rest[INDEX[f"SHOULDER_{s}"]]
        droop_rest = np.degrees(np.arcsin(-rest_upper[1] / np.linalg.norm(rest_upper)))
        assert droop_rest > 30.0                     # the rig's own rest: arms well down (A-pose)
        # Arms out: within 10 degrees of horizontal (the performer's T is not perfect), elbows straight.
        droop = np.degrees(np.arcsin(abs(np.dot(upper, [0, 1, 0])) / np.linalg.norm(upper)))
        bend = np.degrees(np.arccos(np.dot(upper, fore) / np.linalg.norm(upper) / np.linalg.norm(fore)))
        assert droop < 10.0 and bend < 10.0, (s, droop, bend)
        # No twist: the forearm's change against the upper arm is a swing about an axis across it.
        pu, pf = arm.pose.bones[names[m[f"SHOULDER_{s}"]]], arm.pose.bones[names[m[f"ELBOW_{s}"]]]
        change = (Matrix(pf.bone.matrix_local).inverted() @ Matrix(pu.bone.matrix_local) @
                  pu.matrix.inverted() @ pf.matrix).to_quaternion()
        # about the forearm's head-to-child direction in its own axes (a bone's Y need not point there)
        d = np.array(arm.pose.bones[names[m[f"WRIST_{s}"]]].bone.head_local) - np.array(pf.bone.head_local)
        axis = np.array(pf.bone.matrix_local.to_3x3()).T @ (d / np.linalg.norm(d))
        assert _twist_deg(np.array(change), axis) < 5.0, s


def test_live_session_drives_a_mapped_rig_beside_a_sample_avatar(tmp_path):
    """A mapped rig in the live session with a ZZavatar sample avatar: both posed, recorded, calibrated."""
    from zzavatar_addon.blender import runtime
    from zzavatar_addon.blender.avatar import import_avatar
    from zzavatar_addon.motion.retarget import Retargeter
    from zzavatar_addon.sources.files import TakeSource
    from zzavatar_addon.takes.format import read_take

    from ..conftest import SAMPLES, StepClock
    human, _, _ = import_avatar(bpy.context, SAMPLES / "humanoid" / "humanoid.obj")
    rig, _ = import_character(bpy.context, rig_path("kaykit"))
    clock = StepClock()
    rt = runtime.start(bpy.context, source=TakeSource(SAMPLES / "takes" / "sample_take.zztake", clock=clock,
                                                      threaded=False))
    try:
        def ticks(n):
            for _ in range(n):
                clock.now += 1 / 30
                runtime.tick(bpy.context)

        ticks(10)
        path = runtime.start_recording(bpy.context, folder=tmp_path)
        ticks(40)
        assert runtime.stop_recording(bpy.context) == path and len(read_take(path)) > 30
        for arm in (human, rig):
            q = np.array([pb.rotation_quaternion for pb in arm.pose.bones])
            assert np.abs(q[:, 1:]).max() > 0.05, f"{arm.name} was not posed"
        # A-pose user onto a T-pose rig: the rig's arms come down (rest-pose matching) ...
        avatar = rt.drivers[rig.name].avatar
        names = avatar.names

        def arm_angle():
            bpy.context.view_layer.update()          # pose-bone heads are the evaluated pose's
            a = np.array(rig.pose.bones[names[avatar.map["ELBOW_LEFT"]]].head) - np.array(
                rig.pose.bones[names[avatar.map["SHOULDER_LEFT"]]].head)
            r = rig.data.bones[names[avatar.map["ELBOW_LEFT"]]].head_local - rig.data.bones[
                names[avatar.map["SHOULDER_LEFT"]]].head_local
            return np.degrees(np.arccos(np.dot(a, r) / np.linalg.norm(a) / np.linalg.norm(r)))

        assert arm_angle() > 20.0
        # The travel is scaled by the rig's hip height over the user's, measured from the samples seen.
        driver = rt.drivers[rig.name]
        users = np.array([s.positions for s in next(a for a in rt.session.avatars if a.name == rig.name).history])
        assert driver.source_measured and driver.translation_scale == pytest.approx(leg_scale(avatar, users),
                                                                                   rel=0.2)
        assert 0.2 < driver.translation_scale < 0.8          # a chibi rig's short legs against an adult's
        # ... and after calibrating on the user's stance, the rig keeps its own T-pose in that stance.
        assert runtime.calibrate() == 2
        assert isinstance(next(a for a in rt.session.avatars if a.name == rig.name).pipeline.solver, Retargeter)
        ticks(2)
        assert arm_angle() < 15.0
    finally:
        runtime.stop()


def _mixamo_from_bvh(tmp_path):
    """The Mixamo-named skeleton through Blender's BVH importer (an armature with its own action)."""
    bpy.ops.import_anim.bvh(filepath=str(shared_file("bvh", "mixamo_names_freebvh.bvh")))
    arm = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    make_rig_avatar(arm)
    return arm


def _kaykit_through_fbx(tmp_path):
    """The KayKit character written by Blender's FBX exporter (Y-up, its own bone axes) and read back."""
    import_character(bpy.context, rig_path("kaykit"))
    path = tmp_path / "kaykit.fbx"
    bpy.ops.export_scene.fbx(filepath=str(path), add_leaf_bones=False, primary_bone_axis="X",
                             secondary_bone_axis="-Z")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    arm, _ = import_character(bpy.context, path)
    return arm


@pytest.mark.parametrize("make", [_mixamo_from_bvh, _kaykit_through_fbx], ids=["mixamo bvh", "kaykit fbx"])
def test_other_ways_in(make, tmp_path):
    arm = make(tmp_path)
    scene = bpy.context.scene
    scene.render.fps = RATE
    bone_map = stored_map(arm)
    expected = {"ELBOW_LEFT": ("mixamorig:LeftForeArm", "lowerarm.l"), "KNEE_RIGHT": ("mixamorig:RightLeg", "lowerleg.r"),
                "HEAD": ("mixamorig:Head", "head")}
    for joint, names in expected.items():
        assert bone_map.bones[joint] in names
    source = shared_file("bvh", MOTIONS["wave"])
    bake_take(arm, source, scene=scene)
    errors, hips, _ = measure(arm, source, scene, step=4)
    every = np.concatenate(list(errors.values()))
    print(f"\n{make.__name__} Blender {bpy.app.version_string}: limb error median {np.median(every):.4f} "
          f"p95 {np.percentile(every, 95):.4f} deg")
    assert np.median(every) < 2.0 and np.percentile(every, 95) < 5.0 and hips < 0.05


def test_a_foreign_armature_not_yet_mapped_says_what_to_do():
    from zzavatar_addon.blender import runtime
    from zzavatar_addon.sources.files import TakeSource

    from ..conftest import SAMPLES
    bpy.ops.import_scene.gltf(filepath=str(rig_path("metarig")))
    with pytest.raises(ZZError, match="use Make ZZavatar Avatar"):
        runtime.start(bpy.context, source=TakeSource(SAMPLES / "takes" / "sample_take.zztake", threaded=False))
    assert runtime.current() is None
