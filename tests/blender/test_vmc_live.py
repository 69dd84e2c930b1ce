"""A VMC stream (a real CMU motion sent by python-osc's client) drives the sample avatars live
through the panel's VMC source, records a take, bakes it; `play`/`bake` take vmc://HOST:PORT."""

import io
import time

import bpy
import numpy as np
import pytest

from zzavatar_addon.__main__ import main  # noqa: E402
from zzavatar_addon.blender import runtime  # noqa: E402
from zzavatar_addon.blender.avatar import import_avatar  # noqa: E402
from zzavatar_addon.core.skeleton import INDEX, y_up_to_z_up  # noqa: E402
from zzavatar_addon.motion.metrics import vector_angles  # noqa: E402
from zzavatar_addon.takes.format import read_take  # noqa: E402

from ..conftest import SAMPLES, shared_file  # noqa: E402
from ..sources.test_vmc_source import socket_is_free  # noqa: E402
from ..sources.vmc_stream import Background, BvhStream  # noqa: E402


def _free_port():
    import socket
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _ticks(seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        runtime.tick(bpy.context)
        time.sleep(1 / 60)


def _worst_bone_error(armature, sample):
    bpy.context.view_layer.update()
    worst, checked = 0.0, 0
    for pb in armature.pose.bones:
        if pb.parent is None and pb.name not in INDEX:
            continue
        parent = armature.data.bones[pb.name].parent
        p = INDEX[parent.name] if parent is not None else None
        i = INDEX[pb.name]
        if p is None or sample.states[i] < 2 or sample.states[p] < 2:
            continue
        d = np.array((armature.matrix_world @ pb.tail) - (armature.matrix_world @ pb.head))
        worst = max(worst, vector_angles(d, y_up_to_z_up(sample.positions[i] - sample.positions[p])))
        checked += 1
    return worst, checked


def test_vmc_stream_drives_both_sample_avatars_records_and_bakes(tmp_path):
    stream = BvhStream(shared_file("bvh", "cmu_12_01_walk.bvh"), slice(0, None, 4), root=False)
    human, human_mesh, _ = import_avatar(bpy.context, SAMPLES / "humanoid" / "humanoid.obj")
    creature, _, _ = import_avatar(bpy.context, SAMPLES / "creature" / "creature.obj")
    human.zzavatar.filter = "none"          # no smoothing lag: the bones match the sample received
    human_mesh.shape_key_add(name="Basis")
    smile = human_mesh.shape_key_add(name="Joy")
    settings = bpy.context.scene.zzavatar
    settings.source, settings.vmc_port = "VMC", _free_port()
    rt = runtime.start(bpy.context)
    assert rt.session.source.kind == "vmc" and rt.session.source.address == f"127.0.0.1:{settings.vmc_port}"
    blend = [("/VMC/Ext/Blend/Val", ["joy", 0.75]), ("/VMC/Ext/Blend/Apply", [])]
    try:
        with Background(stream, settings.vmc_port, fps=30, extra=blend) as sender:
            _ticks(0.5)
            path = runtime.start_recording(bpy.context, folder=tmp_path)
            _ticks(1.5)
            assert runtime.stop_recording(bpy.context) == path
            _ticks(0.2)
        source = rt.session.source
        stats = rt.session.stats
        assert sender.sent >= 50 and stats.applied >= 2 * 40, (sender.sent, stats.applied)
        assert source.is_tracking() and "malformed dropped: none" in source.status
        worst, checked = _worst_bone_error(human, rt.session.avatars[0].sample)
        assert checked >= 15 and worst < 2.0, worst
        q = np.array([pb.rotation_quaternion for pb in creature.pose.bones])
        assert np.abs(q[:, 1:]).max() > 0.05, "the creature was not posed"
        assert smile.value == pytest.approx(0.75)
    finally:
        runtime.stop()
    port = settings.vmc_port
    assert socket_is_free(port)         # stop closed the socket
    take = read_take(path)
    assert take.source_kind == "vmc" and 35 <= len(take) <= 60, len(take)
    assert np.all(np.diff(take.timestamps) > 0)
    item = settings.takes[settings.take_index]
    assert item.path == str(path)
    human.select_set(True)
    bpy.context.view_layer.objects.active = human
    settings.active_avatar = human
    assert bpy.ops.zzavatar.bake_take() == {"FINISHED"}
    action = human.animation_data.action
    assert action is not None and action.frame_range[1] - action.frame_range[0] >= 30
    # the take kept the fingers and eyes (bones beyond the template) and the blend shape; played
    # back, the blend shape is set on the mesh's shape key of that name again
    from zzavatar_addon.sources.files import TakeSource
    from zzavatar_addon.vmc.bones import BLEND_SHAPES, HUMAN_BODY_BONES
    kept = [HUMAN_BODY_BONES.index(b) for b in ("LeftEye", "RightEye", "LeftMiddleDistal", "RightThumbDistal")]
    assert np.isfinite(take.bones[:, kept]).all()
    assert (take.blends[:, BLEND_SHAPES.index("Joy")] == 0.75).all()
    smile.value = 0.0
    runtime.start(bpy.context, source=TakeSource(path))
    try:
        _ticks(0.3)
    finally:
        runtime.stop()
    assert smile.value == pytest.approx(0.75)


def test_play_and_bake_listen_on_a_vmc_address(tmp_path):
    stream = BvhStream(shared_file("bvh", "cmu_12_01_walk.bvh"), slice(0, None, 4))
    port = _free_port()
    out = io.StringIO()
    record = tmp_path / "live.zztake"
    with Background(stream, port, fps=30):
        status = main(["play", f"vmc://127.0.0.1:{port}", "--seconds", "1.5", "--record", str(record),
                       "--bake", "--blend", str(tmp_path / "live.blend")])
    assert status == 0
    assert 30 <= len(read_take(record)) <= 50
    assert (tmp_path / "live.blend").exists()
    with Background(stream, port, fps=30):
        status = main(["bake", f"vmc://127.0.0.1:{port}", "--seconds", "1", "--blend", str(tmp_path / "b.blend")])
    assert status == 0 and (tmp_path / "b.blend").exists()
    assert list(tmp_path.glob("b_*.zztake"))
    assert main(["play", f"vmc://127.0.0.1:{port}"]) == 2               # --seconds missing: one line, status 2
    assert main(["play", f"vmc://127.0.0.1:{port}", "--seconds", "0.3"]) == 2   # nobody sends
    del out


def test_the_session_sends_the_performance_as_vmc():
    """A take drives the avatar and, with Send VMC on, a VMC receiver (ours) follows it."""
    from zzavatar_addon.sources.files import TakeSource
    from zzavatar_addon.sources.vmc import VmcSource
    import_avatar(bpy.context, SAMPLES / "humanoid" / "humanoid.obj")
    settings = bpy.context.scene.zzavatar
    with VmcSource(port=0, queue_size=256, max_rate=None) as receiver:
        settings.vmc_send, settings.vmc_send_to = True, f"127.0.0.1:{receiver.port}"
        rt = runtime.start(bpy.context, source=TakeSource(SAMPLES / "takes" / "sample_take.zztake"))
        try:
            _ticks(1.0)
            sender = rt.session.senders[0]
        finally:
            runtime.stop()
        got = []
        end = time.monotonic() + 2.0
        while len(got) < sender.sender.frames and time.monotonic() < end:
            got += receiver.refresh()
            time.sleep(0.01)
    assert sender.sender.frames >= 20 and len(got) == sender.sender.frames
    assert sender.sender._sock is None and not rt.session.senders


def test_demo_records_a_vmc_sender_first(tmp_path):
    stream = BvhStream(shared_file("bvh", "cmu_12_01_walk.bvh"), slice(0, None, 4))
    port = _free_port()
    with Background(stream, port, fps=30):
        status = main(["demo", "-o", str(tmp_path), "--take", f"vmc://127.0.0.1:{port}", "--seconds", "1",
                       "--preview-frames", "2"])
    assert status == 0
    captured = list(tmp_path.glob("vmc_capture_*.zztake"))
    assert len(captured) == 1 and len(read_take(captured[0])) >= 20
    assert list(tmp_path.glob("*.blend"))


def test_ni_mate_drives_the_avatar_through_the_panel_source():
    """NI mate's skeleton (the sample take's joints sent as NI mate lays them out, by python-osc's
    client) drives the sample humanoid through the panel's NI mate source."""
    import threading

    from ..sources.test_nimate_source import DEFAULT_NAMES, _take_frames
    from pythonosc.udp_client import SimpleUDPClient
    from zzavatar_addon.core.joint_maps import OPENNI
    human, _, _ = import_avatar(bpy.context, SAMPLES / "humanoid" / "humanoid.obj")
    human.zzavatar.filter = "none"          # no smoothing lag: the bones match the sample received
    settings = bpy.context.scene.zzavatar
    settings.source, settings.nimate_port = "NIMATE", _free_port()
    frames = _take_frames(60)
    stop = threading.Event()

    def perform():
        client = SimpleUDPClient("127.0.0.1", settings.nimate_port)
        for positions in frames:
            if stop.is_set():
                break
            for joint, template in zip(OPENNI.source_names, OPENNI.template_index):
                client.send_message(DEFAULT_NAMES[joint], [float(v) for v in positions[template] * [-100, 100, -100]])
            client.send_message("/NI_mate_sync", 1.0)
            stop.wait(1 / 30)

    rt = runtime.start(bpy.context)
    thread = threading.Thread(target=perform, daemon=True)
    try:
        assert rt.session.source.kind == "nimate"
        thread.start()
        _ticks(1.5)
        source = rt.session.source
        assert rt.session.stats.applied >= 20, rt.session.stats.applied
        assert "units: cm, z towards the sensor" in source.status and "malformed dropped: none" in source.status
        worst, checked = _worst_bone_error(human, rt.session.avatars[0].sample)
        assert checked >= 8 and worst < 5.0, (worst, checked)
    finally:
        stop.set()
        thread.join(5)
        runtime.stop()
