"""A Kinect v1 read in a process of its own (kinect/serve.py), so the driver's packet work (and
the emulator's, standing in for a device) holds none of the interpreter lock Blender's UI
thread needs. Same interface as KinectSource: frames come back over the child's stdout into
the same queue, and refresh(), depth_mm() and the counters are KinectSource's."""

import pickle
import threading

import numpy as np

from ..core import child as children
from ..core.errors import ZZError
from .source import KinectSource

CHILD_ERRORS = (OSError, EOFError, ValueError, RuntimeError, pickle.UnpicklingError)
RESTART_AFTER = 1.0      # s before a child that ended is started again


class KinectProcess(KinectSource):
    """KinectSource whose device is opened and streamed in a child process.

    backend: a picklable callable making the pyusb backend in the child (None: the system's
    libusb), such as kinect.emulator.emulated_backend, with which a device is always
    available (it stands in for one; start() still raises what opening it raises). Where no
    child can be started the device is read in a thread of this process as KinectSource does,
    and `in_process` says why ("" while a child runs). A child that ends is started again
    (counted in `restarts`); the status is "lost" meanwhile, with the reason in last_error."""

    def __init__(self, serial=None, *, backend=None, restart_after=RESTART_AFTER, **options):
        self._decode = True
        self._child = None
        super().__init__(serial, **options)
        self.make_backend = backend
        self.options = options
        self.restart_after = restart_after
        self.in_process = ""
        self.pid = None
        self.restarts = 0
        self._told = {}                 # the child's counters as it last told them
        self._write_lock = threading.Lock()

    @property
    def decode_video(self):
        """Whether colour frames are decoded (told to the child when it changes)."""
        return self._decode

    @decode_video.setter
    def decode_video(self, value):
        value = bool(value)
        if value != self._decode:
            self._decode = value
            self._tell(("video", value))

    @property
    def frames_received(self):
        return super().frames_received + self._told.get("received", 0)

    @property
    def frames_dropped(self):
        return super().frames_dropped + self._told.get("lost", 0)

    def available(self):
        return self.make_backend is not None or super().available()

    def _backend(self):
        if self.backend is None and self.make_backend is not None:
            self.backend = self.make_backend()
        return super()._backend()

    def start(self):
        """Start the child and open the device in it; raises ZZError (the driver's own message)
        if it cannot be opened. Falls back to a thread of this process if no child can start."""
        if self._thread is not None:
            return
        self._stop.clear()
        try:
            child, ready = self._spawn()
        except CHILD_ERRORS as exc:
            self.in_process = f"the Kinect process could not start ({exc}): reading the device in a thread"
            super().start()
            return
        self.in_process = ""
        self._take_ready(ready)
        self._child = child
        self._status = "streaming"
        self._thread = threading.Thread(target=self._courier, name="zzavatar-kinect-courier", daemon=True)
        self._thread.start()

    def stop(self):
        """Stop streaming: the child ends (closing its input ends it; killed if it lingers)."""
        self._stop.set()
        child = self._child
        if child is not None:
            children.close(child.stdin)
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout=5)
        if child is not None:
            children.finish(child)
        self._child = None
        self._status = "stopped"

    def _spawn(self):
        """A child with the device open: (child, its ready message); ZZError when the device
        cannot be opened, CHILD_ERRORS when the child itself fails."""
        child = children.spawn("kinect.serve")
        try:
            children.send(child.stdin, {"serial": self.serial, "backend": self.make_backend,
                                        "options": self.options, "decode_video": self._decode})
            kind, payload = children.receive(child.stdout)
        except BaseException:
            children.finish(child)
            raise
        if kind == "error":
            children.finish(child)
            raise ZZError(payload)
        if kind != "ready":
            children.finish(child)
            raise RuntimeError(f"the Kinect process said {kind!r}")
        self.pid = child.pid
        return child, payload

    def _take_ready(self, ready):
        self.serial, self.registration, self.mm_table = ready["serial"], ready["registration"], ready["mm_table"]

    def _tell(self, message):
        child = self._child
        if child is None:
            return
        with self._write_lock:
            try:
                children.send(child.stdin, message)
            except (OSError, ValueError):
                pass        # the child ended: the courier reports it and starts another

    def _courier(self):
        """Read the child's frames into the queue, and its state; start another if it ends."""
        children.lower_priority(children.COURIER_NICE, thread=True)
        child = self._child
        while not self._stop.is_set():
            try:
                self._read(child)
            except CHILD_ERRORS as exc:
                if self._stop.is_set():
                    return
                code = children.finish(child)
                self._child = None
                self._done_counts[0] += self._told.get("received", 0)
                self._done_counts[1] += self._told.get("lost", 0)
                self._told = {}
                self._status = "lost"
                self.last_error = f"the Kinect process ended ({exc}; exit code {code}); starting it again"
            while not self._stop.is_set():
                self._stop.wait(self.restart_after)
                if self._stop.is_set():
                    return
                try:
                    child, ready = self._spawn()
                except (ZZError, *CHILD_ERRORS) as exc:
                    self.last_error = f"{exc} (trying again)"
                    continue
                if self._stop.is_set():
                    children.finish(child)
                    return
                self.restarts += 1
                self._take_ready(ready)
                self._child = child
                self._status = "streaming"
                break

    def _read(self, child):
        while not self._stop.is_set():
            kind, *payload = children.receive(child.stdout)
            if kind == "frame":
                name, shape, dtype, ts, when = payload
                data = np.frombuffer(children.read_message(child.stdout), dtype).reshape(shape)
                self._put((name, data, ts, when))
            elif kind == "state":
                self._take_state(payload[0])
            elif kind == "error":
                raise RuntimeError(payload[0])

    def _take_state(self, state):
        self._told = state
        self._status = state["status"]
        self.last_error, self.close_error = state["last_error"], state["close_error"]
        self.reconnects, self.video_undecoded = state["reconnects"], state["video_undecoded"]
        self.tilt_state, self._accel = state["tilt_state"], state["accel"]
