"""`make demo`'s job, run as the README runs it."""

import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from zzavatar_addon.blender.keyframes import action_fcurves  # noqa: E402
from zzavatar_addon.blender.overlay import gpu_problem  # noqa: E402
from zzavatar_addon.takes.format import read_take  # noqa: E402

from ..conftest import REPO, SAMPLES, shared_file  # noqa: E402


def _demo(tmp_path, *extra):
    done = subprocess.run([sys.executable, "-m", "zzavatar_addon", "demo", "-o", str(tmp_path), *extra],
                          cwd=REPO, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    return done.stdout


def _key_counts(blend):
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    arms = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    return arms, {a.name: {len(fc.keyframe_points) for fc in action_fcurves(a.animation_data.action, a)}
                  for a in arms}


def test_demo_drives_records_bakes_and_renders(tmp_path):
    out = _demo(tmp_path)
    assert "imported humanoid: 24 bones, 24 groups" in out
    assert sorted(p.name for p in (tmp_path / "bvh").iterdir()) == ["annex.bvh", "creature.bvh", "humanoid.bvh"]
    assert "240 samples, 480 poses applied, 240 recorded" in out and "dropped 0" in out
    take, sample = read_take(tmp_path / "demo_take.zztake"), read_take(SAMPLES / "takes" / "sample_take.zztake")
    assert take.finished and np.array_equal(take.timestamps, sample.timestamps)
    arms, counts = _key_counts(tmp_path / "demo.blend")
    assert len(arms) == 2 and all(c == {192} for c in counts.values())   # 7.97 s at 24 fps
    video = tmp_path / "demo.mp4"
    strip = sorted((tmp_path / "preview").glob("demo_*.png")) if (tmp_path / "preview").is_dir() else []
    assert (video.exists() and video.stat().st_size > 10000) or len(strip) > 10
    image = bpy.data.images.load(str(tmp_path / "demo.png"))
    pixels = np.empty(image.size[0] * image.size[1] * 4, dtype=np.float32)
    image.pixels.foreach_get(pixels)
    rgb = pixels.reshape(-1, 4)[:, :3]
    background = np.median(rgb, axis=0)
    assert (np.abs(rgb - background).sum(axis=1) > 0.1).mean() > 0.05  # the avatars cover the picture
    picture = tmp_path / "demo_overlay.png"
    problem = gpu_problem()
    if problem is None:
        assert f"drew {picture} (960x360)" in out and picture.stat().st_size > 10000
    else:   # Blender 4.2: said, and `make demo` draws it with the 5.x venv (tests/test_make_demo.py)
        assert f"overlay picture not drawn: {problem}" in out and not picture.exists()


def test_demo_takes_a_kinect_v2_csv(tmp_path):
    csv = shared_file("kinect_v2", "labanotation_joints.csv")
    out = _demo(tmp_path, "--take", str(csv), "--preview-frames", "4")
    assert "371 samples, 742 poses applied, 371 recorded" in out
    arms, counts = _key_counts(tmp_path / "demo.blend")
    assert all(len(c) == 1 and c.pop() > 100 for c in counts.values())
