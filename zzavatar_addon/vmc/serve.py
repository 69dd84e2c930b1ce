"""The VMC receiver's child process (started by sources/vmc.py through core/child.py): it reads
the socket Blender bound and sends back batches of finished samples with the counts; it ends
when its stdin closes."""

import socket
import sys
import threading
import time

from ..core.child import lower_priority, receive, send
from .listen import PARSERS, Listener

COUNTS_EVERY = 0.01     # s: counts alone (no frame) are sent at most this often
NICE = 10               # under a flood this process would take a whole core: Blender's UI goes first


def main():
    inp, out = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr          # a stray print must not corrupt the replies
    cfg = receive(inp)
    lower_priority(NICE)
    sock = socket.fromshare(cfg["share"]) if "share" in cfg else socket.socket(fileno=cfg["fd"])
    listener = Listener(sock, time.monotonic, cfg["user_id"], cfg["max_rate"], PARSERS[cfg["protocol"]]())
    stop = threading.Event()
    threading.Thread(target=lambda: (inp.read(), stop.set()), daemon=True).start()   # EOF: Blender stopped
    send(out, ("ready", listener.overflow))
    told, told_at = None, 0.0
    try:
        while not stop.is_set():
            items = listener.receive()
            counts = listener.counts()
            now = time.monotonic()
            if items or (counts != told and now - told_at >= COUNTS_EVERY):
                send(out, ("batch", items, counts))
                told, told_at = counts, now
    except BrokenPipeError:
        return
    except Exception as exc:         # told to Blender, which reports it in the status line
        try:
            send(out, ("error", f"{type(exc).__name__}: {exc}"))
        except OSError:
            pass
    finally:
        sock.close()
