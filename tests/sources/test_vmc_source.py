"""The VMC source: Unity's axes to ours on a pose whose answer is known, a real CMU motion sent by
python-osc's client over UDP, tracking status and silence, the port, the bounded queue."""

import socket
import time

import numpy as np
import pytest
from pythonosc.udp_client import SimpleUDPClient

from zzavatar_addon.core.errors import ZZError
from zzavatar_addon.core.skeleton import INDEX, TEMPLATE_PARENTS, y_up_to_z_up
from zzavatar_addon.motion import quaternions as qt
from zzavatar_addon.motion.sample import TRACKED
from zzavatar_addon.sources.vmc import DEFAULT_HOST, DEFAULT_PORT, VmcSource, parse_address
from zzavatar_addon.vmc.bones import BONE_INDEX
from zzavatar_addon.vmc.frames import VmcFrame, to_sample, unity_point, unity_quaternion, unity_to_blender

from ..conftest import process_gone, shared_file
from .vmc_stream import BvhStream, send, wait_for

S45 = np.sqrt(0.5)
# A normalized humanoid in Unity's T-pose: local offsets (x right, y up, z forward), rest rotations identity.
T_POSE = {"Hips": (0, 1.0, 0), "Spine": (0, 0.1, 0), "Chest": (0, 0.15, 0), "Neck": (0, 0.25, 0),
          "Head": (0, 0.1, 0), "LeftEye": (-0.03, 0.08, 0.08), "RightEye": (0.03, 0.08, 0.08),
          "LeftShoulder": (-0.05, 0.2, 0), "LeftUpperArm": (-0.1, 0, 0), "LeftLowerArm": (-0.25, 0, 0),
          "LeftHand": (-0.25, 0, 0), "RightShoulder": (0.05, 0.2, 0), "RightUpperArm": (0.1, 0, 0),
          "RightLowerArm": (0.25, 0, 0), "RightHand": (0.25, 0, 0),
          "LeftUpperLeg": (-0.1, -0.05, 0), "LeftLowerLeg": (0, -0.45, 0), "LeftFoot": (0, -0.42, 0),
          "LeftToes": (0, -0.05, 0.12), "RightUpperLeg": (0.1, -0.05, 0), "RightLowerLeg": (0, -0.45, 0),
          "RightFoot": (0, -0.42, 0), "RightToes": (0, -0.05, 0.12)}


def _frame(rotations=None):
    frame = VmcFrame()
    for name, p in T_POSE.items():
        i = BONE_INDEX[name]
        frame.bones[i] = [*p, *(rotations or {}).get(name, (0, 0, 0, 1))]
        frame.sent[i] = True
    return frame


def _blender(sample, joint):
    return y_up_to_z_up(sample.positions[INDEX[joint]])


def _unit(v):
    return v / np.linalg.norm(v)


def test_known_pose_in_blender_axes():
    """Left upper arm Quaternion.Euler(0, 0, -90) (arm straight up), right upper arm Euler(0, -90, 0)
    (arm straight forward): in Blender the left elbow is right above the left shoulder, the right
    elbow ahead of the right shoulder along the avatar's facing (+Y: the template faces -Z in
    camera space), the performer's left on the template's left (-X), the head over the hips."""
    s = to_sample(_frame({"LeftUpperArm": (0, 0, -S45, S45), "RightUpperArm": (0, -S45, 0, S45)}), 0.0)
    no_fingers = [INDEX[j] for j in ("HAND_LEFT", "HAND_RIGHT", "INDEX_LEFT", "INDEX_RIGHT", "THUMB_LEFT", "THUMB_RIGHT")]
    assert (np.delete(s.states, no_fingers) == TRACKED).all()
    up = _unit(_blender(s, "ELBOW_LEFT") - _blender(s, "SHOULDER_LEFT"))
    forward = _unit(_blender(s, "ELBOW_RIGHT") - _blender(s, "SHOULDER_RIGHT"))
    np.testing.assert_allclose(up, [0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(forward, [0, 1, 0], atol=1e-9)
    np.testing.assert_allclose(_blender(s, "SHOULDER_LEFT"), [-0.15, 0, 1.45], atol=1e-9)
    assert _blender(s, "HEAD")[2] > _blender(s, "WAIST")[2] + 0.5
    # the feet point forward too, the hands follow the forearms out (no fingers: inferred)
    assert _unit(_blender(s, "FOOT_LEFT") - _blender(s, "ANKLE_LEFT"))[1] > 0.9
    np.testing.assert_allclose(_unit(_blender(s, "HAND_LEFT") - _blender(s, "WRIST_LEFT")), [0, 0, 1], atol=1e-9)
    assert s.states[INDEX["HAND_LEFT"]] == 1 and s.states[INDEX["INDEX_LEFT"]] == 0
    # orientations: the joint's parent bone (ELBOW_LEFT: the upper arm), as a camera-space rotation
    np.testing.assert_allclose(qt.rotate(s.orientations[INDEX["ELBOW_LEFT"]], [-1, 0, 0]), [0, 1, 0], atol=1e-9)


def test_unity_conversion_is_the_z_reflection():
    assert unity_to_blender([1.0, 2.0, 3.0]).tolist() == [1.0, 3.0, 2.0]
    rng = np.random.default_rng(3)
    q = qt.normalize(rng.normal(size=(50, 4)))     # Unity x, y, z, w
    v = rng.normal(size=(50, 3))
    # rotating in Unity, then converting == converting, then rotating (q in w-first order for qt)
    unity_rotated = qt.rotate(q[:, [3, 0, 1, 2]], v)
    np.testing.assert_allclose(unity_point(unity_rotated), qt.rotate(unity_quaternion(q), unity_point(v)),
                               atol=1e-12)


def _bone_angles(got, expected):
    """Angles (deg) between received and expected template bone directions, every bone both see."""
    angles = []
    for joint, parent in TEMPLATE_PARENTS.items():
        if parent is None:
            continue
        a = got[:, INDEX[joint]] - got[:, INDEX[parent]]
        b = expected[:, INDEX[joint]] - expected[:, INDEX[parent]]
        ok = np.linalg.norm(b, axis=1) > 0.01
        cos = np.einsum("ij,ij->i", a[ok], b[ok]) / (np.linalg.norm(a[ok], axis=1) * np.linalg.norm(b[ok], axis=1))
        angles.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    return np.concatenate(angles)


@pytest.mark.parametrize("name, frames, receive_in", [("cmu_12_01_walk.bvh", slice(None), "process"),
                                                      ("cmu_13_26_wave.bvh", slice(0, None, 6), "process"),
                                                      ("cmu_13_26_wave.bvh", slice(0, None, 6), "thread")])
def test_round_trip_of_a_cmu_motion_from_python_osc(name, frames, receive_in):
    stream = BvhStream(shared_file("bvh", name), frames)
    with VmcSource(port=0, queue_size=len(stream) + 8, max_rate=None, receive_in=receive_in) as source:
        send(stream, source.port, source=source)
        got = wait_for(source, len(stream))
    assert len(got) == len(stream)
    positions = np.array([s.positions for s in got])
    assert all((s.states == TRACKED).all() for s in got)
    angles = _bone_angles(positions, stream.expected)
    assert np.median(angles) < 0.5 and np.percentile(angles, 99) < 2.0, (np.median(angles), angles.max())
    # root motion: the hips where the root transform and the BVH put them (float32 on the wire)
    waist = INDEX["WAIST"]
    np.testing.assert_allclose(positions[:, waist], stream.expected[:, waist], atol=1e-5)
    travelled = np.linalg.norm(positions[-1, waist] - positions[0, waist])
    assert travelled > (1.0 if "walk" in name else 0.0)


def _until(condition, timeout=10.0):
    end = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.002)


def test_tracking_status_and_silence():
    stream = BvhStream(shared_file("bvh", "cmu_12_01_walk.bvh"), slice(0, 40))
    with VmcSource(port=0, stale_after=0.15, queue_size=64, max_rate=None) as source:
        client = SimpleUDPClient("127.0.0.1", source.port)
        send(stream, source.port, frames=range(10))
        assert len(wait_for(source, 10)) == 10 and source.is_tracking()
        client.send_message("/VMC/Ext/OK", [1, 3, 0, 0])           # tracking status 0: lost
        _until(lambda: source.parser.tracking is False)
        source.refresh()
        assert not source.is_tracking()
        for f in range(10, 15):                                      # the sender goes on, still lost
            stream.messages[f] = [m if m[0] != "/VMC/Ext/OK" else (m[0], [1, 3, 0, 0]) for m in stream.messages[f]]
        send(stream, source.port, frames=range(10, 15))
        _until(lambda: source.untracked >= 5)
        assert source.refresh() == []
        assert "sender not tracking" in source.status
        client.send_message("/VMC/Ext/OK", [1, 3, 0, 1])           # back
        send(stream, source.port, frames=range(15, 20))
        assert len(wait_for(source, 5)) == 5 and source.is_tracking()
        time.sleep(0.3)                                              # silent sender
        source.refresh()
        assert not source.is_tracking()
        send(stream, source.port, frames=range(20, 25))              # comes back
        assert len(wait_for(source, 5)) == 5 and source.is_tracking()


def test_binds_this_machine_by_default_and_names_a_port_in_use():
    assert (VmcSource().host, VmcSource().port) == (DEFAULT_HOST, DEFAULT_PORT) == ("127.0.0.1", 39539)
    first = VmcSource(port=0)
    first.start()
    try:
        assert first._sock.getsockname()[0] == "127.0.0.1"
        second = VmcSource(port=first.port)
        with pytest.raises(ZZError, match=f"UDP port {first.port} on 127.0.0.1 is already in use"):
            second.start()
        assert not second.running
    finally:
        first.stop()
    assert first._sock is None and first._thread is None
    again = VmcSource(port=first.port)        # stop closed the socket: the port is free again
    again.start()
    again.stop()
    with pytest.raises(ZZError, match="not an address of this machine"):
        VmcSource(host="192.0.2.1", port=0).start()


def test_bounded_queue_keeps_the_newest():
    stream = BvhStream(shared_file("bvh", "cmu_12_01_walk.bvh"), slice(0, 12))
    with VmcSource(port=0, queue_size=3, max_rate=None) as source:
        send(stream, source.port)
        _until(lambda: source.stats.received == 12)
        got = source.refresh()
        assert len(got) == 3 and source.stats.dropped == 9
        np.testing.assert_allclose(got[-1].positions[INDEX["WAIST"]], stream.expected[-1, INDEX["WAIST"]], atol=1e-5)


def test_addresses():
    assert parse_address("vmc://127.0.0.1:39540") == ("127.0.0.1", 39540)
    assert parse_address("0.0.0.0:5000") == ("0.0.0.0", 5000)
    assert parse_address(":6000") == ("127.0.0.1", 6000)
    assert parse_address("vmc://localhost") == ("localhost", 39539)
    assert parse_address("[::1]:7000") == ("::1", 7000)
    for bad in ("vmc://host:port", "1.2.3.4:0", "1.2.3.4:70000"):
        with pytest.raises(ZZError, match="port must be a number"):
            parse_address(bad)


def test_unknown_names_and_addresses_are_ignored_and_bad_arguments_dropped():
    with VmcSource(port=0) as source:
        client = SimpleUDPClient("127.0.0.1", source.port)
        client.send_message("/VMC/Ext/Bone/Pos", ["Tail", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
        client.send_message("/VMC/Ext/Cam", ["Camera", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 60.0])
        client.send_message("/VMC/Ext/Bone/Pos", ["Hips", 1, 2, 3, 0, 0, 0, 1])          # ints
        client.send_message("/VMC/Ext/Bone/Pos", ["Hips", 0.0, float("nan"), 0.0, 0.0, 0.0, 0.0, 1.0])
        client.send_message("/VMC/Ext/Bone/Pos", ["Hips", 0.0, 1.0])                       # too few
        client.send_message("/VMC/Ext/Bone/Pos", ["Hips", 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 9.0])  # more: fine
        client.send_message("/VMC/Ext/T", 1.0)
        # (packets counts a datagram as its reading starts; the sample is queued after)
        _until(lambda: source.parser.packets == 7 and source.stats.received == 1)
        got = source.refresh()
        p = source.parser
        assert p.ignored == 2 and p.malformed == {"wrong arguments": 2, "non-finite value": 1}, (p.ignored, p.malformed)
        assert len(got) == 1, got and got[0].positions[INDEX["WAIST"]].tolist() == [0.0, 1.0, 0.0]
        assert "malformed dropped: 1 non-finite value, 2 wrong arguments" in source.status
    assert socket_is_free(source.port)


def socket_is_free(port):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def test_a_flood_the_system_drops_is_counted():
    """Datagrams the system drops while the receiver is busy (its buffer full) are counted too (Linux)."""
    import threading
    from zzavatar_addon.vmc import listen
    if listen.SO_RXQ_OVFL is None:
        pytest.skip("this system does not count the datagrams it drops")
    gate = threading.Event()
    with VmcSource(port=0, receive_in="thread") as source:      # (the test holds the parser in the thread)
        feed = source.parser.feed

        def held(data, arrival):
            gate.wait(10)
            return feed(data, arrival)
        source.parser.feed = held
        source._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 16)   # a small buffer fills soon
        client = SimpleUDPClient("127.0.0.1", source.port)
        count = 2000
        payload = ["Hips", *([0.0] * 6), 1.0, "x" * 1200]
        for _ in range(count):
            client.send_message("/VMC/Ext/Bone/Pos", payload)
        gate.set()
        time.sleep(0.5)
        # the system tells its count with the next datagram it queues after dropping
        client.send_message("/VMC/Ext/T", 1.0)
        _until(lambda: source.parser.packets + source.system_dropped >= count + 1, timeout=30)
        time.sleep(0.05)
        assert source.system_dropped > 0
        assert source.parser.packets + source.system_dropped == count + 1
        source.refresh()
        assert "dropped by the system" in source.status


def test_the_receiver_runs_in_a_child_process_ended_on_stop():
    stream = BvhStream(shared_file("bvh", "cmu_12_01_walk.bvh"), slice(0, 10))
    with VmcSource(port=0, max_rate=None, queue_size=16) as source:
        assert source.in_process == "" and source.pid is not None and not process_gone(source.pid)
        send(stream, source.port)
        assert len(wait_for(source, 10)) == 10
        _until(lambda: source.parser.packets == 10 * 4)        # 2 bundles, OK, T a frame (T after the frame)
        assert source.parser.frames == 10 and source.parser.accepted == 40
        assert "(" not in source.status       # no fallback told
        pid = source.pid
    assert process_gone(pid) and socket_is_free(source.port)


def test_frames_over_the_rate_are_coalesced_keeping_the_newest():
    """At most max_rate frames a second are handed over: a burst becomes fewer samples, each
    frame either handed over or counted coalesced, the last one sent handed over."""
    stream = BvhStream(shared_file("bvh", "cmu_12_01_walk.bvh"), slice(0, 30))
    with VmcSource(port=0, max_rate=2, queue_size=64) as source:
        send(stream, source.port, pause=0.0)
        _until(lambda: source.parser.frames == 30 and source.stats.received + source.coalesced == 30)
        got = wait_for(source, 30, timeout=1.0)
    assert 1 <= len(got) < 30 and source.coalesced == 30 - len(got) and source.stats.dropped == source.coalesced
    np.testing.assert_allclose(got[-1].positions[INDEX["WAIST"]], stream.expected[-1, INDEX["WAIST"]], atol=1e-5)


def test_without_a_python_to_start_it_receives_in_a_thread(monkeypatch):
    import sys
    monkeypatch.setattr(sys, "executable", "/nonexistent/python")
    stream = BvhStream(shared_file("bvh", "cmu_12_01_walk.bvh"), slice(0, 5))
    with VmcSource(port=0, max_rate=None) as source:
        assert "could not start" in source.in_process and source.pid is None
        send(stream, source.port)
        assert len(wait_for(source, 5)) == 5
        assert "receiving in a thread" in source.status


def test_a_child_that_dies_is_replaced_by_the_thread():
    import os
    import signal
    stream = BvhStream(shared_file("bvh", "cmu_12_01_walk.bvh"), slice(0, 20))
    with VmcSource(port=0, max_rate=None, queue_size=32) as source:
        send(stream, source.port, frames=range(10))
        assert len(wait_for(source, 10)) == 10
        os.kill(source.pid, signal.SIGKILL)
        _until(lambda: "ended" in source.in_process)
        send(stream, source.port, frames=range(10, 20))
        got = wait_for(source, 10)
        assert len(got) == 10 and source.parser.frames == 20
        assert "exit code -9" in source.status
    np.testing.assert_allclose(got[-1].positions[INDEX["WAIST"]], stream.expected[-1, INDEX["WAIST"]], atol=1e-5)


def test_the_child_works_for_the_package_installed_as_an_extension(tmp_path):
    """Installed, the package is bl_ext.user_default.zzavatar: the child imports it under that name."""
    import importlib
    import sys
    from pathlib import Path
    import zzavatar_addon
    root = tmp_path / "bl_ext" / "user_default"
    root.mkdir(parents=True)
    (tmp_path / "bl_ext" / "__init__.py").write_text("")
    (root / "__init__.py").write_text("")
    (root / "zzavatar").symlink_to(Path(zzavatar_addon.__file__).resolve().parent, target_is_directory=True)
    sys.path.insert(0, str(tmp_path))
    try:
        installed = importlib.import_module("bl_ext.user_default.zzavatar.sources.vmc")
        stream = BvhStream(shared_file("bvh", "cmu_12_01_walk.bvh"), slice(0, 5))
        with installed.VmcSource(port=0, max_rate=None) as source:
            send(stream, source.port)
            got = wait_for(source, 5)
            assert source.in_process == "", source.in_process
        assert len(got) == 5 and type(got[0]).__module__ == "bl_ext.user_default.zzavatar.motion.sample"
    finally:
        sys.path.remove(str(tmp_path))
        for name in [m for m in sys.modules if m == "bl_ext" or m.startswith("bl_ext.")]:
            del sys.modules[name]


def test_fingers_eyes_and_blend_shapes_are_kept_in_the_take(tmp_path):
    """A stream with finger, eye and blend-shape messages, recorded by the live session: the
    take holds every bone sent (the template has no joint for the eyes or the middle finger's
    tip bone) at its received place, and the blend-shape values; played back, both return."""
    from zzavatar_addon.session.live import LiveSession
    from zzavatar_addon.sources.files import TakeSource
    from zzavatar_addon.takes.format import TakeWriter, read_take
    from zzavatar_addon.vmc.bones import BLEND_SHAPES, HUMAN_BODY_BONES
    from zzavatar_addon.vmc.frames import world_transforms
    stream = BvhStream(shared_file("bvh", "cmu_13_26_wave.bvh"), slice(0, 120, 4))
    for f, msgs in enumerate(stream.messages):      # Joy rises over the take, Blink_L shut throughout
        msgs[-2:-2] = [("/VMC/Ext/Blend/Val", ["Joy", f / 100]), ("/VMC/Ext/Blend/Val", ["blink_l", 1.0]),
                       ("/VMC/Ext/Blend/Apply", [])]
    path = tmp_path / "vmc.zztake"
    with VmcSource(port=0, max_rate=None, queue_size=64) as source:
        session = LiveSession(source)
        session.running = True
        session.start_recording(TakeWriter(path, source.kind, **source.take_layout))
        send(stream, source.port, source=source)
        _until(lambda: source.stats.received == len(stream))
        session.tick()
        session.stop_recording()
    take = read_take(path)
    assert len(take) == len(stream) and take.bone_names == HUMAN_BODY_BONES and take.blend_shape_names == BLEND_SHAPES
    eye, tip = HUMAN_BODY_BONES.index("LeftEye"), HUMAN_BODY_BONES.index("LeftMiddleDistal")
    ring = HUMAN_BODY_BONES.index("LeftRingProximal")
    assert np.isfinite(take.bones[:, [eye, tip]]).all() and np.isnan(take.bones[:, ring]).all()   # ring: not sent
    # the finger tip where the test's own maths puts it (the template's hand tip is on it)
    np.testing.assert_allclose(take.bones[:, tip, :3], stream.expected[:, INDEX["INDEX_LEFT"]], atol=1e-5)
    joy, blink = BLEND_SHAPES.index("Joy"), BLEND_SHAPES.index("Blink_L")
    np.testing.assert_allclose(take.blends[:, joy], np.arange(len(stream)) / 100, atol=1e-6)
    assert (take.blends[:, blink] == 1.0).all() and np.isnan(np.delete(take.blends, [joy, blink], axis=1)).all()
    # the rotations too: the frame rebuilt from the stream's first messages
    frame = _frame_of(stream.messages[0])
    pos, rot, _ = world_transforms(frame)
    np.testing.assert_allclose(take.bones[0, eye, :3], pos[eye], atol=1e-5)
    np.testing.assert_allclose(np.abs(np.einsum("i,i", take.bones[0, tip, 3:], rot[tip])), 1.0, atol=1e-5)
    played = TakeSource(path, speed=None, threaded=False, batch=1000)
    played.start()
    back = played.refresh()
    assert len(back) == len(stream) and played.blends == {"Joy": pytest.approx((len(stream) - 1) / 100),
                                                           "Blink_L": 1.0}
    np.testing.assert_allclose(back[-1].bones[tip], take.bones[-1, tip])


def _frame_of(messages):
    frame = VmcFrame()
    for address, args in messages:
        if address == "/VMC/Ext/Bone/Pos":
            i = BONE_INDEX[args[0]]
            frame.bones[i] = np.float32(args[1:8])
            frame.sent[i] = True
        elif address == "/VMC/Ext/Root/Pos":
            frame.root = np.float32(args[1:8])
    return frame
