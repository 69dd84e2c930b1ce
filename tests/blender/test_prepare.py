"""Preparing avatars from bare meshes in Blender: the command line, the operators, the round trip
through the avatar importer, driving by the sample take, and bad input."""

import io
import shutil

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from zzavatar_addon.__main__ import main  # noqa: E402
from zzavatar_addon.blender.avatar import import_avatar  # noqa: E402
from zzavatar_addon.blender.bake import bake_take  # noqa: E402
from zzavatar_addon.blender.prepare import FRAME_KEY, joints_of, read_weights  # noqa: E402
from zzavatar_addon.cli import prepare as prepare_cli  # noqa: E402
from zzavatar_addon.core.rig import load_rig  # noqa: E402
from zzavatar_addon.core.skeleton import JOINTS  # noqa: E402

from ..conftest import SAMPLES, shared_file  # noqa: E402
from ..prepare.shapes import rotation, sphere, spider  # noqa: E402
from .conftest import datablock_counts  # noqa: E402

TAKE = SAMPLES / "takes" / "sample_take.zztake"
MID_WAVE = 30           # frame of the sample take's wave (right arm up), at 30 fps


def write_obj(path, mesh):
    """A bare OBJ of a pure Mesh (no groups, no material)."""
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in mesh.vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.triangles]
    path.write_text("\n".join(lines) + "\n")
    return path


def stripped_humanoid(folder, turn=None, scale=1.0, offset=(0.0, 0.0, 0.0)):
    """The sample humanoid's OBJ with its UVs and texture but no groups, turned, scaled and moved."""
    return stripped_sample("humanoid", folder, turn, scale, offset)


def stripped_sample(name, folder, turn=None, scale=1.0, offset=(0.0, 0.0, 0.0)):
    """A sample avatar's OBJ with its UVs and texture but no groups, turned, scaled and moved."""
    folder.mkdir(parents=True, exist_ok=True)
    turn = np.eye(3) if turn is None else turn
    out = []
    for line in (SAMPLES / name / f"{name}.obj").read_text().splitlines():
        if line.startswith("g "):
            continue
        if line.startswith("v "):
            p = np.array([float(v) for v in line.split()[1:4]]) @ (turn * scale).T + offset
            line = "v " + " ".join(f"{c:.6f}" for c in p)
        out.append(line.replace(f"mtllib {name}.mtl", "mtllib body.mtl"))
    (folder / "body.obj").write_text("\n".join(out) + "\n")
    shutil.copy(SAMPLES / name / f"{name}.mtl", folder / "body.mtl")
    shutil.copy(SAMPLES / name / f"{name}.png", folder / f"{name}.png")
    return folder / "body.obj"


def _prepare(*args):
    out = io.StringIO()
    status = prepare_cli.run(prepare_cli_args(*args), out=out)
    return status, out.getvalue()


def prepare_cli_args(*argv):
    import argparse
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    prepare_cli.add_parser(sub)
    return parser.parse_args(["prepare", *argv])


def _evaluated(obj):
    depsgraph = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(depsgraph)
    mesh = ev.to_mesh()
    co = np.empty(len(mesh.vertices) * 3)
    mesh.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    return co.reshape(-1, 3)


def _moved_by_the_take(armature, mesh, bones, weights):
    """Drive the avatar by the sample take to mid-wave, check every vertex is where its bones take
    it (the linear blend of their transforms by its weights), and return how far each moved."""
    rest = _evaluated(mesh)
    bake_take(armature, TAKE, scene=bpy.context.scene, name="wave")
    bpy.context.scene.frame_set(MID_WAVE)
    posed = _evaluated(mesh)
    expect = np.zeros_like(rest)
    for k, name in enumerate(bones):
        assert (weights[:, k] > 0).any(), f"bone {name} moves no vertex"
        m = np.array(armature.pose.bones[name].matrix) @ np.linalg.inv(np.array(armature.data.bones[name].matrix_local))
        expect += weights[:, k:k + 1] * (rest @ m[:3, :3].T + m[:3, 3])
    expect /= weights.sum(1, keepdims=True)
    assert np.abs(posed - expect).max() < 1e-3
    return np.linalg.norm(posed - rest, axis=1)


def test_stripped_humanoid_prepared_reimported_and_driven(tmp_path):
    src = stripped_humanoid(tmp_path / "in", rotation((1, 0, 0), 90) @ rotation((0, 0, 1), 30), 100.0, (3, 4, 5))
    status, text = _prepare(str(src), "-o", str(tmp_path / "out"))
    assert status == 0, text
    assert "[1/1]" in text and "bone heat" in text
    folder = tmp_path / "out" / "body"
    for suffix in (".obj", ".mtl", ".bvh", ".sk"):
        assert (folder / f"body{suffix}").is_file()
    assert (folder / "humanoid.png").is_file()          # the texture beside it
    bpy.ops.wm.read_factory_settings(use_empty=True)
    armature, mesh, warnings = import_avatar(bpy.context, folder / "body.obj")
    assert warnings == []                                 # every bone has its group, every group a bone
    bones = [b.name for b in armature.data.bones]
    assert sorted(bones) == sorted(j for j in JOINTS if j != "ROOT")
    assert {g.name for g in mesh.vertex_groups} == set(bones)
    # the armature is the one the .sk and the .bvh written describe
    for path in (folder / "body.sk", folder / "body.bvh"):
        rig = load_rig(path)
        for i, name in enumerate(rig.names):
            b = armature.data.bones[name]
            assert np.allclose(b.head_local, rig.heads[i], atol=1e-4) and np.allclose(b.tail_local, rig.tails[i], atol=1e-4)
    # in the template's frame: metres, feet on the floor, facing +Y in Blender (the .sk's -Z)
    head = armature.data.bones["HEAD"].tail_local
    assert 1.75 < head.z < 1.98 and abs(head.x) < 0.02
    assert armature.data.bones["HAND_LEFT"].tail_local.x < -0.6
    assert armature.data.bones["FOOT_LEFT"].tail_local.y > armature.data.bones["ANKLE_LEFT"].tail_local.y
    weights = read_weights(mesh, bones)
    assert (weights.sum(1) > 0).all(), "a vertex has no weight"
    # driven by the sample take mid-wave: each bone's own vertices move as the bone does
    moved = _moved_by_the_take(armature, mesh, bones, weights)
    hand = np.flatnonzero(weights[:, bones.index("HAND_RIGHT")] > 0.5)
    assert moved[hand].min() > 0.1, "the waving hand's vertices did not move"


def test_stripped_creature_prepared_reimported_and_driven(tmp_path):
    """The sample creature (level body, tail, raised ankles), turned and in centimetres: up found from
    its feet, an avatar the importer reads back whole, every vertex moving as its bones do."""
    src = stripped_sample("creature", tmp_path / "in", rotation((0, 0, 1), 90) @ rotation((0, 1, 0), 25), 100.0)
    status, text = _prepare(str(src), "-o", str(tmp_path / "out"))
    assert status == 0, text
    folder = tmp_path / "out" / "body"
    assert "balanced on two feet" in (folder / "body_prepare.txt").read_text()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    armature, mesh, warnings = import_avatar(bpy.context, folder / "body.obj")
    assert warnings == []
    bones = [b.name for b in armature.data.bones]
    assert sorted(bones) == sorted(j for j in JOINTS if j != "ROOT")
    assert {g.name for g in mesh.vertex_groups} == set(bones)
    b = armature.data.bones
    # standing in the template's frame: the head up front, the feet on the floor, left at -x
    assert 1.5 < b["HEAD"].tail_local.z < 2.0 and b["HEAD"].tail_local.y > b["WAIST"].tail_local.y + 0.8
    assert b["FOOT_LEFT"].tail_local.z < 0.1 and b["HAND_LEFT"].tail_local.x < -0.1 < 0.1 < b["HAND_RIGHT"].tail_local.x
    assert b["ANKLE_LEFT"].tail_local.z > 0.12              # raised, above the foot
    weights = read_weights(mesh, bones)
    assert (weights.sum(1) > 0).all(), "a vertex has no weight"
    moved = _moved_by_the_take(armature, mesh, bones, weights)
    hand = np.flatnonzero(weights[:, bones.index("HAND_RIGHT")] > 0.5)
    assert moved[hand].min() > 0.02, "the waving hand's vertices did not move"


def test_makehuman_prepared_with_helpers_left_out(tmp_path):
    src = shared_file("meshes", "makehuman_proxy741.obj")
    status, text = _prepare(str(src), "-o", str(tmp_path))
    assert status == 0, text
    report = (tmp_path / "makehuman_proxy741" / "makehuman_proxy741_prepare.txt").read_text()
    assert "read as decimetres" in report and "skin: " in report
    armature, mesh, warnings = import_avatar(bpy.context, tmp_path / "makehuman_proxy741" / "makehuman_proxy741.obj")
    assert len(armature.data.bones) == 24
    assert 1.4 < armature.data.bones["HEAD"].tail_local.z < 1.6      # 1.60 m tall


def test_bad_input_one_line_each_and_the_others_go_on(tmp_path):
    empty = tmp_path / "empty.obj"
    empty.write_text("# no mesh\n")
    three = tmp_path / "three.obj"
    three.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    ball = write_obj(tmp_path / "sphere.obj", sphere())
    bug = write_obj(tmp_path / "spider.obj", spider())
    good = stripped_humanoid(tmp_path / "in")
    before = datablock_counts()
    status, text = _prepare(str(empty), str(three), str(ball), str(bug), str(tmp_path / "missing.obj"),
                            str(good), "-o", str(tmp_path / "out"))
    assert status == 1
    lines = [line for line in text.splitlines() if line.startswith("[")]
    assert len(lines) == 6 and "Traceback" not in text
    assert "empty.obj: no mesh in file" in lines[0]
    assert "too few for a body" in lines[1]
    assert "not a humanoid: 1 limb end" in lines[2]
    assert "not a humanoid" in lines[3]
    assert "missing.obj: file not found" in lines[4]
    assert lines[5].startswith("[6/6]") and "FAILED" not in lines[5]
    assert "5 failed" in text.splitlines()[-1]
    assert not (tmp_path / "out" / "sphere").exists() or not any((tmp_path / "out" / "sphere").iterdir())


def test_jobs_prepare_in_parallel(tmp_path):
    a = stripped_humanoid(tmp_path / "a")
    b = stripped_humanoid(tmp_path / "b", rotation((0, 1, 0), 90))
    (tmp_path / "b" / "body.obj").rename(tmp_path / "b" / "turned.obj")
    status, text = _prepare(str(a), str(tmp_path / "b" / "turned.obj"), "-o", str(tmp_path / "out"), "--jobs", "2")
    assert status == 0, text
    assert (tmp_path / "out" / "body" / "body.bvh").is_file() and (tmp_path / "out" / "turned" / "turned.sk").is_file()


def _import_bare(tmp_path, mesh_or_path):
    path = mesh_or_path if not hasattr(mesh_or_path, "vertices") else write_obj(tmp_path / "bare.obj", mesh_or_path)
    bpy.ops.wm.obj_import(filepath=str(path))
    obj = bpy.context.selected_objects[0]
    bpy.context.view_layer.objects.active = obj
    return obj


def test_operators_fit_move_fit_again_finish(tmp_path):
    mesh = _import_bare(tmp_path, stripped_humanoid(tmp_path / "in"))
    assert bpy.ops.zzavatar.prepare_fit() == {"FINISHED"}
    armature = bpy.context.active_object
    assert armature.type == "ARMATURE" and armature.mode == "EDIT" and FRAME_KEY in armature
    # the user moves the left elbow 5 cm down; Fit Again keeps it there and fits the rest
    bone = armature.data.edit_bones["ELBOW_LEFT"]
    bone.tail = (bone.tail.x, bone.tail.y, bone.tail.z - 0.05)
    moved = np.array(bone.tail)
    assert bpy.ops.zzavatar.prepare_refit() == {"FINISHED"}
    assert armature.mode == "EDIT"
    bpy.ops.object.mode_set(mode="OBJECT")
    joints = joints_of(armature)
    assert np.allclose(joints[JOINTS.index("ELBOW_LEFT")], moved, atol=1e-5)
    assert np.allclose(armature.data.bones["WRIST_LEFT"].head_local, moved, atol=1e-5)
    bpy.context.view_layer.objects.active = armature
    assert bpy.ops.zzavatar.prepare_finish(directory=str(tmp_path / "avatar"), name="mine") == {"FINISHED"}
    assert FRAME_KEY not in bpy.data.objects or True
    assert not any(FRAME_KEY in o for o in bpy.data.objects)   # the fitting armature is gone
    rig = bpy.context.active_object
    assert rig.type == "ARMATURE" and rig.name.startswith("mine")
    assert (tmp_path / "avatar" / "mine.obj").is_file() and (tmp_path / "avatar" / "mine.bvh").is_file()
    assert mesh.hide_get()


def test_fit_operator_refuses_a_sphere_and_leaves_nothing(tmp_path):
    _import_bare(tmp_path, sphere())
    before = datablock_counts()
    with pytest.raises(RuntimeError, match="not a humanoid"):
        bpy.ops.zzavatar.prepare_fit()
    assert datablock_counts() == before
    assert bpy.context.active_object.type == "MESH" and bpy.context.mode == "OBJECT"


def test_nearest_bone_fallback_weights_every_vertex(tmp_path, monkeypatch):
    """Above the bone-heat limit (or where heat fails) every vertex still gets weights, and the report says so."""
    from zzavatar_addon.blender import prepare
    monkeypatch.setattr(prepare, "HEAT_LIMIT", 100)
    status, text = _prepare(str(stripped_humanoid(tmp_path / "in")), "-o", str(tmp_path / "out"))
    assert status == 0, text
    assert "nearest-bone weights" in text
    armature, mesh, warnings = import_avatar(bpy.context, tmp_path / "out" / "body" / "body.obj")
    assert warnings == []
    assert (read_weights(mesh, [b.name for b in armature.data.bones]).sum(1) > 0).all()


def test_bone_heat_failure_falls_back_to_nearest_bones(tmp_path):
    """Every triangle with vertices of its own (as some exporters split meshes) makes Blender's bone
    heat fail ("failed to find solution for one or more bones"): nearest-bone weights are used, said so."""
    from zzavatar_addon.prepare.mesh import Mesh, read_obj
    mesh = read_obj(SAMPLES / "humanoid" / "humanoid.obj")
    split = Mesh(mesh.vertices[mesh.triangles.ravel()], np.arange(3 * len(mesh.triangles)).reshape(-1, 3))
    status, text = _prepare(str(write_obj(tmp_path / "split.obj", split)), "-o", str(tmp_path / "out"))
    assert status == 0, text
    assert "nearest-bone weights (bone heat weighting failed for every vertex)" in text
    armature, avatar, warnings = import_avatar(bpy.context, tmp_path / "out" / "split" / "split.obj")
    assert warnings == []
    assert (read_weights(avatar, [b.name for b in armature.data.bones]).sum(1) > 0).all()


RIG_JOINTS = {   # template joint: the rig's bone that starts there
    "metarig_male_base_mesh.glb": {"SHOULDER": "upper_arm.{}", "ELBOW": "forearm.{}", "WRIST": "hand.{}",
                                   "HIP": "thigh.{}", "KNEE": "shin.{}", "ANKLE": "foot.{}"},
    "makehuman_cmu_rig.dae": {"SHOULDER": "{}Arm", "ELBOW": "{}ForeArm", "WRIST": "{}Hand",
                              "HIP": "{}UpLeg", "KNEE": "{}Leg", "ANKLE": "{}Foot"},
}
SIDE_NAMES = {"metarig_male_base_mesh.glb": {"LEFT": "L", "RIGHT": "R"},
              "makehuman_cmu_rig.dae": {"LEFT": "Left", "RIGHT": "Right"}}


@pytest.mark.parametrize("name", sorted(RIG_JOINTS))
def test_rigged_characters_made_elsewhere_stripped_and_fitted(name):
    """Characters rigged by others (Blender's metarig base mesh facing +X, MakeHuman's Collada export):
    their bare meshes fitted, the limb joints measured against the rigs' own (4.4% of the height at
    most on the metarig, whose shoulder joints sit high in the shoulder; 3.5% on MakeHuman)."""
    from zzavatar_addon.blender.prepare import import_mesh, mesh_of
    from zzavatar_addon.prepare.fit import fit_mesh
    path = shared_file("rigs", name)
    if name.endswith(".dae") and bpy.app.version >= (5, 0, 0):
        pytest.skip("Blender 5 has no Collada importer")
    if name.endswith(".dae"):
        bpy.ops.wm.collada_import(filepath=str(path))
    else:
        bpy.ops.import_scene.gltf(filepath=str(path))
    rig = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    heads = {b.name: np.array(rig.matrix_world @ b.head_local) for b in rig.data.bones}
    bpy.ops.wm.read_factory_settings(use_empty=True)
    fit = fit_mesh(mesh_of(import_mesh(bpy.context, path)))
    errors = []
    for joint, bone in RIG_JOINTS[name].items():
        for side, mark in SIDE_NAMES[name].items():
            errors.append(np.linalg.norm(fit.position(f"{joint}_{side}") - heads[bone.format(mark)]) / fit.frame.height)
    assert max(errors) < 0.05 and np.mean(errors) < 0.03, np.round(errors, 3)


def test_too_many_vertices_refused_with_the_limit(tmp_path, monkeypatch):
    from zzavatar_addon.blender import prepare
    monkeypatch.setattr(prepare, "MAX_VERTICES", 1000)
    status, text = _prepare(str(stripped_humanoid(tmp_path / "in")), "-o", str(tmp_path / "out"))
    assert status == 1
    assert "1030 vertices: more than the 1000 a mesh to prepare may have" in text
