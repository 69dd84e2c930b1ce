"""The tracker in a process of its own, so its Python work does not hold the interpreter lock
Blender's UI thread and the USB driver's thread need. Same interface as TrackerWorker.

The child (core/child.py) runs tracker/serve.py; frames go over its stdin and skeletons
come back over its stdout. One frame is in flight at a time:
newer frames replace the one waiting, as in the thread."""

import pickle
import time

from ..core.child import SIZE, close as _close, end as _end, finish, receive as _read_reply, spawn, write_message
from .worker import TrackerWorker

# numpy's BLAS splits even the fit's 250x63 products over threads: on two cores shared with
# Blender that made the fit 5 times slower (measured, scripts/bench_tracker.py), so one thread
ONE_BLAS_THREAD = {name: "1" for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                                          "VECLIB_MAXIMUM_THREADS")}
RESTART_AFTER = 1.0                                # s before a child that died is started again
SPAWN_ERRORS = (OSError, EOFError, RuntimeError, pickle.UnpicklingError)


class TrackerProcess(TrackerWorker):
    """Runs tracker.process(depth, unit, timestamp) in a child process on the newest frame submitted.

    The tracker object is pickled to the child when it starts (and again if the child has to be
    restarted: the users found so far are then lost). Counters as TrackerWorker's; `restarts`
    counts children that died and were replaced. Where no child can be started at all, the
    tracker runs in the courier thread instead (`in_process` then says why)."""

    thread_name = "zzavatar-tracker-courier"

    def __init__(self, tracker, unit, clock=time.monotonic):
        super().__init__(tracker, unit, clock)
        self.restarts = 0
        self.pid = None
        self.in_process = ""
        self._child = None

    def stop(self, timeout=2.0):
        """Stop the courier and end the child (closing its input ends it; killed if it lingers)."""
        child = self._child
        if child is not None:
            _close(child.stdin)
        super().stop(timeout)
        if child is not None:
            finish(child, timeout)
        self._child = None

    def _track(self, depth, timestamp):
        if self.in_process:
            return super()._track(depth, timestamp)
        child = self._child
        try:
            if child is None:
                try:
                    child = self._spawn()
                except SPAWN_ERRORS as exc:
                    if self.pid is not None:
                        raise
                    self.in_process = f"the tracker process could not start ({exc}): tracking in a thread"
                    self.last_error = self.in_process
                    return super()._track(depth, timestamp)
            kind, payload = _exchange(child, depth, timestamp)
        except SPAWN_ERRORS + (ValueError,) as exc:    # ValueError: stop() closed its input meanwhile
            if self._stop:
                return None, None, 0.0
            code = None if child is None else _end(child)
            if child is not None:
                self.restarts += 1
            self._child = None
            time.sleep(RESTART_AFTER)
            return "error", f"tracker process ended ({exc}; exit code {code}); starting it again", 0.0
        if kind == "samples":
            samples, busy = payload
            return kind, samples, busy
        return kind, payload, 0.0

    def _spawn(self):
        child = spawn("tracker.serve", env=ONE_BLAS_THREAD)
        self._child, self.pid = child, child.pid
        write_message(child.stdin, pickle.dumps((self.tracker, self.unit), protocol=pickle.HIGHEST_PROTOCOL))
        kind, payload = _read_reply(child.stdout)
        if kind != "ready":
            raise RuntimeError(payload)
        return child


def _exchange(child, depth, timestamp):
    """Send one frame (a header, then the array's bytes), wait for its reply."""
    import numpy as np      # here: scripts/bench_tracker.py reads ONE_BLAS_THREAD before numpy loads
    depth = np.asarray(depth)
    if depth.dtype.hasobject:
        raw, header = b"", (None, pickle.dumps(depth), float(timestamp))
    else:
        raw = np.ascontiguousarray(depth).tobytes()
        header = (depth.shape, depth.dtype.str, float(timestamp))
    blob = pickle.dumps(header, protocol=pickle.HIGHEST_PROTOCOL)
    child.stdin.write(SIZE.pack(len(blob)) + blob + SIZE.pack(len(raw)))
    child.stdin.write(raw)
    child.stdin.flush()
    return _read_reply(child.stdout)
