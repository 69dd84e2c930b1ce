"""A Kinect v1 as a pose source: depth and colour from the USB driver, skeletons from the tracker.

Device I/O runs in a process of its own (kinect/process.py; or the driver's own thread,
kinect/source.py) and tracking in another (tracker/process.py; or a thread,
tracker/worker.py): `refresh()`, on the UI thread,
only drains the driver's queue, hands the newest depth frame to the tracker and takes the
skeletons it finished, one stream of PoseSamples per person (user ids from 1, the nearest person first). Without a
tracker the source streams depth and colour only (for the viewport background).
"""

import time

from ..tracker.frames import DISPARITY
from ..tracker.process import TrackerProcess
from ..tracker.worker import TrackerWorker
from .base import PoseSource


BACKGROUND_STEP = 2          # the viewport background at 320x240: a quarter of the pixels to convert and copy
COLOR_IDLE = 1.0             # s without a look at the colour image before it is no longer decoded


def _device(emulate, device_in):
    """The KinectSource for a device (or the emulator), read in a child process or a thread."""
    from ..kinect.emulator import emulated_backend
    if device_in == "process":
        from ..kinect.process import KinectProcess
        return KinectProcess(backend=emulated_backend if emulate else None)
    from ..kinect.source import KinectSource
    return KinectSource(backend=emulated_backend() if emulate else None)


class KinectPoseSource(PoseSource):
    """Wraps a KinectSource; its tracker (tracker.Tracker) runs in a TrackerProcess (track_in
    "process", the default: its Python work then does not hold the interpreter lock the UI
    thread needs) or a TrackerWorker thread ("thread"). Without a `kinect` given, the device
    (or the emulator, `emulate`) is read in a process of its own too (device_in "process",
    kinect/process.py) or in a thread ("thread").

    input_step: depth pixels taken per row and column (2: 640x480 -> 320x240, what the
    tracker is measured at)."""

    kind = "kinect_v1"

    def __init__(self, kinect=None, tracker=None, emulate=False, clock=time.monotonic, stale_after=0.5,
                 input_step=2, track_in="process", device_in="process"):
        super().__init__(clock, stale_after)
        if kinect is None:
            kinect = _device(emulate, device_in)
        self.kinect = kinect
        self.tracker = tracker
        workers = {"process": TrackerProcess, "thread": TrackerWorker}
        self.worker = None if tracker is None else workers[track_in](tracker, DISPARITY, clock)
        self.input_step = input_step
        self.frame = None
        self.frames_seen = 0
        self._depth_seen = None
        self._preview_asked = {}
        self._color_asked = None
        kinect.decode_video = False

    @property
    def status(self):
        k = self.kinect
        state = k.status
        if state != "streaming":
            return f"{state} ({k.last_error})" if state == "lost" and k.last_error else state
        where = getattr(k, "in_process", "")
        where = f" ({where})" if where else ""
        if self.worker is None:
            return "streaming depth and colour (no skeleton tracker)" + where
        w = self.worker
        users = len(w.users)
        text = f"streaming, {users} user{'s' if users != 1 else ''}" if users else "streaming, no user"
        return text + (f" (last bad frame: {w.last_error})" if w.last_error else "") + where

    @status.setter
    def status(self, value):  # PoseSource.__init__ sets it; the device's state wins
        pass

    def available(self):
        return self.kinect.available()

    @property
    def frames_tracked(self):
        """Depth frames the tracker finished."""
        return 0 if self.worker is None else self.worker.tracked

    def start(self):
        self.kinect.start()
        if self.worker is not None:
            self.worker.start()
        self.running = True

    def stop(self):
        if self.worker is not None:
            self.worker.stop()
        self.kinect.stop()
        self.running = False

    def _pull(self):
        asked = self._color_asked
        if self.kinect.decode_video and (asked is None or self.clock() - asked > COLOR_IDLE):
            self.kinect.decode_video = False
        kinds = self.kinect.preview_kinds
        if kinds:
            now = self.clock()
            idle = {k for k in kinds if now - self._preview_asked.get(k, now) > COLOR_IDLE}
            if idle:
                self.kinect.preview_kinds = kinds - idle
        frame = self.kinect.refresh()
        if frame is not None:
            self.frame = frame
            self.stats.received += 1
            if (self.worker is not None and frame.depth is not None
                    and frame.depth_timestamp != self._depth_seen):
                self._depth_seen = frame.depth_timestamp
                self.frames_seen += 1
                step = self.input_step
                self.worker.submit(frame.depth[::step, ::step], self.clock())
        return [] if self.worker is None else self.worker.drain()

    def users(self):
        """The users in the newest tracked frame, nearest first (else those seen so far)."""
        if self.worker is not None and self.worker.users:
            return list(self.worker.users)
        return super().users()

    def is_tracking(self, user_id=None):
        return self.worker is not None and super().is_tracking(user_id)

    def color_image(self):
        """The newest colour frame, (480, 640, 3) uint8, or None (colour is decoded from the
        first call on, while calls keep coming)."""
        self._want_color()
        return None if self.frame is None else self.frame.rgb

    def _want_color(self):
        self._color_asked = self.clock()
        self.kinect.decode_video = True

    def sensor_image(self, kind, since=None):
        """The newest preview the driver's side made of the colour or depth image (see
        KinectSource.preview_kinds; asking turns it on, for COLOR_IDLE s)."""
        key = "depth" if kind == "depth" else "rgb"
        self._preview_asked[key] = self.clock()
        if key not in self.kinect.preview_kinds:
            self.kinect.preview_step = BACKGROUND_STEP
            self.kinect.preview_kinds = self.kinect.preview_kinds | {key}
        if key == "rgb":
            self._want_color()
        got = self.kinect.previews.get(key)
        if got is None or (kind, got[0]) == since:
            return None
        return (kind, got[0]), got[1]
