"""The Kinect v1 read in a process of its own (kinect/process.py): the emulated device's frames
arrive intact, no driver or emulator thread runs in this process, errors are the driver's own,
and a child that dies is replaced."""

import os
import signal
import sys
import threading
import time
from functools import partial

import numpy as np
import pytest

from zzavatar_addon.core.errors import ZZError
from zzavatar_addon.kinect.emulator import ArrayFrames, emulated_backend
from zzavatar_addon.kinect.process import KinectProcess
from zzavatar_addon.kinect.source import KinectSource

from ..conftest import process_gone


def _frames(count=3):
    """Distinct 11-bit depth frames (a ramp shifted per frame) with a hole."""
    y, x = np.mgrid[:480, :640]
    frames = [((x + y + 97 * k) % 400 + 500).astype(np.uint16) for k in range(count)]
    for f in frames:
        f[100:140, 200:260] = 2047
    return frames


def _until(kinect, test, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        kinect.refresh()
        if test():
            return True
        time.sleep(0.01)
    return False


def test_the_emulated_devices_frames_arrive_intact_from_another_process():
    sent = _frames()
    before = set(threading.enumerate())
    kinect = KinectProcess(backend=partial(emulated_backend, ArrayFrames(sent)))
    kinect.decode_video = False
    kinect.start()
    seen = []
    try:
        pid = kinect.pid
        assert pid not in (None, os.getpid()) and kinect.in_process == "" and kinect.status == "streaming"
        assert {t.name for t in set(threading.enumerate()) - before} == {"zzavatar-kinect-courier"}
        stamps = set()

        def three_new():
            f = kinect.latest
            if f.depth is not None and f.depth_timestamp not in stamps:
                stamps.add(f.depth_timestamp)
                seen.append(f.depth.copy())
            return len(seen) >= 4
        assert _until(kinect, three_new)
        assert kinect.registration is not None and kinect.mm_table is not None and kinect.serial
        assert _until(kinect, lambda: kinect.frames_received >= 4)    # counts come every STATE_EVERY s
        assert kinect.frames_dropped == 0
        assert kinect.latest.rgb is None and kinect.video_undecoded >= 1     # colour not asked for
    finally:
        kinect.stop()
    for depth in seen:
        assert depth.shape == (480, 640) and depth.dtype == np.uint16
        assert any(np.array_equal(depth, s) for s in sent)
    assert len({d.tobytes() for d in seen}) >= 2
    assert kinect.status == "stopped" and process_gone(pid)
    mm = kinect.depth_mm(seen[0])
    assert mm[120, 230] == 0 and mm[300, 300] > 0


def test_colour_is_decoded_in_the_child_only_while_asked():
    kinect = KinectProcess(backend=emulated_backend)
    kinect.decode_video = False
    kinect.start()
    try:
        assert _until(kinect, lambda: kinect.video_undecoded >= 3)
        assert kinect.latest.rgb is None
        kinect.decode_video = True
        assert _until(kinect, lambda: kinect.latest.rgb is not None)
        rgb = kinect.latest.rgb
        assert rgb.shape == (480, 640, 3) and rgb.dtype == np.uint8 and rgb.std() > 0
        kinect.decode_video = False
        skipped = kinect.video_undecoded
        assert _until(kinect, lambda: kinect.video_undecoded > skipped + 2)
    finally:
        kinect.stop()


def test_no_device_gives_the_drivers_own_error():
    with pytest.raises(ZZError) as here:
        KinectSource().start()
    with pytest.raises(ZZError) as there:
        KinectProcess().start()
    assert str(there.value) == str(here.value)


def test_a_child_that_dies_is_replaced():
    kinect = KinectProcess(backend=emulated_backend, restart_after=0.2)
    kinect.start()
    try:
        assert _until(kinect, lambda: kinect.frames_received >= 2)
        first = kinect.pid
        os.kill(first, signal.SIGKILL)
        assert _until(kinect, lambda: kinect.status == "lost", timeout=5)
        assert "ended" in kinect.last_error
        assert _until(kinect, lambda: kinect.restarts == 1 and kinect.status == "streaming")
        before = kinect.latest.depth_timestamp
        assert _until(kinect, lambda: kinect.latest.depth_timestamp != before)
        assert kinect.pid != first and process_gone(first)
    finally:
        kinect.stop()
    assert process_gone(kinect.pid)


def test_without_a_python_to_start_it_reads_the_device_in_a_thread(monkeypatch):
    monkeypatch.setattr(sys, "executable", "/nonexistent/python")
    kinect = KinectProcess(backend=emulated_backend)
    kinect.start()
    try:
        assert "could not start" in kinect.in_process and kinect.pid is None
        assert _until(kinect, lambda: kinect.latest.depth is not None)
    finally:
        kinect.stop()
    assert kinect.status == "stopped"


def test_the_process_works_for_the_package_installed_as_an_extension(as_extension):
    """The backend's maker is pickled by its name under bl_ext.user_default.zzavatar, which the
    child's Python knows only through the package's own boot."""
    kinect = as_extension("kinect.process").KinectProcess(backend=as_extension("kinect.emulator").emulated_backend)
    kinect.start()
    try:
        assert kinect.in_process == "" and _until(kinect, lambda: kinect.latest.depth is not None)
    finally:
        kinect.stop()
