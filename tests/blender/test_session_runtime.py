"""The session as the viewport runs it: start, tick, live settings, record, overlays, clean stop."""

import bpy
import numpy as np
import pytest

from zzavatar_addon.blender import overlay, runtime  # noqa: E402
from zzavatar_addon.blender.avatar import import_avatar  # noqa: E402
from zzavatar_addon.motion.retarget import Retargeter  # noqa: E402
from zzavatar_addon.sources.files import TakeSource  # noqa: E402
from zzavatar_addon.takes.format import read_take  # noqa: E402

from ..conftest import SAMPLES, StepClock  # noqa: E402

TAKE = SAMPLES / "takes" / "sample_take.zztake"


@pytest.fixture
def running():
    """Two avatars driven from the sample take with a hand-stepped clock."""
    human, _, _ = import_avatar(bpy.context, SAMPLES / "humanoid" / "humanoid.obj")
    creature, _, _ = import_avatar(bpy.context, SAMPLES / "creature" / "creature.obj")
    clock = StepClock()
    rt = runtime.start(bpy.context, source=TakeSource(TAKE, clock=clock, threaded=False))
    yield rt, clock, human, creature
    runtime.stop()


def _ticks(clock, count):
    for _ in range(count):
        clock.now += 1 / 30
        runtime.tick(bpy.context)


def test_ticks_pose_both_avatars_and_stop_restores_rest(running):
    rt, clock, human, creature = running
    _ticks(clock, 60)
    assert rt.session.stats.applied >= 100
    for arm in (human, creature):
        q = np.array([pb.rotation_quaternion for pb in arm.pose.bones])
        assert np.abs(q[:, 1:]).max() > 0.05, f"{arm.name} was not posed"
    bpy.context.scene.zzavatar.on_stop = "REST"
    runtime.stop()
    q = np.array([pb.rotation_quaternion for pb in human.pose.bones])
    np.testing.assert_allclose(q, np.tile([1, 0, 0, 0], (len(q), 1)))
    assert runtime.current() is None and overlay.active_handles() == []


def test_settings_change_live_without_reset(running):
    rt, clock, human, _ = running
    human.zzavatar.filter = "none"
    _ticks(clock, 20)
    avatar = next(a for a in rt.session.avatars if a.name == human.name)
    before = avatar.applied
    human.zzavatar.filter = "holt"
    human.zzavatar.use_threshold = True
    _ticks(clock, 1)   # the session picks edited settings up at its next tick
    assert avatar.pipeline.filters.names() == ["smoothing", "threshold"]
    holt = avatar.pipeline.filters["smoothing"]
    assert type(holt).__name__ == "KinectHoltFilter"
    human.zzavatar.smoothing = 0.9
    _ticks(clock, 9)
    assert avatar.pipeline.filters["smoothing"] is holt and holt.smoothing == pytest.approx(0.9)
    assert avatar.applied > before and rt.session.stats.ticks == 30


def test_calibrate_switches_to_retargeting(running):
    rt, clock, _, creature = running
    _ticks(clock, 15)
    assert runtime.calibrate() == 2
    avatar = next(a for a in rt.session.avatars if a.name == creature.name)
    assert isinstance(avatar.pipeline.solver, Retargeter)
    _ticks(clock, 5)


def test_record_lists_a_take_with_every_sample(running, tmp_path):
    rt, clock, _, _ = running
    _ticks(clock, 5)
    path = runtime.start_recording(bpy.context, folder=tmp_path)
    _ticks(clock, 45)
    recorded = rt.session.stats.recorded
    assert runtime.stop_recording(bpy.context) == path
    take = read_take(path)
    assert len(take) == recorded > 30
    item = bpy.context.scene.zzavatar.takes[bpy.context.scene.zzavatar.take_index]
    assert item.path == str(path) and item.samples == recorded


def test_debug_view_draws_the_sensor_skeleton(running):
    rt, clock, human, _ = running
    _ticks(clock, 3)
    bpy.context.scene.zzavatar.debug_view = True
    overlay.sync(bpy.context.scene, runtime.current())
    assert overlay.active_handles() == ["skeleton"]
    lines, line_colours, points, point_colours = overlay.skeleton_geometry(rt)
    assert len(lines) >= 2 * 20 and len(lines) == len(line_colours)
    assert len(points) >= 20 and len(points) == len(point_colours)


def test_nothing_survives_stop_unregister_or_loading_a_file(running, addon):
    bpy.context.scene.zzavatar.debug_view = True
    bpy.context.scene.zzavatar.background = "SENSOR"
    overlay.sync(bpy.context.scene, runtime.current())
    assert overlay.active_handles() == ["background", "skeleton"]
    bpy.ops.wm.read_factory_settings(use_empty=True)       # loading another file stops it
    assert runtime.current() is None and overlay.active_handles() == []
    assert runtime._on_load_pre in bpy.app.handlers.load_pre
    addon.unregister()
    try:
        assert runtime._on_load_pre not in bpy.app.handlers.load_pre
        assert overlay.active_handles() == []
    finally:
        addon.register()


def test_start_without_avatar_is_a_clear_error():
    from zzavatar_addon.core.errors import ZZError
    with pytest.raises(ZZError, match="no avatar to drive"):
        runtime.start(bpy.context, source=TakeSource(TAKE, threaded=False))
    assert runtime.current() is None


@pytest.mark.parametrize("kind", ["SENSOR", "DEPTH"])
def test_emulated_kinect_image_behind_the_avatar(kind):
    import time
    from zzavatar_addon.sources.kinect import KinectPoseSource
    import_avatar(bpy.context, SAMPLES / "humanoid" / "humanoid.obj")
    scene = bpy.context.scene
    scene.zzavatar.background = kind
    rt = runtime.start(bpy.context, source=KinectPoseSource(emulate=True))
    try:
        overlay.sync(scene, runtime.current())
        end = time.monotonic() + 10
        while bpy.data.images.get(overlay.SENSOR_IMAGE) is None and time.monotonic() < end:
            runtime.tick(bpy.context)
            time.sleep(0.02)
        image = bpy.data.images.get(overlay.SENSOR_IMAGE)
        assert image is not None and tuple(image.size) == (320, 240)
        pixels = np.empty(320 * 240 * 4, dtype=np.float32)
        image.pixels.foreach_get(pixels)
        assert pixels.reshape(-1, 4)[:, :3].std() > 0.01
        assert rt.session.source.status.startswith("streaming")
        # 200 ticks without pause: the image is uploaded once per new sensor frame, no more
        source = rt.session.source
        uploads, frames = overlay._shown["uploads"], source.stats.received
        for _ in range(200):
            runtime.tick(bpy.context)
        assert overlay._shown["uploads"] - uploads <= source.stats.received - frames
    finally:
        runtime.stop()
    assert bpy.data.images.get(overlay.SENSOR_IMAGE) is None
