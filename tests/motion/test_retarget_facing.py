import numpy as np
import pytest

from zzavatar_addon.core.skeleton import INDEX, JOINTS, Skeleton, template
from zzavatar_addon.motion import quaternions as qt
from zzavatar_addon.motion.facing import SWAP, FacingDetector, FacingMode, facing_yaw, mirror_sample
from zzavatar_addon.motion.filter_chain import FilterChain
from zzavatar_addon.motion.kinect_csv import read_kinect_csv
from zzavatar_addon.motion.one_euro import OneEuroPositions, OneEuroRotations
from zzavatar_addon.motion.pipeline import MotionPipeline
from zzavatar_addon.motion.pose import Rig
from zzavatar_addon.motion.retarget import Retargeter, calibrate, leg_length
from zzavatar_addon.motion.sample import PoseSample
from zzavatar_addon.motion.solver_classic import ClassicSolver

from ..conftest import shared_file

X = np.array([1.0, 0, 0])
Y = np.array([0, 1.0, 0])


def posed(skeleton, world, scale=None, translation=(0, 0, 0)):
    """Positions of a skeleton with per-bone world rotations and optional bone scales."""
    rig = Rig(skeleton)
    scale = np.ones(len(skeleton)) if scale is None else scale
    pos = np.zeros((len(skeleton), 3))
    pos[rig.root] = rig.rest[rig.root] + np.asarray(translation)
    for j in skeleton.order:
        p = rig.parent[j]
        if p >= 0:
            pos[j] = pos[p] + scale[j] * qt.rotate(world[j], rig.rest_vectors[j])
    return pos


def trex():
    """A creature from the template (the second sample avatar may not exist yet): upper
    body leaning 70 degrees forward (towards -z), short arms, long legs, big head."""
    tpl = template()
    rig = Rig(tpl)
    local = qt.identity(25)
    local[INDEX["TORSO"]] = qt.from_axis_angle(X, np.radians(-70))
    world = rig.world_from_local(local)
    scale = np.ones(25)
    for n in JOINTS:
        if "ELBOW" in n or "WRIST" in n or "HAND" in n or "INDEX_" in n or "THUMB" in n:
            scale[INDEX[n]] = 0.4
        if "KNEE" in n or "ANKLE" in n:
            scale[INDEX[n]] = 1.3
    scale[INDEX["HEAD"]] = 2.0
    return Skeleton(JOINTS, tpl.parents(), posed(tpl, world, scale))


def user_rest(scale=0.9):
    tpl = template()
    return Skeleton(JOINTS, tpl.parents(), tpl.positions * scale)


def sample_creature():
    from pathlib import Path

    import pytest

    from zzavatar_addon.core.sk_format import read_sk
    path = Path(__file__).resolve().parents[2] / "sample_assets" / "creature" / "creature.sk"
    if not path.exists():
        pytest.skip("the repository's sample creature is absent")
    return read_sk(path)


@pytest.mark.parametrize("make_avatar", [trex, sample_creature], ids=["built_trex", "sample_creature"])
def test_retarget_keeps_the_creature_stance_and_moves_by_the_users_rotations(make_avatar):
    rng = np.random.default_rng(11)
    user = user_rest()
    avatar = make_avatar()
    frames = [PoseSample(i / 30, user.positions + rng.normal(0, 0.002, (25, 3))) for i in range(15)]
    cal = calibrate(frames)
    assert np.allclose(cal.skeleton.positions, user.positions, atol=0.003)
    rt = Retargeter(avatar, cal)
    pose = rt.solve(PoseSample(0, cal.skeleton.positions))
    assert np.abs(rt.fk(pose) - avatar.positions).max() < 1e-9   # calibration pose -> own stance
    pose = rt.solve(PoseSample(0, user.positions))
    assert np.abs(rt.fk(pose) - avatar.positions).max() < 0.01   # within the calibration noise
    rt = Retargeter(avatar, calibrate([PoseSample(0, user.positions)]))   # exact from here on
    # The user lifts the right arm 80 degrees (about z, towards +y) and steps 0.2 m sideways.
    lift = qt.from_axis_angle(np.array([0, 0, 1.0]), np.radians(80))
    world = qt.identity(25)
    for n in ("ELBOW_RIGHT", "WRIST_RIGHT", "HAND_RIGHT", "INDEX_RIGHT", "THUMB_RIGHT"):
        world[INDEX[n]] = lift
    moved = posed(user, world, translation=(0.2, 0, 0))
    for k in range(10):
        pose = rt.solve(PoseSample(1 + k / 30, moved))
    got = rt.fk(pose)
    av = Rig(avatar)
    ur = Rig(user)
    for n in ("ELBOW_RIGHT", "WRIST_RIGHT"):
        j = INDEX[n]
        # The solved rotation takes the user's calibrated bone onto the observed one...
        obs = moved[j] - moved[ur.parent[j]]
        assert np.allclose(qt.rotate(pose.world[j], ur.rest_vectors[j]), obs, atol=1e-9)
        # ...and moves the avatar's own bone by the same rotation. Positions fix it up to a
        # twist about the user's bone (the shortest arc has none, lift has a little), so an
        # avatar bone pointing elsewhere at rest lands near, not on, lift * its rest.
        v = got[j] - got[av.parent[j]]
        assert np.allclose(v, qt.rotate(pose.world[j], av.rest_vectors[j]), atol=1e-9)
        expect = qt.rotate(lift, av.rest_vectors[j])
        assert np.degrees(np.arccos(v @ expect / np.linalg.norm(v) / np.linalg.norm(expect))) < 5.0
    t = INDEX["TORSO"]
    spine = got[t] - got[av.root]
    assert np.allclose(spine, av.rest_vectors[t], atol=1e-9)          # still leaning forward
    ratio = leg_length(avatar.positions, avatar.index) / leg_length(user.positions, user.index)
    assert not np.isclose(ratio, 1.0)
    assert np.allclose(pose.translation, [0.2 * ratio, 0, 0], atol=1e-9)


def test_retarget_with_fifteen_joint_source():
    from zzavatar_addon.core.joint_maps import OPENNI
    from zzavatar_addon.motion.sample import from_source
    user = user_rest()
    idx = np.array(OPENNI.template_index)
    frames = [from_source(OPENNI, user.positions[idx], timestamp=i / 30) for i in range(5)]
    cal = calibrate(frames)
    assert not cal.seen[INDEX["WRIST_LEFT"]]
    rt = Retargeter(trex(), cal, present=OPENNI.template_names)
    pose = rt.solve(frames[0])
    assert np.abs(rt.fk(pose) - rt.avatar.positions).max() < 1e-6
    assert np.all(np.isfinite(pose.world))


def test_facing_yaw_detector_and_mirror():
    tpl = template()
    assert abs(facing_yaw(tpl.positions)) < 1e-9
    half = qt.from_axis_angle(Y, np.pi)
    back = qt.rotate(half, tpl.positions)
    assert abs(abs(facing_yaw(back)) - np.pi) < 1e-9
    quarter = qt.rotate(qt.from_axis_angle(Y, np.radians(-40)), tpl.positions)
    assert np.isclose(facing_yaw(quarter), np.radians(40))      # turned towards +x
    det = FacingDetector()
    assert det.update(PoseSample(0, tpl.positions))
    for k in range(0, 181, 10):       # turning slowly through the side
        det.update(PoseSample(k, qt.rotate(qt.from_axis_angle(Y, np.radians(-k)), tpl.positions)))
    assert not det.facing_sensor
    for k in range(180, -1, -10):
        det.update(PoseSample(k, qt.rotate(qt.from_axis_angle(Y, np.radians(-k)), tpl.positions)))
    assert det.facing_sensor
    m = mirror_sample(PoseSample(0, quarter))
    sl, sr = INDEX["SHOULDER_LEFT"], INDEX["SHOULDER_RIGHT"]
    assert np.allclose(m.positions[sl], quarter[sr] * [-1, 1, 1])
    assert np.isclose(facing_yaw(m.positions), np.radians(-40))  # mirror image turns the other way
    assert FacingMode("follow").apply(PoseSample(0, quarter)).positions is not None


def test_facing_yaw_uses_the_pairs_it_sees():
    tpl = template()
    turned = qt.rotate(qt.from_axis_angle(Y, np.radians(-40)), tpl.positions)
    sl, sr, hl = INDEX["SHOULDER_LEFT"], INDEX["SHOULDER_RIGHT"], INDEX["HIP_LEFT"]
    hips_only = turned.copy()
    hips_only[sl] = np.nan                              # a shoulder lost: the hips decide
    assert np.isclose(facing_yaw(hips_only), np.radians(40))
    states = np.full(25, 2, np.int8)
    states[sr] = 0                                      # not tracked: its (finite) position ignored
    moved = turned.copy()
    moved[sr] += [0.0, 0.0, 5.0]
    assert np.isclose(facing_yaw(moved, states), np.radians(40))
    assert not np.isclose(facing_yaw(moved), np.radians(40))
    states[hl] = 0
    assert facing_yaw(moved, states) is None            # no left-right pair seen
    no_up = turned.copy()
    no_up[INDEX["TORSO"]] = np.nan                      # no spine: up is the sensor's y
    assert np.isclose(facing_yaw(no_up), np.radians(40))


def test_kinect_relabelling_when_turned_away_is_detected():
    tpl = template()
    det = FacingDetector()
    for k in range(0, 91, 10):
        det.update(PoseSample(k, qt.rotate(qt.from_axis_angle(Y, np.radians(-k)), tpl.positions)))
    # The sensor now labels the back-turned body as if it faced it, left and right swapped.
    for k in range(100, 181, 10):
        body = qt.rotate(qt.from_axis_angle(Y, np.radians(-k)), tpl.positions)
        swapped = mirror_sample(PoseSample(k, body)).positions * [-1, 1, 1]
        det.update(PoseSample(k, swapped))
    assert det.relabelled and not det.facing_sensor


def _kinect_turn(step=10):
    """The template turning round to its back and round again, as a Kinect reports it:
    beyond 100 degrees it labels the back-turned body as if it faced the sensor (left and
    right swapped). Returns (the true bodies, the reported samples)."""
    tpl = template()
    angles = list(range(0, 181, step)) + list(range(180, -1, -step))
    bodies, reported = [], []
    for t, k in enumerate(angles):
        body = qt.rotate(qt.from_axis_angle(Y, np.radians(-k)), tpl.positions)
        bodies.append(body)
        reported.append(PoseSample(t / 30, body[SWAP] if k > 100 else body))
    return bodies, reported


def test_facing_mode_swaps_the_labels_back_while_the_user_turns_their_back():
    bodies, reported = _kinect_turn()
    follow, mirror = FacingMode("follow"), FacingMode("mirror")
    for body, x in zip(bodies, reported):
        out = follow.apply(x)
        assert np.allclose(out.positions, body)            # the avatar turns its back too
        assert np.allclose(mirror.apply(x).positions, mirror_sample(PoseSample(0, body)).positions)
    assert follow.detector.away > 0 and not follow.detector.relabelled


def test_pipeline_live_switching_on_real_recording():
    rec = read_kinect_csv(shared_file("kinect_v2", "labanotation_joints.csv"))
    tpl = template()
    chain = FilterChain([("pos", OneEuroPositions(1.0, 0.5)), ("rot", OneEuroRotations(2.0, 0.3))])
    pipe = MotionPipeline.for_skeleton(tpl, filters=chain)
    out = []
    for i, s in enumerate(rec.samples()):
        if i == 100:
            pipe.filters.set_params("pos", min_cutoff=0.5)
        if i == 200:
            pipe.facing.set_mode("mirror")
        if i == 250:
            pipe.set_solver(ClassicSolver(tpl))
        if i == 300:
            pipe.set_solver(MotionPipeline.for_skeleton(tpl).solver)
        pose = pipe.step(s)
        assert np.all(np.isfinite(pose.world)) and np.all(np.isfinite(pose.translation))
        out.append(pose.world)
    out = np.array(out)
    assert np.allclose(np.linalg.norm(out, axis=-1), 1.0)
