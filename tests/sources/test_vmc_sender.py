"""Our VMC sender: packets checked field by field against the specification's layouts by python-osc's
own parser; a real CMU motion sent by it and received by our receiver; `vmc send` on the command line."""

import io
import threading

import numpy as np
from pythonosc.osc_packet import OscPacket
from pythonosc.parsing import osc_types

from zzavatar_addon.__main__ import main
from zzavatar_addon.core.skeleton import INDEX, template
from zzavatar_addon.motion.pipeline import MotionPipeline
from zzavatar_addon.session.live import DrivenAvatar, LiveSession
from zzavatar_addon.sources.bvh import BvhSource
from zzavatar_addon.sources.vmc import VmcSource
from zzavatar_addon.vmc.bones import HUMAN_BODY_BONES
from zzavatar_addon.vmc.sender import SENT_BONES, SenderThread, VmcFrameBuilder, VmcSender, packets

from ..conftest import shared_file
from .test_vmc_source import _bone_angles, _until
from .vmc_stream import wait_for

# The specification's layouts: address -> type tags (Root/Pos may add s.xyz o.xyz, OK 2 or 3 ints)
LAYOUTS = {"/VMC/Ext/Root/Pos": (",sfffffff", ",sfffffffffffff"), "/VMC/Ext/Bone/Pos": (",sfffffff",),
           "/VMC/Ext/OK": (",i", ",iii", ",iiii"), "/VMC/Ext/T": (",f",)}


def _samples(name, step=4):
    source = BvhSource(shared_file("bvh", name), speed=None, threaded=False, batch=10 ** 6)
    source.start()
    samples = source.refresh()[::step]
    source.stop()
    return samples


def _type_tag(dgram):
    _, index = osc_types.get_string(dgram, 0)
    return osc_types.get_string(dgram, index)[0]


def test_packets_follow_the_specification():
    builder = VmcFrameBuilder()
    for sample in _samples("cmu_12_01_walk.bvh", 50):
        seen = []
        for dgram in packets(builder.messages(sample, tracking=True, time=1.5)):
            assert len(dgram) <= 1500
            parsed = OscPacket(dgram).messages          # python-osc's parser, not ours
            if dgram.startswith(b"#bundle"):
                inner = []
                pos = 16
                while pos < len(dgram):
                    size = int.from_bytes(dgram[pos:pos + 4], "big")
                    inner.append(dgram[pos + 4:pos + 4 + size])
                    pos += 4 + size
            else:
                inner = [dgram]
            assert len(inner) == len(parsed)
            for raw, timed in zip(inner, parsed):
                m = timed.message
                assert _type_tag(raw) in LAYOUTS[m.address], (m.address, _type_tag(raw))
                seen.append((m.address, m.params))
        addresses = [a for a, _ in seen]
        assert addresses[0] == "/VMC/Ext/Root/Pos" and addresses[-2:] == ["/VMC/Ext/OK", "/VMC/Ext/T"]
        assert seen[0][1][0] == "root"
        bones = [p[0] for a, p in seen if a == "/VMC/Ext/Bone/Pos"]
        assert bones == list(SENT_BONES) and set(bones) <= set(HUMAN_BODY_BONES)
        for a, p in seen:
            if a == "/VMC/Ext/Bone/Pos":
                q = np.array(p[4:8])
                assert abs(np.linalg.norm(q) - 1) < 1e-5 and np.isfinite(p[1:4]).all()
        assert seen[-2][1] == [1, 3, 0, 1] and seen[-1][1] == [1.5]


def test_our_sender_to_our_receiver_reproduces_the_motion():
    samples = _samples("cmu_12_01_walk.bvh")
    with VmcSource(port=0, queue_size=len(samples) + 8, max_rate=None) as receiver:
        sender = VmcSender("127.0.0.1", receiver.port)
        try:
            for i, s in enumerate(samples):
                sender.send(s)
                if i % 8 == 7:
                    _until(lambda: receiver.parser.frames >= i + 1)
        finally:
            sender.close()
        got = wait_for(receiver, len(samples))
    assert len(got) == len(samples)
    sent = np.array([s.positions for s in samples])
    angles = _bone_angles(np.array([s.positions for s in got]), sent)
    assert np.median(angles) < 0.5 and np.percentile(angles, 99) < 2.0, (np.median(angles), np.percentile(angles, 99))
    # root motion: the template's root joint (the spine, whose displacement the solver keeps)
    # moves as the performer's did from where it started; the bones have the template's lengths
    waist = INDEX["ROOT"]
    moved = np.array([s.positions[waist] for s in got]) - got[0].positions[waist]
    np.testing.assert_allclose(moved, sent[:, waist] - sent[0, waist], atol=1e-4)
    assert np.linalg.norm(moved[-1]) > 1.0


def test_live_session_sends_each_ticks_newest_sample_in_a_thread():
    every = _samples("cmu_12_01_walk.bvh", 1)[:60]
    with VmcSource(port=0, queue_size=64, max_rate=None) as receiver:
        source = BvhSource(shared_file("bvh", "cmu_12_01_walk.bvh"), speed=None, threaded=False, batch=3)
        session = LiveSession(source)
        session.add_avatar(DrivenAvatar("a", MotionPipeline.for_skeleton(template()), lambda pose: None))
        sender = session.send_to(SenderThread(VmcSender("127.0.0.1", receiver.port)))
        session.start()
        for _ in range(20):
            session.tick()
            _until(lambda: sender.queue.empty())
        session.stop()
        assert sender.sender._sock is None
        got = wait_for(receiver, 20)
    assert 15 <= len(got) <= 20
    # each frame received is the newest of a tick's three samples (the third, sixth, ...)
    expected = np.array([s.positions for s in every])
    for g in got:
        errors = [np.median(_bone_angles(g.positions[None], expected[i:i + 1])) for i in range(len(every))]
        assert int(np.argmin(errors)) % 3 == 2 and min(errors) < 0.01


def test_vmc_send_command_streams_a_bvh_in_real_time():
    path = shared_file("bvh", "cmu_jumping_jacks_mixed_orders.bvh")
    with VmcSource(port=0, queue_size=4096) as receiver:
        out = io.StringIO()
        result = {}
        thread = threading.Thread(target=lambda: result.setdefault(
            "status", main(["vmc", "send", str(path), "--to", f"127.0.0.1:{receiver.port}", "--speed", "4"])))
        thread.start()
        got = []
        while thread.is_alive():
            got += receiver.refresh()
            thread.join(0.01)
        got += wait_for(receiver, 1, timeout=0.5)
    assert result["status"] == 0
    assert len(got) > 20 and all(s.states.min() >= 1 for s in got[:5])
    del out
    assert main(["vmc", "send", "vmc://127.0.0.1:39539", "--to", "127.0.0.1:9"]) == 2
