"""A pose source listening for a VMC sender (Performer) on a UDP port: any VMC tracker drives the avatar."""

import errno
import queue
import socket
import sys
import threading
import time

from ..core.errors import ZZError
from ..core.queues import drain, put_newest
from ..vmc.frames import to_sample
from ..vmc.receiver import VmcParser
from .base import PoseSource

DEFAULT_HOST = "127.0.0.1"      # this machine only, unless the user enters another address
DEFAULT_PORT = 39539            # the protocol's Marionette (receiver) port
RECV_BYTES = 65536              # larger than any UDP datagram: nothing arrives cut
# The socket's receive buffer: a burst of some 40 frames; no larger, so that under a flood the
# system drops (and counts) datagrams rather than queueing seconds of stale motion.
RECV_BUFFER = 1 << 18
IDLE = 0.02                     # seconds of silence after which a pending frame is complete
# Linux counts the datagrams it dropped on a socket whose buffer was full (socket(7) SO_RXQ_OVFL)
SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40 if sys.platform.startswith("linux") else None)


def parse_address(text, default_port=DEFAULT_PORT):
    """(host, port) of 'HOST:PORT', 'vmc://HOST:PORT', ':PORT' or 'HOST' (ZZError when malformed)."""
    raw = str(text).strip()
    rest = raw[len("vmc://"):] if raw.lower().startswith("vmc://") else raw
    rest = rest.rstrip("/")
    host, sep, port = rest.rpartition(":") if rest.count(":") == 1 or rest.startswith("[") else ("", "", "")
    if not sep:
        host, port = rest, str(default_port)
    host = host.strip("[]") or DEFAULT_HOST
    try:
        number = int(port)
    except ValueError:
        raise ZZError(f"'{raw}': the port must be a number from 1 to 65535") from None
    if not 0 < number < 65536:
        raise ZZError(f"'{raw}': the port must be a number from 1 to 65535, not {number}")
    return host, number


def is_vmc_address(text):
    """Whether a source names a VMC address (vmc://HOST:PORT) rather than a file."""
    return str(text).lower().startswith("vmc://")


class VmcSource(PoseSource):
    """Receives VMC bones in a thread and hands template samples (camera space) to refresh().

    host and port: where to listen (127.0.0.1: only this machine can send). The queue keeps
    the newest `queue_size` samples; malformed datagrams are dropped and counted in
    `parser.malformed`. A sender silent for `stale_after` seconds, or whose /VMC/Ext/OK
    says it is not tracking, leaves the user not tracked until it sends again."""

    kind = "vmc"

    def __init__(self, host=DEFAULT_HOST, port=DEFAULT_PORT, clock=time.monotonic, stale_after=0.5,
                 queue_size=8, user_id=0):
        super().__init__(clock, stale_after)
        self.host = host
        self.port = int(port)
        self.user_id = user_id
        self.queue = queue.Queue(maxsize=queue_size)
        self.parser = VmcParser()
        self.untracked = 0          # frames received while the sender said it was not tracking
        self.sender = None          # (address, port) of the last datagram's sender
        self.system_dropped = 0     # datagrams the system dropped, its buffer full (where it says: Linux)
        self.error = None
        self.recording = None       # a live source: nothing to play to the end
        self._sock = None
        self._thread = None
        self._stop = threading.Event()
        self._last_time = None
        self.blends = {}            # the blend-shape values {index in vmc.bones.BLEND_SHAPES: value} of the last sample
        self.packet_arrival = None  # clock time the datagram completing the last sample arrived

    @property
    def finished(self):
        return False

    @property
    def address(self):
        return f"{self.host}:{self.port}"

    def available(self):
        return True

    def start(self):
        """Bind the port (ZZError naming it when taken or not on this machine) and listen."""
        if self.running:
            return
        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_DGRAM)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECV_BUFFER)   # bursts while the thread waits
            sock.bind((self.host, self.port))
            sock.settimeout(IDLE)
        except OSError as exc:
            sock.close()
            if exc.errno == errno.EADDRINUSE:
                raise ZZError(f"UDP port {self.port} on {self.host} is already in use (is another "
                              f"VMC receiver running?); choose another port here and in the sender") from None
            if exc.errno == errno.EADDRNOTAVAIL:
                raise ZZError(f"cannot listen on {self.host}:{self.port}: {self.host} is not an "
                              f"address of this machine") from None
            raise ZZError(f"cannot listen on UDP {self.host}:{self.port}: {exc.strerror or exc}") from None
        except BaseException:
            sock.close()
            raise
        self._sock = sock
        self.port = sock.getsockname()[1]     # the port bound (0 asks for any free one)
        self._overflow = False
        if SO_RXQ_OVFL is not None:
            try:
                sock.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)
                self._overflow = True
            except OSError:
                pass
        self.system_dropped = 0
        self.parser = VmcParser()
        self._stop.clear()
        self.running = True
        self.status = f"listening on {self.address}"
        self._thread = threading.Thread(target=self._run, name="zzavatar-vmc", daemon=True)
        self._thread.start()

    def stop(self):
        """Stop listening: the thread is joined and the socket closed, always."""
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout=5.0)
        sock, self._sock = self._sock, None
        if sock is not None:
            sock.close()
        self.running = False
        if not self.status.startswith("error"):
            self.status = "stopped"
        drain(self.queue)

    def _run(self):
        sock = self._sock
        try:
            while not self._stop.is_set():
                try:
                    if self._overflow:
                        data, ancillary, _, sender = sock.recvmsg(RECV_BYTES, socket.CMSG_SPACE(4))
                        for level, kind, value in ancillary:
                            if level == socket.SOL_SOCKET and kind == SO_RXQ_OVFL and len(value) >= 4:
                                self.system_dropped = int.from_bytes(value[:4], sys.byteorder)
                    else:
                        data, sender = sock.recvfrom(RECV_BYTES)
                except socket.timeout:
                    frame = self.parser.flush()
                    if frame is not None:
                        self._hand_over(frame)
                    continue
                arrival = self.clock()
                self.sender = sender[:2]
                for frame in self.parser.feed(data, arrival):
                    self._hand_over(frame)
        except Exception as exc:      # reported through status, never lost in the thread
            if not self._stop.is_set():
                self.error = exc
                self.status = f"error: {exc}"
        finally:
            sock.close()

    def _hand_over(self, frame):
        if not self.parser.performing:
            self.untracked += 1
            return
        t = frame.arrival
        if self._last_time is not None and t <= self._last_time:
            t = self._last_time + 1e-6    # two frames in one datagram: times still increase
        sample = to_sample(frame, t, self.user_id)
        if sample is None:
            self.parser.ignored += 1
            return
        self._last_time = t
        dropped = put_newest(self.queue, (sample, frame.blends, frame.arrival))
        self.stats.dropped += dropped
        self.stats.received += 1        # after the put: a sample counted is in the queue

    def _pull(self):
        items = drain(self.queue)
        if not self.running:
            return []
        if items:
            self.blends = items[-1][1]
            self.packet_arrival = items[-1][2]
        if not self.status.startswith("error"):
            self.status = self.describe()
        return [s for s, _, _ in items]

    def describe(self):
        """One line: where it listens, from whom, and what it received and dropped."""
        p = self.parser
        who = f"from {self.sender[0]}:{self.sender[1]}" if self.sender else "no sender yet"
        bad = ", ".join(f"{n} {r}" for r, n in sorted(p.malformed.items())) or "none"
        state = "" if p.performing else ", sender not tracking"
        flood = f", {self.system_dropped} dropped by the system (too many)" if self.system_dropped else ""
        return (f"listening on {self.address}, {who}: {p.packets} packets, {p.frames} frames, "
                f"malformed dropped: {bad}{flood}{state}")

    def is_tracking(self, user_id=None):
        return self.parser.performing and super().is_tracking(user_id)
