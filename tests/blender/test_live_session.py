"""The live session driving the sample avatar tick by tick, as the modal operator and CLI do."""

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from zzavatar_addon.blender.avatar import import_avatar  # noqa: E402
from zzavatar_addon.blender.driver import AvatarDriver  # noqa: E402
from zzavatar_addon.core.skeleton import INDEX, y_up_to_z_up  # noqa: E402
from zzavatar_addon.motion.metrics import vector_angles  # noqa: E402
from zzavatar_addon.motion.pipeline import MotionPipeline  # noqa: E402
from zzavatar_addon.session.live import DrivenAvatar, LiveSession  # noqa: E402
from zzavatar_addon.sources.files import KinectCsvSource  # noqa: E402

from ..conftest import SAMPLES, StepClock, shared_file  # noqa: E402


def _bone_world_directions(obj):
    bpy.context.view_layer.update()
    out = {}
    for pb in obj.pose.bones:
        head = obj.matrix_world @ pb.head
        tail = obj.matrix_world @ pb.tail
        d = np.array(tail - head)
        out[pb.name] = d / np.linalg.norm(d)
    return out


def test_real_kinect_v2_recording_drives_the_sample_avatar():
    csv = shared_file("kinect_v2", "labanotation_joints.csv")
    armature, _, _ = import_avatar(bpy.context, SAMPLES / "humanoid" / "humanoid.obj")
    driver = AvatarDriver(armature)
    clock = StepClock()
    source = KinectCsvSource(csv, clock=clock, threaded=False)
    session = LiveSession(source, clock=clock)
    avatar = session.add_avatar(DrivenAvatar("humanoid", MotionPipeline.for_skeleton(driver.skeleton),
                                             driver.apply))
    session.start()
    checked = 0
    worst = 0.0
    parents = {n: driver.skeleton.parent(n) for n in driver.skeleton.names}
    for tick in range(400):
        clock.now += 1 / 30
        if not session.tick() or tick % 40:
            continue
        sample = avatar.sample
        dirs = _bone_world_directions(armature)
        for bone, d in dirs.items():
            i, p = INDEX[bone], INDEX[parents[bone]]
            if sample.states[i] < 2 or sample.states[p] < 2:
                continue
            angle = vector_angles(d, y_up_to_z_up(sample.positions[i] - sample.positions[p]))
            worst = max(worst, angle)
            checked += 1
    session.stop()
    print(f"checked {checked} bone directions, worst {worst:.3f} degrees")
    assert checked > 100
    assert worst < 2.0, f"worst bone direction error {worst:.2f} degrees"
    assert session.stats.applied > 300 and session.stats.ticks == 400


def test_apply_writes_what_basis_computes():
    """The per-tick write (float buffers, root location in floats) sets the pose bones to the
    driver's reference values, following the torso or not."""
    armature, _, _ = import_avatar(bpy.context, SAMPLES / "creature" / "creature.obj")
    driver = AvatarDriver(armature)
    pipeline = MotionPipeline.for_skeleton(driver.skeleton)
    from zzavatar_addon.motion.sample import PoseSample
    from zzavatar_addon.takes.format import read_take
    take = read_take(SAMPLES / "takes" / "sample_take.zztake")
    bones = armature.pose.bones
    n = len(bones)
    for k, follow in [(0, True), (40, True), (80, False), (120, True)]:
        driver.follow = follow
        pose = pipeline.step(PoseSample(take.timestamps[k], take.positions[k], take.states[k]))
        driver.apply(pose)
        quats, locations = driver.basis(pose)
        got_q, got_l = np.zeros(4 * n, np.float32), np.zeros(3 * n, np.float32)
        bones.foreach_get("rotation_quaternion", got_q)
        bones.foreach_get("location", got_l)
        assert np.abs(got_q.reshape(n, 4) - quats).max() < 1e-6
        assert np.abs(got_l.reshape(n, 3) - locations).max() < 1e-6
        if k:                               # the first sets the origin: no move yet
            assert follow == bool(got_l.any())
