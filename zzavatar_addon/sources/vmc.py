"""A pose source listening for a VMC sender (Performer) on a UDP port: any VMC tracker drives the avatar.

The socket is bound here (so a port in use is a ZZError from start()) and read by default in a
child process (vmc/serve.py), which parses the datagrams and sends back finished samples: its
Python work then holds none of the interpreter lock Blender's UI thread needs. A light courier
thread here reads those batches into the bounded queue. Where no child can start (or it ends),
the courier reads the socket itself, and the status says why."""

import errno
import os
import queue
import socket
import threading
import time

from ..core import child as children
from ..core.errors import ZZError
from ..core.queues import drain, put_newest
from ..vmc.bones import BLEND_SHAPES, TAKE_LAYOUT
from ..vmc.nimate import DEFAULT_PORT as NIMATE_PORT
from ..vmc.listen import PARSERS, Listener
from .base import PoseSource

DEFAULT_HOST = "127.0.0.1"      # this machine only, unless the user enters another address
DEFAULT_PORT = 39539            # the protocol's Marionette (receiver) port
SCHEMES = {"vmc": DEFAULT_PORT, "nimate": NIMATE_PORT}     # vmc://HOST:PORT, nimate://HOST:PORT
# The socket's receive buffer: a burst of some 40 frames; no larger, so that under a flood the
# system drops (and counts) datagrams rather than queueing seconds of stale motion.
RECV_BUFFER = 1 << 18
MAX_RATE = 120                  # frames a second handed to Blender at most (senders send 30-60)
CHILD_ERRORS = (OSError, EOFError, ValueError, RuntimeError)


def parse_address(text, default_port=None):
    """(host, port) of 'HOST:PORT', 'vmc://HOST:PORT', 'nimate://HOST:PORT', ':PORT' or 'HOST'
    (ZZError when malformed); the port defaults to the scheme's (VMC's without one)."""
    raw = str(text).strip()
    protocol = address_protocol(raw)
    rest = raw[len(protocol) + 3:] if protocol else raw
    default_port = default_port or SCHEMES.get(protocol, DEFAULT_PORT)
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


def address_protocol(text):
    """'vmc' or 'nimate' for vmc://... or nimate://..., else ''."""
    scheme, sep, _ = str(text).partition("://")
    return scheme.lower() if sep and scheme.lower() in SCHEMES else ""


def is_vmc_address(text):
    """Whether a source names a network address (vmc://HOST:PORT, nimate://HOST:PORT) rather than a file."""
    return bool(address_protocol(text))


class VmcSource(PoseSource):
    """Receives VMC bones (in a child process, or a thread) and hands template samples (camera
    space) to refresh().

    host and port: where to listen (127.0.0.1: only this machine can send). The queue keeps
    the newest `queue_size` samples; at most `max_rate` frames a second are handed over (None:
    all), newer ones replacing one not yet handed over. Malformed datagrams are dropped and
    counted in `parser.malformed`. A sender silent for `stale_after` seconds, or whose
    /VMC/Ext/OK says it is not tracking, leaves the user not tracked until it sends again.
    receive_in: "process" (the default) or "thread"; `in_process` says why a process could not
    be used ("" while one is). protocol: "vmc", or "nimate" for NI mate's skeleton (vmc/nimate.py)."""

    def __init__(self, host=DEFAULT_HOST, port=DEFAULT_PORT, clock=time.monotonic, stale_after=0.5,
                 queue_size=8, user_id=0, max_rate=MAX_RATE, receive_in="process", protocol="vmc"):
        super().__init__(clock, stale_after)
        if receive_in not in ("process", "thread"):
            raise ZZError(f"receive_in must be 'process' or 'thread', not '{receive_in}'")
        if protocol not in PARSERS:
            raise ZZError(f"the protocol must be one of {', '.join(PARSERS)}, not '{protocol}'")
        self.protocol = self.kind = protocol
        self.take_layout = TAKE_LAYOUT if protocol == "vmc" else {}
        self.host = host
        self.port = int(port)
        self.user_id = user_id
        self.max_rate = max_rate
        self.receive_in = receive_in
        self.in_process = ""
        self.queue = queue.Queue(maxsize=queue_size)
        self.parser = PARSERS[protocol]()   # in a child process: its counts, as the child last told them
        self.untracked = 0          # frames received while the sender said it was not tracking
        self.sender = None          # (address, port) of the last datagram's sender
        self.system_dropped = 0     # datagrams the system dropped, its buffer full (where it says: Linux)
        self.coalesced = 0          # frames replaced by a newer one before they were handed over
        self.error = None
        self.recording = None       # a live source: nothing to play to the end
        self.pid = None
        self._sock = None
        self._child = None
        self._thread = None
        self._stop = threading.Event()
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
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECV_BUFFER)   # bursts while the reader waits
            sock.bind((self.host, self.port))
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
        self.system_dropped = self.coalesced = self.untracked = 0
        self.parser = PARSERS[self.protocol]()
        self._stop.clear()
        self.in_process = self._spawn() if self.receive_in == "process" else "receiving in a thread as asked"
        self.running = True
        self.status = f"listening on {self.address}"
        target = self._courier if self._child is not None else self._listen
        self._thread = threading.Thread(target=target, name="zzavatar-vmc", daemon=True)
        self._thread.start()

    def _spawn(self):
        """Start the child reading the socket: '' or why it could not be."""
        if self.clock is not time.monotonic:
            return "receiving in a thread: the source runs on a clock of its own"
        windows = os.name == "nt"
        try:
            child = children.spawn("vmc.serve", pass_fds=() if windows else (self._sock.fileno(),))
        except OSError as exc:
            return f"the receiver process could not start ({exc}): receiving in a thread"
        cfg = {"user_id": self.user_id, "max_rate": self.max_rate, "protocol": self.protocol}
        try:
            if windows:
                cfg["share"] = self._sock.share(child.pid)
            else:
                cfg["fd"] = self._sock.fileno()
            children.send(child.stdin, cfg)
        except OSError as exc:
            children.finish(child)
            return f"the receiver process could not start ({exc}): receiving in a thread"
        self._child, self.pid = child, child.pid
        return ""

    def stop(self):
        """Stop listening: the child ended, the thread joined and the socket closed, always."""
        self._stop.set()
        child = self._child
        if child is not None:
            children.close(child.stdin)           # the child ends when its input closes
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout=5.0)
        if child is not None:
            children.finish(child)
        self._child = None
        sock, self._sock = self._sock, None
        if sock is not None:
            sock.close()
        self.running = False
        if not self.status.startswith("error"):
            self.status = "stopped"
        drain(self.queue)

    def _courier(self):
        """Read the child's batches into the queue; if the child ends, read the socket here."""
        children.lower_priority(children.COURIER_NICE, thread=True)
        child = self._child
        try:
            kind, payload = children.receive(child.stdout)
            if kind != "ready":
                raise RuntimeError(payload)
            while True:
                kind, *payload = children.receive(child.stdout)
                if kind == "error":
                    raise RuntimeError(payload[0])
                items, counts = payload
                self._take_counts(counts)
                for item in items:
                    self._hand_over(item)
        except CHILD_ERRORS as exc:
            if self._stop.is_set():
                return
            code = children.end(child)
            self.in_process = (f"the receiver process ended ({exc}; exit code {code}): "
                               f"receiving in a thread")
        self._listen()

    def _take_counts(self, counts):
        for name, value in counts["parser"].items():
            setattr(self.parser, name, value)
        coalesced = counts["coalesced"]
        self.stats.dropped += coalesced - self.coalesced
        self.coalesced = coalesced
        self.untracked, self.sender = counts["untracked"], counts["sender"]
        self.system_dropped = counts["system_dropped"]

    def _listen(self):
        """Read the socket in this thread (receive_in='thread', or no child process)."""
        listener = Listener(self._sock, self.clock, self.user_id, self.max_rate, self.parser)
        listener.untracked, listener.coalesced = self.untracked, self.coalesced
        try:
            while not self._stop.is_set():
                items = listener.receive()
                self._take_counts({"parser": {}, "untracked": listener.untracked, "sender": listener.sender,
                                   "system_dropped": listener.system_dropped, "coalesced": listener.coalesced})
                for item in items:
                    self._hand_over(item)
        except Exception as exc:      # reported through status, never lost in the thread
            if not self._stop.is_set():
                self.error = exc
                self.status = f"error: {exc}"

    def _hand_over(self, item):
        self.stats.dropped += put_newest(self.queue, item)
        self.stats.received += 1        # after the put: a sample counted is in the queue

    def _pull(self):
        items = drain(self.queue)
        if not self.running:
            return []
        if items:
            self.blends = {BLEND_SHAPES[i]: v for i, v in items[-1][1].items()}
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
        where = f" ({self.in_process})" if self.in_process and self.receive_in == "process" else ""
        units = getattr(p, "describe_units", lambda: "")()
        return (f"listening on {self.address}, {who}: {p.packets} packets, {p.frames} frames, "
                f"malformed dropped: {bad}{flood}{state}{where}{', ' + units if units else ''}")

    def is_tracking(self, user_id=None):
        return self.parser.performing and super().is_tracking(user_id)
