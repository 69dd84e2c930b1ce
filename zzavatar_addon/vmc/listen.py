"""A bound UDP socket read into template samples: the VMC source's loop, run in its thread or
in a child process of its own (vmc/serve.py).

Frames are handed over at most `max_rate` a second (None: every one): a frame completed before
the last one handed over is `1 / max_rate` s old replaces the one waiting (counted in
`coalesced`), so a flood reaches the UI thread as a steady stream of the newest motion."""

import socket
import sys
import time

from .nimate import NiMateParser
from .receiver import VmcParser

RECV_BYTES = 65536              # larger than any UDP datagram: nothing arrives cut
IDLE = 0.02                     # seconds of silence after which a pending frame is complete
# Linux counts the datagrams it dropped on a socket whose buffer was full (socket(7) SO_RXQ_OVFL)
SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40 if sys.platform.startswith("linux") else None)
COUNTED = ("packets", "accepted", "messages", "frames", "malformed", "ignored", "loaded", "tracking")
PARSERS = {"vmc": VmcParser, "nimate": NiMateParser}     # protocol -> its parser


class Listener:
    """Reads one datagram at a time from `sock` into (sample, blends, arrival) items."""

    def __init__(self, sock, clock=time.monotonic, user_id=0, max_rate=None, parser=None):
        self.sock = sock
        self.clock = clock
        self.user_id = user_id
        self.parser = parser if parser is not None else VmcParser()
        self.interval = 1.0 / max_rate if max_rate else 0.0
        self.untracked = 0          # frames received while the sender said it was not tracking
        self.sender = None          # (address, port) of the last datagram's sender
        self.system_dropped = 0     # datagrams the system dropped, its buffer full (where it says: Linux)
        self.coalesced = 0          # frames replaced by a newer one before they were handed over
        self._ready = []
        self._waiting = None
        self._due = 0.0
        self._heard = 0.0
        self._last_time = None
        self.overflow = False
        if SO_RXQ_OVFL is not None:
            try:
                sock.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)
                self.overflow = True
            except OSError:
                pass

    def receive(self):
        """Wait for one datagram (up to IDLE s, less while a frame waits its turn): the items due now."""
        wait = IDLE if self._waiting is None else min(IDLE, max(self._due - self.clock(), 1e-4))
        self.sock.settimeout(wait)
        try:
            if self.overflow:
                data, ancillary, _, sender = self.sock.recvmsg(RECV_BYTES, socket.CMSG_SPACE(4))
                for level, kind, value in ancillary:
                    if level == socket.SOL_SOCKET and kind == SO_RXQ_OVFL and len(value) >= 4:
                        self.system_dropped = int.from_bytes(value[:4], sys.byteorder)
            else:
                data, sender = self.sock.recvfrom(RECV_BYTES)
        except socket.timeout:
            if self.clock() - self._heard >= IDLE:
                frame = self.parser.flush()
                if frame is not None:
                    self._frame(frame)
        else:
            arrival = self._heard = self.clock()
            self.sender = sender[:2]
            for frame in self.parser.feed(data, arrival):
                self._frame(frame)
        if self._waiting is not None:
            now = self.clock()
            if now >= self._due:
                self._ready.append(self._waiting)
                self._waiting = None
                self._due = now + self.interval
        ready, self._ready = self._ready, []
        return ready

    def counts(self):
        """The parser's counts and ours, as plain values."""
        p = self.parser
        return {"parser": {name: getattr(p, name) for name in COUNTED + p.extra_counts}, "untracked": self.untracked,
                "sender": self.sender, "system_dropped": self.system_dropped, "coalesced": self.coalesced}

    def _frame(self, frame):
        if not self.parser.performing:
            self.untracked += 1
            return
        t = frame.arrival
        if self._last_time is not None and t <= self._last_time:
            t = self._last_time + 1e-6    # two frames in one datagram: times still increase
        sample = self.parser.sample(frame, t, self.user_id)
        if sample is None:
            self.parser.ignored += 1
            return
        self._last_time = t
        item = (sample, frame.blends, frame.arrival)
        if not self.interval:
            self._ready.append(item)
            return
        if self._waiting is not None:
            self.coalesced += 1
        self._waiting = item
