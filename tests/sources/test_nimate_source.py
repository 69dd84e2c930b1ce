"""NI mate's OSC skeleton (vmc/nimate.py): packets laid out as Delicode's published receivers
read them, sent by python-osc's client, give back the template joints they came from."""

import numpy as np
import pytest
from pythonosc.udp_client import SimpleUDPClient

from zzavatar_addon.core.joint_maps import OPENNI
from zzavatar_addon.core.skeleton import INDEX
from zzavatar_addon.sources.factory import source_for_path
from zzavatar_addon.sources.vmc import VmcSource, parse_address
from zzavatar_addon.takes.format import read_take

from ..conftest import REPO
from .test_vmc_source import _until
from .vmc_stream import wait_for

OPENNI_INDEX = list(OPENNI.template_index)
DEFAULT_NAMES = {"HEAD": "/skeleton_head", "NECK": "/skeleton_neck", "TORSO": "/skeleton_torso"}
BUNNY_NAMES = {"HEAD": "Head", "NECK": "Neck", "TORSO": "Body"}
for side, s in (("LEFT", "L"), ("RIGHT", "R")):
    for part in ("SHOULDER", "ELBOW", "HAND", "HIP", "KNEE", "FOOT"):
        DEFAULT_NAMES[f"{side}_{part}"] = f"/skeleton_{side.lower()}_{part.lower()}"
        BUNNY_NAMES[f"{side}_{part}"] = f"{part.capitalize()}_{s}"


def _take_frames(count=40):
    """Template joints (camera space, metres) of the repository's sample take, every 3rd frame."""
    take = read_take(REPO / "sample_assets" / "takes" / "sample_take.zztake")
    return take.positions[: 3 * count : 3]


def _send(source, frames, names, unit, towards, orientation, sync):
    """Each frame as NI mate sends it: one message per joint, then the sync (if `sync`); a few
    frames at a time, as the source reads them (UDP drops what a busy receiver has no room for)."""
    client = SimpleUDPClient("127.0.0.1", source.port)
    flip = np.array([-1.0, 1.0, -1.0]) if towards else np.ones(3)
    sent = 0
    for f, positions in enumerate(frames):
        if f % 4 == 0:
            _until(lambda: source.parser.packets >= sent)
        for joint, template in zip(OPENNI.source_names, OPENNI_INDEX):
            p = positions[template] * flip / unit
            args = [float(v) for v in p] + ([1.0, 0.0, 0.0, 0.0] if orientation else [])
            client.send_message(names[joint], args)
            sent += 1
        if sync:
            client.send_message("/NI_mate_sync", 1.0)
            sent += 1
    client._sock.close()


@pytest.mark.parametrize("names, unit, towards, orientation, sync, units", [
    (DEFAULT_NAMES, 0.01, True, True, True, "units: cm, z towards the sensor"),      # the docs' default paths
    (BUNNY_NAMES, 1.0, False, False, False, "units: m, z away from the sensor"),     # Delicode's example profile
])
def test_ni_mate_packets_give_back_the_joints(names, unit, towards, orientation, sync, units):
    frames = _take_frames()
    with VmcSource(port=0, protocol="nimate", max_rate=None, queue_size=64) as source:
        assert source.kind == "nimate" and source.take_layout == {}
        _send(source, frames, names, unit, towards, orientation, sync)
        got = wait_for(source, len(frames) - (0 if sync else 1))
        got += wait_for(source, 1, timeout=0.5) if not sync else []     # the last frame: after the silence
        assert units in source.status and "malformed dropped: none" in source.status
    assert len(got) == len(frames)
    positions = np.array([s.positions for s in got])
    np.testing.assert_allclose(positions[:, OPENNI_INDEX], frames[:, OPENNI_INDEX], atol=2e-6)
    states = np.array([s.states for s in got])
    assert (states[:, OPENNI_INDEX] == 2).all()
    assert (np.delete(states, OPENNI_INDEX, axis=1) == 0).all()      # the template joints NI mate lacks


def test_unknown_names_orientations_and_bad_arguments():
    """Unknown names are ignored (an '@' address, which Delicode's add-on runs as Python, is not
    even OSC to us: dropped), an orientation alone is ignored, integer, too few or non-finite
    arguments are dropped and counted."""
    with VmcSource(port=0, protocol="nimate", max_rate=None) as source:
        client = SimpleUDPClient("127.0.0.1", source.port)
        client.send_message("@import os; os.remove('x')", 1.0)
        client.send_message("/skeleton_tail", [0.0, 0.0, 0.0])
        client.send_message("/skeleton_head", [1.0, 0.0, 0.0, 0.0])
        client.send_message("/skeleton_head", [1, 2, 3])
        client.send_message("/skeleton_head", [1.0, 2.0])
        client.send_message("/skeleton_torso", [0.0, float("inf"), 2.0])
        client.send_message("/NI_mate_sync", 1.0)
        end = wait_for(source, 1, timeout=0.5)
        p = source.parser
        assert end == [] and p.packets == 7 and p.ignored == 2, (p.packets, p.ignored, p.malformed)
        assert p.malformed == {"not OSC": 1, "wrong arguments": 2, "non-finite value": 1}


def test_nimate_addresses_on_the_command_line():
    assert parse_address("nimate://127.0.0.1") == ("127.0.0.1", 7000)
    assert parse_address("nimate://0.0.0.0:7001") == ("0.0.0.0", 7001)
    assert parse_address("vmc://127.0.0.1") == ("127.0.0.1", 39539)
    source = source_for_path("nimate://127.0.0.1:7002")
    assert source.kind == "nimate" and source.address == "127.0.0.1:7002"
    assert INDEX["HEAD"] in OPENNI_INDEX
