"""The Kinect v1 pose source through the real driver and the USB-level emulator."""

import time

import numpy as np

from zzavatar_addon.motion.sample import PoseSample
from zzavatar_addon.sources.kinect import KinectPoseSource


def _until(source, test, timeout=10.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        source.refresh()
        if test():
            return True
        time.sleep(0.02)
    return False


def test_emulated_kinect_streams_colour_without_a_tracker():
    source = KinectPoseSource(emulate=True)
    assert source.available()
    source.start()
    try:
        assert _until(source, lambda: source.color_image() is not None)
        rgb = source.color_image()
        assert rgb.shape == (480, 640, 3) and rgb.dtype == np.uint8 and rgb.std() > 0
        assert "no skeleton tracker" in source.status and not source.is_tracking()
    finally:
        source.stop()
    assert source.status == "stopped"


class CountingTracker:
    """Stands where the depth tracker goes (the source's plumbing is under test, not the
    tracker): one PoseSample per depth frame it is given, each frame's bytes noted."""

    def __init__(self):
        self.shapes, self.units, self.seen = [], set(), []

    def process(self, depth, unit, timestamp):
        self.shapes.append(depth.shape)
        self.units.add(unit)
        self.seen.append(depth.tobytes())
        return [PoseSample(timestamp, np.zeros((25, 3)), user_id=1)]


def test_each_new_depth_frame_goes_to_the_tracker_at_most_once_at_320x240():
    tracker = CountingTracker()            # in a thread, so that its notes are kept here
    source = KinectPoseSource(tracker=tracker, emulate=True, track_in="thread")
    source.start()
    got = []
    try:
        end = time.monotonic() + 10
        while len(got) < 3 and time.monotonic() < end:
            got += source.refresh()
            time.sleep(0.02)
    finally:
        source.stop()
    assert len(got) >= 3 and source.skeleton() is got[-1]
    assert set(tracker.shapes) == {(240, 320)} and tracker.units == {"disparity"}
    assert len(set(tracker.seen)) == len(tracker.seen)            # no frame tracked twice
    assert len(got) <= source.frames_tracked <= source.frames_seen
    assert source.users() == [1]


def test_colour_is_decoded_only_while_somebody_looks_at_it():
    source = KinectPoseSource(emulate=True)
    source.start()
    try:
        assert _until(source, lambda: source.kinect.video_undecoded >= 3)     # nobody asked yet
        assert source.frame is None or source.frame.rgb is None
        assert _until(source, lambda: source.sensor_image("color") is not None)
        serial, rgba = source.sensor_image("color")
        assert rgba.shape == (240, 320, 4) and rgba[..., :3].std() > 0 and serial[0] == "color"
        skipped = source.kinect.video_undecoded
        assert _until(source, lambda: source.kinect.video_undecoded > skipped + 2, timeout=10)  # looked away
    finally:
        source.stop()


def test_the_device_is_read_in_a_process_of_its_own():
    import os
    import threading

    from zzavatar_addon.kinect.process import KinectProcess
    before = set(threading.enumerate())
    source = KinectPoseSource(emulate=True)
    source.start()
    try:
        assert _until(source, lambda: source.frame is not None and source.frame.depth is not None)
        assert isinstance(source.kinect, KinectProcess) and source.kinect.pid not in (None, os.getpid())
        names = {t.name for t in set(threading.enumerate()) - before}
        assert names == {"zzavatar-kinect-courier"}, names
        assert source.status.startswith("streaming") and "thread" not in source.status
    finally:
        source.stop()


def test_the_background_is_converted_off_the_ui_thread():
    import threading

    source = KinectPoseSource(emulate=True)
    makers = []
    real = source.kinect._make_preview

    def noted(kind, data, ts):      # the real conversion, noting the thread it runs on
        makers.append(threading.get_ident())
        real(kind, data, ts)
    source.kinect._make_preview = noted
    source.start()
    try:
        assert _until(source, lambda: source.sensor_image("depth") is not None)
        serial, rgba = source.sensor_image("depth")
        assert source.sensor_image("depth", since=serial) is None or source.kinect.previews["depth"][0] != serial[1]
    finally:
        source.stop()
    assert makers and threading.get_ident() not in makers
    assert serial[0] == "depth" and rgba.shape == (240, 320, 4) and np.all(rgba[..., 3] == 1.0)
    assert 0.0 <= rgba[..., 0].min() and rgba[..., 0].max() <= 1.0 and rgba[..., 0].std() > 0.02
