"""End to end: the Kinect emulator streams a synthetic sequence over emulated USB, the driver
reassembles the depth, the tracker source turns it into skeletons matching the true motion."""

import os
import threading
import time

import numpy as np
import pytest

from zzavatar_addon.core.skeleton import INDEX, template
from zzavatar_addon.motion.metrics import vector_angles
from zzavatar_addon.sources.kinect import KinectPoseSource
from zzavatar_addon.evaluation.noting import NotingTracker
from zzavatar_addon.evaluation.synthetic import render_sequence

from ..conftest import shared_file
from .helpers import back_and_forth, note_frames

emulator = pytest.importorskip("zzavatar_addon.kinect.emulator")
from zzavatar_addon.kinect.emulator import ArrayFrames, EmuClock  # noqa: E402
from zzavatar_addon.kinect.source import KinectSource  # noqa: E402

# the emulated sensor at a quarter of real time: the tracker sees every frame even on a loaded
# machine (how fast it tracks is the benchmark's business; this checks what it finds)
SENSOR_RATE = 0.25
BONES = [(INDEX[template().names[p]], j) for j, p in enumerate(template().parent_index)
         if p >= 0 and template().names[j] in (
             "ELBOW_LEFT", "WRIST_LEFT", "ELBOW_RIGHT", "WRIST_RIGHT", "KNEE_LEFT",
             "ANKLE_LEFT", "KNEE_RIGHT", "ANKLE_RIGHT", "TORSO", "HEAD")]


@pytest.mark.parametrize("track_in", ["process", "thread"])
def test_emulator_to_skeleton_off_the_ui_thread(track_in):
    data = shared_file("bvh", "cmu_13_26_wave.bvh").parents[1]
    seq = render_sequence("wave", data, frames=72)
    frames, truth = back_and_forth(seq)
    kinect = emulator.EmulatedKinect(ArrayFrames(frames), clock=EmuClock(SENSOR_RATE))
    backend = emulator.EmulatedBackend(kinect)
    tracker = NotingTracker()
    src = KinectPoseSource(KinectSource(backend=backend, video=False), tracker=tracker, track_in=track_in)
    frame_of = note_frames(src, [f[::2, ::2] for f in frames])
    assert src.available()
    src.start()
    angles, got = [], 0
    try:
        end = time.monotonic() + 25
        while time.monotonic() < end and got < 50:
            for s in src.refresh():
                i = frame_of[s.timestamp]
                assert i is not None, "the depth arrived changed"
                got += 1
                for a, b in BONES:
                    u = s.positions[b] - s.positions[a]
                    v = truth[i, b] - truth[i, a]
                    angles.append(vector_angles(u, v))
            time.sleep(0.005)
    finally:
        src.stop()
        backend.close()
    if track_in == "process":      # the tracker given never ran here: its copy in the child did
        assert tracker.threads == set() and src.worker.pid not in (None, os.getpid())
    else:
        assert threading.get_ident() not in tracker.threads and len(tracker.threads) == 1
    assert got >= 30 and src.frames_tracked >= got
    assert np.mean(angles) < 15, np.mean(angles)
