"""The Kinect process's main loop (started by kinect/process.py): it opens the device (through
the backend Blender's side names, the emulator's for one) and streams its frames and state to
Blender over stdout; "video" messages on stdin turn colour decoding on and off, and it ends
when its stdin closes."""

import pickle
import queue
import sys
import threading
import time

import numpy as np

from ..core.child import SIZE, lower_priority, receive, send
from ..core.errors import ZZError
from .source import KinectSource

STATE_EVERY = 0.1       # s: the device's state and counters are sent at most this often
# Below Blender's UI thread (measured: fewer ticks kept waiting for a core), and the USB
# transfers in flight cover 64 ms, far more than this process waits for one
NICE = 10


def main():
    inp, out = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr          # a stray print must not corrupt the frames
    cfg = receive(inp)
    lower_priority(NICE)
    source = _source(cfg)
    try:
        source.start()
    except Exception as exc:         # the user's message (no device, no permission...), told to Blender
        send(out, ("error", str(exc) if isinstance(exc, ZZError) else f"{type(exc).__name__}: {exc}"))
        return
    send(out, ("ready", {"serial": source.serial, "registration": source.registration,
                         "mm_table": source.mm_table}))
    stop = threading.Event()
    threading.Thread(target=_control, args=(inp, source, stop), daemon=True).start()
    told, told_at = None, 0.0
    try:
        while not stop.is_set():
            try:
                kind, data, ts, when = source.queue.get(timeout=STATE_EVERY)
            except queue.Empty:
                pass
            else:
                _send_frame(out, kind, data, ts, when)
            now = time.monotonic()
            if now - told_at >= STATE_EVERY:
                state = _state(source)
                if state != told:
                    send(out, ("state", state))
                    told = state
                told_at = now
    except (BrokenPipeError, ValueError):   # Blender went away
        pass
    finally:
        source.stop()


def _source(cfg):
    make = cfg["backend"]
    source = KinectSource(cfg["serial"], backend=None if make is None else make(), **cfg["options"])
    source.decode_video = cfg["decode_video"]
    return source


def _control(inp, source, stop):
    """Blender's messages; end of input: stop."""
    try:
        while True:
            kind, value = receive(inp)
            if kind == "video":
                source.decode_video = value
    except Exception:
        pass
    stop.set()


def _send_frame(out, kind, data, ts, when):
    head = pickle.dumps(("frame", kind, data.shape, data.dtype.str, ts, when), protocol=pickle.HIGHEST_PROTOCOL)
    out.write(SIZE.pack(len(head)) + head + SIZE.pack(data.nbytes))
    out.write(memoryview(np.ascontiguousarray(data)).cast("B"))
    out.flush()


def _state(source):
    received, lost = source.frames_received, source.frames_dropped
    return {"status": source.status, "last_error": source.last_error, "close_error": source.close_error,
            "reconnects": source.reconnects, "video_undecoded": source.video_undecoded,
            "received": received, "lost": lost,
            "tilt_state": source.tilt_state, "accel": source._accel}
