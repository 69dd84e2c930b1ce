"""`python -m zzavatar_addon retarget` as a user runs it: several files, exports, presets, per-file errors."""

import json
import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from zzavatar_addon.blender.keyframes import action_fcurves  # noqa: E402

from ..conftest import REPO, shared_file  # noqa: E402


def _run(*args):
    return subprocess.run([sys.executable, "-m", "zzavatar_addon", "retarget", *map(str, args)], cwd=REPO,
                          capture_output=True, text=True, timeout=600)


def _lines(text):
    return [x for x in text.splitlines() if x.startswith(("error:", "/"))]


def _kaykit():
    return next(shared_file("rigs", "kaykit_manny").glob("*.gltf"))


def test_bakes_each_file_exports_and_goes_on_after_an_error(tmp_path):
    wave, walk = shared_file("bvh", "cmu_13_26_wave.bvh"), shared_file("bvh", "cmu_12_01_walk.bvh")
    done = _run(wave, tmp_path / "missing.bvh", walk, "--rig", _kaykit(), "-o", tmp_path / "out",
                "--export", "fbx", "--jobs", "2")
    assert done.returncode == 2
    out, err = _lines(done.stdout), _lines(done.stderr)
    assert len(out) == 2 and all("onto 'Rig_Medium'" in x for x in out), done.stdout
    assert err == [f"error: {tmp_path / 'missing.bvh'}: no such file"]
    for stem in ("cmu_13_26_wave", "cmu_12_01_walk"):
        assert (tmp_path / "out" / f"{stem}.blend").is_file() and (tmp_path / "out" / f"{stem}.fbx").is_file()
    # The exported FBX brings the animation back through Blender's FBX importer.
    bpy.ops.import_scene.fbx(filepath=str(tmp_path / "out" / "cmu_12_01_walk.fbx"))
    arm = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    assert arm.animation_data is not None and arm.animation_data.action is not None
    curves = action_fcurves(arm.animation_data.action, arm)
    assert max(len(fc.keyframe_points) for fc in curves) > 100


@pytest.mark.parametrize("kind", ["glb", "bvh"])
def test_exports_gltf_and_bvh(tmp_path, kind):
    wave = shared_file("bvh", "cmu_13_26_wave.bvh")
    done = _run(wave, "--rig", shared_file("rigs", "metarig_male_base_mesh.glb"), "-o", tmp_path, "--export", kind)
    assert done.returncode == 0, done.stderr
    path = tmp_path / f"cmu_13_26_wave.{kind}"
    assert path.is_file()
    if kind == "bvh":
        from zzavatar_addon.core.bvh_format import read_bvh
        bvh = read_bvh(path)
        assert "upper_arm.L" in bvh.names and np.ptp(bvh.motion, axis=0).max() > 10.0


def test_presets_and_bad_characters_are_one_line_errors(tmp_path):
    wave = shared_file("bvh", "cmu_13_26_wave.bvh")
    preset = tmp_path / "bad.json"
    preset.write_text(json.dumps({"format": "zzavatar-bone-map", "bones": {"HEAD": "no_such_bone"}}))
    done = _run(wave, "--rig", _kaykit(), "--map", preset, "-o", tmp_path)
    assert done.returncode == 2 and _lines(done.stderr) == [
        f"error: {preset}: the armature has no bone HEAD: 'no_such_bone'"]
    text = tmp_path / "notes.txt"
    text.write_text("not a character")
    for rig, message in ((text, "not a character file"), (tmp_path / "nope.glb", "no such file")):
        done = _run(wave, "--rig", rig, "-o", tmp_path)
        assert done.returncode == 2 and len(_lines(done.stderr)) == 1 and message in done.stderr
    assert not list(tmp_path.glob("*.blend"))
    # A good preset (the automatic map saved, then edited) is used as it is.
    good = tmp_path / "kaykit.json"
    from zzavatar_addon.core.bone_map import auto_map, save_preset
    from zzavatar_addon.core.gltf_skeleton import gltf_rig
    rig, _ = gltf_rig(_kaykit())
    save_preset(auto_map(rig), good)
    done = _run(wave, "--rig", _kaykit(), "--map", good, "-o", tmp_path)
    assert done.returncode == 0, done.stderr
