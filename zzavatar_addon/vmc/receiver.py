"""VMC datagrams to frames: OSC parsed by python-osc, messages checked, frames assembled, bad input counted.

A frame ends at ``/VMC/Ext/T`` or ``/VMC/Ext/OK`` (the reference sender sends them after
the bones), when a bone already in the frame comes again, at the next ``/VMC/Ext/Root/Pos``
(sent first), or when the sender pauses (`flush`). A malformed datagram (over `max_packet` bytes, not OSC, bundles nested deeper
than `max_depth`, a known address with missing, mistyped or non-finite arguments) is
dropped whole and counted once by reason; unknown addresses, bone and blend-shape names
are ignored (counted) and allocate nothing.
"""

import math

from pythonosc.osc_bundle import OscBundle
from pythonosc.osc_message import OscMessage

from .bones import BLEND_LOOKUP, BONE_LOOKUP
from .frames import VmcFrame, to_sample

MAX_PACKET = 16384      # bytes; the protocol's bundles stay under 1500
MAX_DEPTH = 3           # bundles within bundles (the protocol sends one level)


class Malformed(Exception):
    """A datagram to drop; the message is the reason it is counted under."""


def _floats(params, start, count):
    values = params[start:start + count]
    if len(values) < count or any(type(v) is not float for v in values):
        raise Malformed("wrong arguments")
    if not all(map(math.isfinite, values)):
        raise Malformed("non-finite value")
    return values


class VmcParser:
    """Feeds datagrams, returns completed VmcFrames; counts what it drops and ignores."""

    slashless = False       # whether addresses without the leading '/' are messages (NI mate sends them)
    extra_counts = ()       # attributes told with the counts besides vmc.listen.COUNTED

    def __init__(self, max_packet=MAX_PACKET, max_depth=MAX_DEPTH):
        self.max_packet = max_packet
        self.max_depth = max_depth
        self.packets = 0
        self.accepted = 0        # datagrams read (every packet is accepted or dropped as malformed)
        self.messages = 0
        self.frames = 0
        self.malformed = {}      # reason -> datagrams dropped
        self.ignored = 0         # messages with an unknown address, bone or blend-shape name
        self.loaded = None       # /VMC/Ext/OK's model loaded (None: never said)
        self.tracking = None     # its tracking status (None: never said)
        self.blends = {}         # the last applied blend-shape values {index: value}
        self._pending_blends = {}
        self._frame = None

    @property
    def dropped(self):
        """Malformed datagrams dropped, all reasons."""
        return sum(self.malformed.values())

    @property
    def performing(self):
        """False when the sender said its model is not loaded or it is not tracking."""
        return self.loaded is not False and self.tracking is not False

    def feed(self, data, arrival):
        """One datagram received at clock time `arrival`: the frames it completes."""
        self.packets += 1
        try:
            if len(data) > self.max_packet:
                raise Malformed("oversized")
            messages = self._messages(data)
            actions = [self._check(m) for m in messages]
        except Malformed as exc:
            self._count(str(exc))
            return []
        except RecursionError:
            self._count("nested too deep")
            return []
        except Exception:     # python-osc's ParseError and whatever else bad bytes provoke
            self._count("not OSC")
            return []
        self.accepted += 1
        self.messages += len(actions)
        done = []
        for act in actions:
            if act is not None:
                frame = act(arrival)
                if frame is not None:
                    done.append(frame)
        return done

    def sample(self, frame, timestamp, user_id=0):
        """A completed frame as a template sample (None: nothing to stand on)."""
        return to_sample(frame, timestamp, user_id)

    def flush(self):
        """The pending frame (the sender paused), or None."""
        frame, self._frame = self._frame, None
        if frame is not None and frame.sent.any():
            return self._finish(frame)
        return None

    def _count(self, reason):
        self.malformed[reason] = self.malformed.get(reason, 0) + 1

    def _messages(self, data):
        if OscBundle.dgram_is_bundle(data):
            self._check_elements(data, 1)
            out = []
            self._walk(OscBundle(data), 1, out)
            return out
        if OscMessage.dgram_is_message(data) or (self.slashless and data[:1].isalpha()):
            return [OscMessage(data)]       # (python-osc's bundles take '/' addresses only)
        raise Malformed("not OSC")

    def _check_elements(self, data, depth):
        """Bundle elements: sizes within the datagram, messages or bundles, nesting within
        max_depth (python-osc takes a size running past the end as 'the rest', logs a warning
        for other content, and nests by recursion)."""
        if depth > self.max_depth:
            raise Malformed("nested too deep")
        pos, end = 16, len(data)
        while pos < end:
            if pos + 4 > end:
                raise Malformed("bad element size")
            size = int.from_bytes(data[pos:pos + 4], "big", signed=True)
            pos += 4
            if size <= 0 or size % 4 or pos + size > end:
                raise Malformed("bad element size")
            if data.startswith(b"#bundle\0", pos):
                self._check_elements(data[pos:pos + size], depth + 1)
            elif data[pos:pos + 1] != b"/":
                raise Malformed("not OSC")      # (python-osc would log a warning and skip it)
            pos += size

    def _walk(self, bundle, depth, out):
        if depth > self.max_depth:
            raise Malformed("nested too deep")
        for item in bundle:
            if type(item) is OscMessage:
                out.append(item)
            else:
                self._walk(item, depth + 1, out)

    def _check(self, message):
        """A checked message as a closure applying it (None: ignored); Malformed if it is bad."""
        address = message.address
        params = message.params
        if address == "/VMC/Ext/Bone/Pos":
            if not params or type(params[0]) is not str:
                raise Malformed("wrong arguments")
            values = _floats(params, 1, 7)
            index = BONE_LOOKUP.get(params[0].lower())
            if index is None:
                self.ignored += 1
                return None
            return lambda arrival: self._bone(index, values, arrival)
        if address == "/VMC/Ext/Root/Pos":
            if not params or type(params[0]) is not str:
                raise Malformed("wrong arguments")
            values = _floats(params, 1, 7)
            return lambda arrival: self._root(values, arrival)
        if address == "/VMC/Ext/Blend/Val":
            if len(params) < 2 or type(params[0]) is not str:
                raise Malformed("wrong arguments")
            value = _floats(params, 1, 1)[0]
            index = BLEND_LOOKUP.get(params[0].lower())
            if index is None:
                self.ignored += 1
                return None
            return lambda arrival: self._pending_blends.__setitem__(index, value)
        if address == "/VMC/Ext/Blend/Apply":
            return self._apply_blends
        if address == "/VMC/Ext/OK":
            ints = params[:4]
            if not ints or any(type(v) is not int for v in ints):
                raise Malformed("wrong arguments")
            return lambda arrival: self._ok(ints, arrival)
        if address == "/VMC/Ext/T":
            if not params or type(params[0]) not in (float, int) or not math.isfinite(params[0]):
                raise Malformed("wrong arguments")
            return lambda arrival: self._time(float(params[0]), arrival)
        self.ignored += 1
        return None

    def _current(self, arrival):
        if self._frame is None:
            self._frame = self.new_frame(arrival)
        self._frame.arrival = arrival
        return self._frame

    new_frame = VmcFrame

    def _bone(self, index, values, arrival):
        done = None
        if self._frame is not None and self._frame.sent[index]:
            done = self.flush()
        frame = self._current(arrival)
        frame.bones[index] = values
        frame.sent[index] = True
        return done

    def _root(self, values, arrival):
        done = None     # a sender sends the root first: anything pending belongs to the frame before
        if self._frame is not None and (self._frame.root is not None or self._frame.sent.any()):
            done = self.flush()
        self._current(arrival).root = values
        return done

    def _apply_blends(self, arrival):
        self.blends = self._pending_blends
        self._pending_blends = {}
        if self._frame is not None:
            self._frame.blends = self.blends

    def _ok(self, ints, arrival):
        self.loaded = ints[0] == 1
        if len(ints) >= 4:
            self.tracking = ints[3] == 1
        return self.flush()

    def _time(self, value, arrival):
        if self._frame is not None:
            self._frame.sender_time = value
        return self.flush()

    def _finish(self, frame):
        self.frames += 1
        if not frame.blends:
            frame.blends = self.blends
        return frame
