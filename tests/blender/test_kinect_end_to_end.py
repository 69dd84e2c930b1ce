"""The whole chain once: emulated Kinect over USB, depth, tracker, solver, the avatar in Blender."""

import os
import time

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from zzavatar_addon.blender import runtime  # noqa: E402
from zzavatar_addon.blender.avatar import import_avatar  # noqa: E402
from zzavatar_addon.core.skeleton import INDEX, y_up_to_z_up  # noqa: E402
from zzavatar_addon.motion.metrics import vector_angles  # noqa: E402
from zzavatar_addon.kinect.emulator import ArrayFrames, EmuClock, EmulatedBackend, EmulatedKinect  # noqa: E402
from zzavatar_addon.kinect.source import KinectSource  # noqa: E402
from zzavatar_addon.sources.kinect import KinectPoseSource  # noqa: E402
from zzavatar_addon.evaluation.noting import NotingTracker  # noqa: E402
from zzavatar_addon.evaluation.synthetic import render_sequence  # noqa: E402

from ..conftest import SAMPLES, shared_file  # noqa: E402
from ..tracker.helpers import back_and_forth, note_frames  # noqa: E402

# the emulated sensor at a quarter of real time: the tracker sees every frame even on a loaded
# machine (how fast it tracks is the benchmark's business; this checks what it finds)
SENSOR_RATE = 0.25
LIMBS = ("ELBOW_LEFT", "WRIST_LEFT", "ELBOW_RIGHT", "WRIST_RIGHT", "KNEE_LEFT", "ANKLE_LEFT",
         "KNEE_RIGHT", "ANKLE_RIGHT", "HEAD")


def test_emulated_kinect_drives_the_avatar_along_the_true_motion():
    data = shared_file("bvh", "cmu_13_26_wave.bvh").parents[1]
    seq = render_sequence("wave", data, frames=72)
    frames, truth = back_and_forth(seq)
    tracker = NotingTracker()
    armature, _, _ = import_avatar(bpy.context, SAMPLES / "humanoid" / "humanoid.obj")
    armature.zzavatar.filter = "none"
    backend = EmulatedBackend(EmulatedKinect(ArrayFrames(frames), clock=EmuClock(SENSOR_RATE)))
    source = KinectPoseSource(KinectSource(backend=backend, video=False), tracker=tracker)
    frame_of = note_frames(source, [f[::2, ::2] for f in frames])
    rt = runtime.start(bpy.context, source=source)
    parents = {n: rt.drivers[armature.name].skeleton.parent(n) for n in LIMBS}
    angles = []
    try:
        end = time.monotonic() + 30
        while time.monotonic() < end and len(angles) < 40 * len(LIMBS):
            if runtime.tick(bpy.context):
                sample = source.skeleton()
                i = None if sample is None else frame_of.get(sample.timestamp)
                if i is None:
                    continue
                bpy.context.view_layer.update()
                for bone in LIMBS:
                    pb = armature.pose.bones[bone]
                    got = np.array(armature.matrix_world @ pb.tail - armature.matrix_world @ pb.head)
                    want = y_up_to_z_up(truth[i, INDEX[bone]] - truth[i, INDEX[parents[bone]]])
                    angles.append(vector_angles(got, want))
            time.sleep(0.005)
    finally:
        runtime.stop()
        backend.close()
    assert tracker.threads == set() and source.worker.pid != os.getpid()   # tracked in its own process
    assert len(angles) >= 10 * len(LIMBS), len(angles)
    print(f"{len(angles)} bone directions, mean error {np.mean(angles):.1f} degrees")
    assert np.mean(angles) < 15, np.mean(angles)
