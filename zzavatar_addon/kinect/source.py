"""KinectSource: device I/O in a background thread, frames handed over through a queue."""

import queue
import threading
import time
from dataclasses import dataclass

import numpy as np

from ..core.errors import ZZError
from ..core.queues import drain, put_newest
from .convert import bayer_grbg_to_rgb, preview, raw_to_mm_table, unpack_10bit, unpack_11bit
from .device import NUM_XFERS, PKTS_PER_XFER, KinectDevice
from .discovery import find_kinect, find_kinects


PREVIEW_BUFFERS = 3


@dataclass
class KinectFrame:
    """The latest depth and colour (or IR) the source has, with their camera timestamps."""

    depth: np.ndarray = None          # uint16 (480, 640) raw 11-bit values, 2047 = none
    depth_timestamp: int = None
    rgb: np.ndarray = None            # uint8 (480, 640, 3)
    rgb_timestamp: int = None
    ir: np.ndarray = None             # uint16 (488, 640) 10-bit, when streaming IR
    accel: tuple = None               # m/s^2 (x, y, z) from the motor device
    tilt_degrees: float = None
    received_at: float = None         # time.monotonic() of the newest part


class KinectSource:
    """A Kinect v1 as a live source of depth and colour frames."""

    kind = "kinect_v1"

    def __init__(self, serial=None, *, backend=None, depth=True, video=True, ir=False,
                 transport="multi", num_xfers=NUM_XFERS, pkts_per_xfer=PKTS_PER_XFER,
                 queue_size=8, reconnect_interval=0.5, accel_interval=0.1, convert=True):
        self.serial = serial
        self.backend = backend
        self.want = dict(depth=depth, video=video and not ir, ir=ir)
        self.device_kw = dict(transport=transport, num_xfers=num_xfers, pkts_per_xfer=pkts_per_xfer)
        self.queue = queue.Queue(maxsize=queue_size)
        self.reconnect_interval = reconnect_interval
        self.accel_interval = accel_interval
        self.convert = convert
        # colour frames are decoded (Bayer to RGB: half the driver thread's time) only while
        # somebody looks at them; the others are counted and dropped
        self.decode_video = True
        self.video_undecoded = 0
        self.latest = KinectFrame()
        # Viewport backgrounds: for the kinds ("depth", "rgb") in preview_kinds, the thread that
        # receives frames also converts each into previews[kind] = (timestamp, RGBA at
        # 1/preview_step), so that the UI thread only copies it into the image. Each kind rotates
        # PREVIEW_BUFFERS buffers: the one the UI thread took stays untouched for two frames.
        self.preview_kinds = frozenset()
        self.preview_step = 2
        self.previews = {}
        self._preview_buffers = {}
        self.mm_table = None
        self.registration = None
        self.last_error = ""
        self.close_error = ""          # why the last device given up failed to close (see _retire)
        self.reconnects = 0
        self.queue_overflows = 0
        self._status = "stopped"
        self._thread = None
        self._stop = threading.Event()
        self._dev = None
        self._accel = None
        self.tilt_state = None
        self._done_counts = [0, 0]   # received, lost: of devices already closed
        self._lock = threading.Lock()

    # --- public API ----------------------------------------------------------
    @property
    def status(self):
        """'streaming', 'lost' or 'stopped'."""
        return self._status

    def available(self):
        """True if a Kinect v1 can be found now (never raises)."""
        try:
            return bool(find_kinects(self._backend()))
        except ZZError:
            return False

    def start(self):
        """Open the Kinect and start streaming; raises ZZError if it cannot be opened."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._dev = self._open()
        self._status = "streaming"
        self._thread = threading.Thread(target=self._run, name="kinect-v1-source", daemon=True)
        self._thread.start()

    def stop(self):
        """Stop streaming and release the device."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self._thread = None
        self._status = "stopped"

    def drain(self):
        """Every (kind, array, timestamp, monotonic time) waiting in the queue, oldest first."""
        return drain(self.queue)

    def refresh(self):
        """Take every frame waiting in the queue (non-blocking); returns the latest KinectFrame."""
        got = False
        for kind, data, ts, when in self.drain():
            got = True
            f = self.latest
            if kind == "depth":
                f.depth, f.depth_timestamp = data, ts
            elif kind == "rgb":
                f.rgb, f.rgb_timestamp = data, ts
            elif kind == "ir":
                f.ir, f.rgb_timestamp = data, ts
            f.received_at = when
        if self._accel is not None:
            self.latest.accel, self.latest.tilt_degrees = self._accel
        return self.latest if got else None

    @property
    def frames_received(self):
        """Frames (depth plus colour) reassembled complete since start."""
        return self._done_counts[0] + self._counts(self._dev)[0]

    @property
    def frames_dropped(self):
        """Frames lost to missing or broken packets since start."""
        return self._done_counts[1] + self._counts(self._dev)[1]

    def depth_mm(self, depth=None):
        """Depth in millimetres from the camera's own parameters (uint16, 0 = none)."""
        d = self.latest.depth if depth is None else depth
        if d is None:
            return None
        table = self.mm_table if self.mm_table is not None else raw_to_mm_table()
        return table[np.minimum(d, 2047)]

    # --- internals -------------------------------------------------------------
    def _backend(self):
        if self.backend is None:
            from .backend import get_backend
            self.backend = get_backend()
        return self.backend

    @staticmethod
    def _counts(dev):
        if dev is None:
            return 0, 0
        rec = lost = 0
        for a in (dev.depth, dev.video):
            if a is not None:
                rec += a.frames_ok
                lost += a.frames_lost
        return rec, lost

    def _open(self):
        info = find_kinect(self.serial, self._backend())
        if info.error:
            raise info.exc
        self.serial = info.serial
        dev = KinectDevice(info, **self.device_kw).open()
        try:
            dev.start(depth=self.want["depth"], video=self.want["video"], ir=self.want["ir"],
                      on_depth=self._on_depth, on_video=self._on_video)
        except BaseException:
            dev.stop()
            raise
        self.registration = dev.registration
        if dev.registration is not None:
            self.mm_table = raw_to_mm_table(dev.registration.zero_plane)
        return dev

    def _put(self, item):
        kind, data, ts, _ = item
        if kind in self.preview_kinds:
            self._make_preview(kind, data, ts)
        self.queue_overflows += put_newest(self.queue, item)

    def _make_preview(self, kind, data, ts):
        ring = self._preview_buffers.setdefault(kind, [None] * PREVIEW_BUFFERS)
        out = preview(kind, data, self.preview_step, self.mm_table, ring[-1])
        ring.insert(0, ring.pop())
        ring[0] = out
        self.previews[kind] = (ts, out)

    def _on_depth(self, raw, ts):
        data = unpack_11bit(raw) if self.convert else bytes(raw)
        self._put(("depth", data, ts, time.monotonic()))

    def _on_video(self, raw, ts):
        if not self.decode_video and not self.want["ir"]:
            self.video_undecoded += 1
            return
        if self.want["ir"]:
            data = unpack_10bit(raw) if self.convert else bytes(raw)
            self._put(("ir", data, ts, time.monotonic()))
        else:
            data = bayer_grbg_to_rgb(bytes(raw)) if self.convert else bytes(raw)
            self._put(("rgb", data, ts, time.monotonic()))

    def _retire(self, dev):
        rec, lost = self._counts(dev)
        self._done_counts[0] += rec
        self._done_counts[1] += lost
        try:
            dev.stop()
        except Exception as exc:   # on the device thread: what escaped would end the reconnect loop
            # A device given up (unplugged, reset) may fail to close: kept apart from last_error,
            # which the next reconnect attempt replaces at once.
            self.close_error = f"{type(exc).__name__}: {exc}"

    def _run(self):
        next_accel = 0.0
        dev = self._dev
        while not self._stop.is_set():
            if dev is None:
                try:
                    dev = self._open()
                    self._dev = dev
                    self.reconnects += 1
                    self._status = "streaming"
                except Exception as exc:   # keep trying; nothing escapes the thread
                    self.last_error = str(exc)
                    self._stop.wait(self.reconnect_interval)
                    continue
            try:
                dev.poll(0.05)
                if dev.motor is not None and time.monotonic() >= next_accel:
                    next_accel = time.monotonic() + self.accel_interval
                    st = dev.motor.state()
                    self._accel = (st.accel, st.tilt_degrees)
                    self.tilt_state = st
            except Exception as exc:       # unplug, USB errors: report, retry
                self.last_error = str(exc)
                self._status = "lost"
                self._dev = None
                self._retire(dev)
                dev = None
        if dev is not None:
            self._dev = None
            self._retire(dev)
