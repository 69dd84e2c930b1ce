"""20,000 random and mutated datagrams sent to the VMC source between the frames of a real motion:
nothing raises, every datagram is counted (read or dropped), the motion still comes through."""

import struct
import time

import numpy as np
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.udp_client import UDPClient

from zzavatar_addon.core.skeleton import INDEX
from zzavatar_addon.sources.vmc import VmcSource

from ..conftest import shared_file
from .vmc_stream import BvhStream, datagrams

GARBAGE = 20000
EVERY = 100          # garbage datagrams between two frames of the motion


def _message(address, *args):
    b = OscMessageBuilder(address=address)
    for a in args:
        b.add_arg(a)
    return b.build().dgram


def _nested(depth, inner):
    for _ in range(depth):
        inner = b"#bundle\0" + struct.pack(">Q", 1) + struct.pack(">i", len(inner)) + inner
    return inner


class Garbage:
    """Datagrams of one kind each; `bad` kinds are malformed by construction, the others may parse."""

    def __init__(self, valid, rng):
        self.valid = valid
        self.rng = rng
        self.bad = {"wrong tags", "non-finite", "huge size", "deep", "unterminated", "oversized"}

    def make(self, kind):
        r, v = self.rng, self.valid[self.rng.integers(len(self.valid))]
        if kind == "random":
            return r.bytes(int(r.integers(1, 300)))
        if kind == "truncated":
            return v[:int(r.integers(1, len(v)))]
        if kind == "bit flips":
            b = bytearray(v)
            for _ in range(int(r.integers(1, 9))):
                i = int(r.integers(len(b)))
                b[i] ^= 1 << int(r.integers(8))
            return bytes(b)
        if kind == "wrong tags":
            args = [["Hips", 1, 2, 3, 4, 5, 6, 7], ["Hips", "x", 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
                    [3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], ["Hips", 0.0, 0.0, True, 0.0, 0.0, 0.0, 1.0]]
            return _message("/VMC/Ext/Bone/Pos", *args[int(r.integers(len(args)))])
        if kind == "non-finite":
            values = [0.0] * 6 + [1.0]
            values[int(r.integers(7))] = [float("nan"), float("inf"), -float("inf")][int(r.integers(3))]
            return _message("/VMC/Ext/Bone/Pos", "LeftHand", *values)
        if kind == "huge size":
            inner = _message("/VMC/Ext/T", 1.0)
            size = [0x7FFFFFF0, -8, len(inner) + 64, 3][int(r.integers(4))]
            return b"#bundle\0" + struct.pack(">Q", 1) + struct.pack(">i", size) + inner
        if kind == "deep":
            return _nested(int(r.integers(4, 80)), _message("/VMC/Ext/T", 1.0))
        if kind == "unterminated":
            return b"/VMC/Ext/Bone/Pos/" + b"x" * int(r.integers(0, 40)) * 1 + b"\x01"[: int(r.integers(2))]
        if kind == "oversized":
            return _nested(1, _message("/VMC/Ext/Blend/Val", "A" * 17000, 0.5))
        raise ValueError(kind)


KINDS = ("random", "truncated", "bit flips", "wrong tags", "non-finite", "huge size", "deep",
         "unterminated", "oversized")


def _settle(source, count, timeout=20.0):
    """Wait until the source has read `count` datagrams (none may be lost on the way)."""
    end = time.monotonic() + timeout
    while source.parser.packets < count:
        assert time.monotonic() < end, f"read {source.parser.packets} of {count} datagrams"
        time.sleep(0.002)


def test_fuzz_20000_datagrams_between_the_frames_of_a_real_motion():
    frames = GARBAGE // EVERY
    stream = BvhStream(shared_file("bvh", "cmu_12_01_walk.bvh"), slice(0, frames))
    valid = [d.dgram for f in range(frames) for d in datagrams(stream.messages[f])]
    bundles = [d for d in valid if d.startswith(b"#bundle")]
    rng = np.random.default_rng(14)
    garbage = Garbage(valid + bundles, rng)
    sent = bad = 0
    got = []
    with VmcSource(port=0, queue_size=4 * frames, max_rate=None) as source:
        client = UDPClient("127.0.0.1", source.port)
        sock = client._sock
        try:
            for f in range(frames):
                in_flight = 0
                for _ in range(EVERY):
                    kind = KINDS[int(rng.integers(len(KINDS)))]
                    data = garbage.make(kind)
                    sock.sendto(data, ("127.0.0.1", source.port))
                    sent += 1
                    bad += kind in garbage.bad
                    in_flight += len(data) + 512
                    if in_flight > 48000:          # well within any socket buffer
                        _settle(source, sent)
                        in_flight = 0
                for content in datagrams(stream.messages[f]):
                    client.send(content)
                    sent += 1
                _settle(source, sent)
                got += source.refresh()
        finally:
            client.close()
        time.sleep(0.1)
        got += source.refresh()
        parser = source.parser
        assert source.error is None and source._thread.is_alive()
        assert parser.packets == sent == GARBAGE + len(valid)
        assert parser.accepted + parser.dropped == sent
        assert parser.dropped >= bad
        assert {"not OSC", "wrong arguments", "non-finite value", "bad element size", "nested too deep",
                "oversized"} <= set(parser.malformed)
    # every frame of the motion came through, whole
    waist = np.array([s.positions[INDEX["WAIST"]] for s in got])
    elbow = np.array([s.positions[INDEX["ELBOW_LEFT"]] for s in got])
    for f in range(frames):
        near = (np.abs(waist - stream.expected[f, INDEX["WAIST"]]).max(axis=1) < 1e-5) & \
               (np.abs(elbow - stream.expected[f, INDEX["ELBOW_LEFT"]]).max(axis=1) < 1e-5)
        assert near.any(), f"frame {f} of the motion was not delivered"
