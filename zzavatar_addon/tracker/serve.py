"""The tracker process's main loop (started by tracker/process.py): frames in on stdin,
skeletons out on stdout, each frame's errors sent back rather than ending the process."""

import pickle
import sys
import time

import numpy as np

from ..core.child import lower_priority, read_message, write_message
from .worker import track_one

# The tracker takes a whole core: at a lower priority the UI thread, waking every 1/60 s,
# gets a core at once (nice 10 still left it waiting up to 3 ms for one, measured)
NICE = 19


def main():
    inp, out = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr          # a stray print must not corrupt the replies
    tracker, unit = pickle.loads(read_message(inp))
    lower_priority(NICE)
    _reply(out, "ready", None)
    while True:
        try:
            shape, dtype, timestamp = pickle.loads(read_message(inp))
            raw = read_message(inp)
        except EOFError:
            return
        start = time.perf_counter()
        try:
            depth = pickle.loads(dtype) if shape is None else np.frombuffer(raw, dtype).reshape(shape)
        except (ValueError, TypeError, pickle.UnpicklingError) as exc:
            _reply(out, "error", f"a depth frame arrived damaged: {exc}")
            continue
        kind, payload = track_one(tracker, unit, depth, timestamp)
        _reply(out, kind, payload if kind == "error" else (payload, time.perf_counter() - start))


def _reply(out, kind, payload):
    write_message(out, pickle.dumps((kind, payload), protocol=pickle.HIGHEST_PROTOCOL))
