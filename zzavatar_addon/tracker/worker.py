"""The tracker in a thread of its own: fed the newest depth frame, older ones dropped, the
skeletons it finds waiting in a queue for the UI thread to drain."""

import queue
import threading
import time
import traceback

from ..core.child import COURIER_NICE, lower_priority
from ..core.errors import ZZError
from ..core.queues import drain, put_newest

RESULTS = 8                 # finished frames kept for the UI thread at most (oldest dropped)
IDLE_WAIT = 0.1             # s the thread sleeps between checks for a new frame or a stop


class TrackerWorker:
    """Runs tracker.process(depth, unit, timestamp) on the newest frame submitted.

    submit() never blocks: a frame not yet started is replaced by a newer one (counted in
    `dropped`). A bad frame (a ZZError from the tracker) or an unexpected error is reported in
    `last_error` and the thread goes on with the next frame."""

    thread_name = "zzavatar-tracker"

    def __init__(self, tracker, unit, clock=time.monotonic):
        self.tracker = tracker
        self.unit = unit
        self.clock = clock
        self.results = queue.Queue(maxsize=RESULTS)
        self.tracked = 0
        self.dropped = 0
        self.failed = 0
        self.last_error = ""
        self.busy = 0.0               # seconds spent tracking
        self.users = []               # user ids of the newest frame, nearest first
        self._slot = None
        self._cond = threading.Condition()
        self._stop = False
        self._thread = None

    @property
    def running(self):
        return self._thread is not None and self._thread.is_alive()

    def start(self):
        """Start the thread (again after stop())."""
        if self.running:
            return
        self._stop = False
        self._thread = threading.Thread(target=self._run, name=self.thread_name, daemon=True)
        self._thread.start()

    def stop(self, timeout=2.0):
        """Stop the thread; a frame being tracked is finished first."""
        with self._cond:
            self._stop = True
            self._cond.notify()
        if self._thread is not None:
            self._thread.join(timeout)
        self._thread = None

    def submit(self, depth, timestamp):
        """Hand over the newest depth frame (the array must not be written afterwards)."""
        with self._cond:
            if self._slot is not None:
                self.dropped += 1
            self._slot = (depth, timestamp)
            self._cond.notify()

    def drain(self):
        """Every finished frame's PoseSamples, oldest frame first, as one flat list."""
        return [s for samples in drain(self.results) for s in samples]

    def _run(self):
        lower_priority(COURIER_NICE, thread=True)
        while True:
            with self._cond:
                while self._slot is None and not self._stop:
                    self._cond.wait(IDLE_WAIT)
                if self._stop:
                    return
                depth, timestamp = self._slot
                self._slot = None
            kind, payload, busy = self._track(depth, timestamp)
            self.busy += busy
            if kind == "samples":
                self.tracked += 1
                self.users = [s.user_id for s in payload]
                if payload:
                    put_newest(self.results, payload)
            elif kind == "error":
                self.failed += 1
                self.last_error = payload

    def _track(self, depth, timestamp):
        """("samples", list, seconds) or ("error", message, seconds): one frame tracked here."""
        start = time.perf_counter()
        kind, payload = track_one(self.tracker, self.unit, depth, timestamp)
        return kind, payload, time.perf_counter() - start


def track_one(tracker, unit, depth, timestamp):
    """("samples", list) or ("error", message): one frame tracked, its errors caught."""
    try:
        return "samples", tracker.process(depth, unit, timestamp)
    except ZZError as exc:
        return "error", str(exc)
    except Exception as exc:      # a tracker bug must not end live tracking
        traceback.print_exc()
        return "error", f"tracker error: {exc!r}"
