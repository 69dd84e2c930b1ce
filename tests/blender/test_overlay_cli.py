"""`python -m zzavatar_addon overlay`: the picture of what the viewport shows, or one line saying why not."""

import subprocess
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from zzavatar_addon.blender import overlay  # noqa: E402
from zzavatar_addon.cli.overlay import PANEL, PICTURE  # noqa: E402
from zzavatar_addon.motion.sample import INFERRED, TRACKED  # noqa: E402

from ..conftest import REPO  # noqa: E402

PROBLEM = overlay.gpu_problem()


def _run(tmp_path):
    return subprocess.run([sys.executable, "-m", "zzavatar_addon", "overlay", "-o", str(tmp_path)],
                          cwd=REPO, capture_output=True, text=True, timeout=300)


def _srgb(colour):
    c = np.asarray(colour[:3])
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * c ** (1 / 2.4) - 0.055)


@pytest.mark.skipif(PROBLEM is not None, reason=f"cannot draw offscreen: {PROBLEM}")
def test_draws_the_debug_skeleton_and_the_depth_background(tmp_path):
    done = _run(tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "debug skeleton (24 bones" in done.stdout and "depth image (320x240, streaming" in done.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == [PICTURE]   # the renders it drew over are gone
    image = bpy.data.images.load(str(tmp_path / PICTURE))
    assert tuple(image.size) == (2 * PANEL[0], PANEL[1])
    pixels = np.empty(image.size[0] * image.size[1] * 4, np.float32)
    image.pixels.foreach_get(pixels)
    rgb = pixels.reshape(PANEL[1], 2 * PANEL[0], 4)[..., :3]
    left, right = rgb[:, :PANEL[0]], rgb[:, PANEL[0]:]
    for state, least in ((TRACKED, 500), (INFERRED, 20)):
        found = (np.abs(left - _srgb(overlay.COLOURS[state])).max(axis=2) < 0.03).sum()
        assert found > least, (state, found)
    # the depth background: greys (r = g = b) behind the avatar, from black to white
    border = right[:, -40:]
    assert np.abs(border - border[..., :1]).max() < 0.01 and border.std() > 0.02


@pytest.mark.skipif(PROBLEM is None, reason="this Blender can draw offscreen")
def test_says_in_one_line_why_it_cannot_draw(tmp_path):
    (tmp_path / PICTURE).write_bytes(b"an old picture")
    done = _run(tmp_path)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1] == f"error: the overlay picture is not drawn: {PROBLEM}"
    assert "no GPU in background mode" in PROBLEM
    assert not (tmp_path / PICTURE).exists()
