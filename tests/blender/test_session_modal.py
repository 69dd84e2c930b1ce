"""The live session's modal operator driven by events: the timer ticks, the report's keys, Esc and right-click."""

from types import SimpleNamespace

import pytest

bpy = pytest.importorskip("bpy")

from zzavatar_addon.blender import overlay, runtime  # noqa: E402
from zzavatar_addon.blender.avatar import import_avatar  # noqa: E402
from zzavatar_addon.blender.session_ops import TICK, ZZAVATAR_OT_start  # noqa: E402
from zzavatar_addon.sources.files import TakeSource  # noqa: E402

from ..conftest import SAMPLES, StepClock  # noqa: E402


class Operator:
    """The Start operator's methods on a plain object: Blender makes operator instances only
    when it runs one, and the bpy module has no event loop to send them events."""

    modal = ZZAVATAR_OT_start.modal
    cancel = ZZAVATAR_OT_start.cancel
    _finish = ZZAVATAR_OT_start._finish

    def __init__(self, timer):
        self._timer = timer
        self.reports = []

    def report(self, kind, text):
        self.reports.append((set(kind), text))


def event(kind, value="PRESS", **modifiers):
    keys = {"ctrl": False, "alt": False, "shift": False, "oskey": False}
    keys.update(modifiers)
    return SimpleNamespace(type=kind, value=value, **keys)


@pytest.fixture
def started():
    """Two avatars, the session started as invoke() starts it (the sample take, a hand-stepped
    clock), and a real window timer."""
    human, _, _ = import_avatar(bpy.context, SAMPLES / "humanoid" / "humanoid.obj")
    creature, _, _ = import_avatar(bpy.context, SAMPLES / "creature" / "creature.obj")
    clock = StepClock()
    runtime.start(bpy.context, source=TakeSource(SAMPLES / "takes" / "sample_take.zztake", clock=clock,
                                                 threaded=False))
    wm = bpy.context.window_manager
    op = Operator(wm.event_timer_add(TICK, window=bpy.context.window))
    yield op, clock, human, creature
    runtime.stop()
    if op._timer is not None:
        wm.event_timer_remove(op._timer)


def _finished_and_clean(op):
    assert runtime.current() is None
    assert overlay.active_handles() == []
    assert op._timer is None   # removed from the window manager (Python cannot list its timers)
    assert ({"INFO"}, "ZZavatar: session stopped") in op.reports


def test_timer_ticks_and_each_key_does_what_the_reports_key_did(started):
    op, clock, human, creature = started
    context, settings = bpy.context, bpy.context.scene.zzavatar
    rt = runtime.current()
    for _ in range(10):
        clock.now += 1 / 30
        assert op.modal(context, event("TIMER", "NOTHING")) == {"PASS_THROUGH"}
    assert rt.session.stats.ticks == 10 and rt.session.stats.applied > 0

    # S: the next model, shown alone
    first = settings.active_avatar
    assert op.modal(context, event("S")) == {"RUNNING_MODAL"}
    second = settings.active_avatar
    assert second is not first and {second, first} == {human, creature}
    assert not second.hide_get() and first.hide_get()
    assert all(child.hide_get() for child in first.children)
    op.modal(context, event("S"))
    assert settings.active_avatar is first and not first.hide_get() and second.hide_get()

    # D: the debug view on, then off
    assert op.modal(context, event("D")) == {"RUNNING_MODAL"}
    assert settings.debug_view and overlay.active_handles() == ["skeleton"]
    op.modal(context, event("D"))
    assert not settings.debug_view and overlay.active_handles() == []

    # F: the next background: the sensor's colour image, its depth image, then each image of
    # the file (here the avatars' two textures)
    images = [i for i in bpy.data.images if i.type == "IMAGE"]
    assert len(images) == 2
    seen = []
    for _ in range(2 + len(images)):
        assert op.modal(context, event("F")) == {"RUNNING_MODAL"}
        seen.append((settings.background, settings.background_image if settings.background == "IMAGE" else None))
        assert overlay.active_handles() == ["background"]
    assert seen == [("SENSOR", None), ("DEPTH", None)] + [("IMAGE", i) for i in images]
    op.modal(context, event("F"))
    assert settings.background == "SENSOR"

    # G: the background off, then on again
    assert op.modal(context, event("G")) == {"RUNNING_MODAL"}
    assert settings.background == "NONE" and overlay.active_handles() == []
    op.modal(context, event("G"))
    assert settings.background == "IMAGE" and overlay.active_handles() == ["background"]

    # Key releases, keys with a modifier and other keys pass through and change nothing
    for ev in (event("D", "RELEASE"), event("D", ctrl=True), event("S", shift=True), event("A")):
        assert op.modal(context, ev) == {"PASS_THROUGH"}
    assert not settings.debug_view and settings.active_avatar is first
    assert runtime.current() is rt


@pytest.mark.parametrize("key", ["ESC", "RIGHTMOUSE"])
def test_esc_and_right_click_finish_and_leave_nothing(started, key):
    op, clock, _, _ = started
    context = bpy.context
    settings = context.scene.zzavatar
    op.modal(context, event("D"))
    op.modal(context, event("F"))
    assert overlay.active_handles() == ["background", "skeleton"]
    handles = [h for h in overlay._handles.values() if h is not None]
    assert op.modal(context, event(key, "RELEASE")) == {"PASS_THROUGH"}   # only a press stops
    assert runtime.current() is not None
    assert op.modal(context, event(key)) == {"FINISHED"}
    _finished_and_clean(op)
    for handle in handles:
        with pytest.raises(ValueError, match="already removed"):
            bpy.types.SpaceView3D.draw_handler_remove(handle, "WINDOW")
    assert settings.debug_view   # the settings stay for the next session


def test_stop_button_or_a_file_load_ends_the_modal_at_its_next_event(started):
    op, clock, _, _ = started
    bpy.ops.zzavatar.stop()
    assert op.modal(bpy.context, event("TIMER", "NOTHING")) == {"FINISHED"}
    _finished_and_clean(op)
