import numpy as np
import pytest

from zzavatar_addon.core.skeleton import template
from zzavatar_addon.motion import quaternions as qt
from zzavatar_addon.motion.average_filter import ReportAverage
from zzavatar_addon.motion.delta_threshold import DeltaThreshold
from zzavatar_addon.motion.filter_chain import FilterChain
from zzavatar_addon.motion.holt_filter import KinectHoltFilter
from zzavatar_addon.motion.one_euro import OneEuroPositions, OneEuroRotations
from zzavatar_addon.motion.pose import Rig, SolvedPose
from zzavatar_addon.motion.sample import PoseSample
from zzavatar_addon.core.errors import ZZError


def samples(values, dt=1 / 30, states=None):
    out = []
    for i, v in enumerate(values):
        p = np.zeros((25, 3))
        p[:, 0] = v
        out.append(PoseSample(i * dt, p, states))
    return out


def run(flt, values, **kw):
    return np.array([flt.filter(s).positions[0, 0] for s in samples(values, **kw)])


def test_report_average_figure9():
    x = [3.0, 6.0, 9.0, 0.0, 0.0, 0.0, 12.0, 12.0, 12.0]
    out = run(ReportAverage(3), x)
    # Raw passes until the first block; then lerp(6, 6), ... over 3 steps per block.
    assert np.allclose(out[:2], [3.0, 6.0])
    assert np.allclose(out[2:5], [6.0, 6.0, 6.0])
    assert np.allclose(out[5:8], [4.0, 2.0, 0.0])
    assert np.allclose(out[8], 4.0)
    lit = run(ReportAverage(3, integer_division=True), x)
    assert np.allclose(lit[5:8], [6.0, 6.0, 0.0])    # Java int i/nbEch: depart, depart, arrivee


def test_report_average_holds_untracked_joints():
    f = ReportAverage(3)
    st = np.full(25, 2, np.int8)
    a = samples([1.0, 1.0, 1.0])
    bad = samples([100.0], states=np.where(np.arange(25) == 0, 0, 2).astype(np.int8))[0]
    for s in a:
        f.filter(s)
    for s in (bad, bad, bad):
        out = f.filter(s)
    assert out.positions[0, 0] == 1.0          # the untracked joint kept its last position
    assert np.isclose(out.positions[1, 0], 1.0 + 99.0 / 3)   # tracked ones move on
    assert np.all(st == 2)


def test_one_euro_constant_step_and_beta():
    f = OneEuroPositions(min_cutoff=1.0, beta=0.0)
    assert np.allclose(run(f, [0.5] * 10), 0.5)
    step = [0.0] * 5 + [1.0] * 60
    slow = run(OneEuroPositions(min_cutoff=1.0, beta=0.0), step)
    fast = run(OneEuroPositions(min_cutoff=1.0, beta=5.0), step)
    assert 0 < slow[6] < fast[6] < 1.0
    assert abs(slow[-1] - 1.0) < 0.01
    # Exact first-order low-pass when beta is 0: alpha = r / (r + 1), r = 2 pi fc dt.
    r = 2 * np.pi * 1.0 / 30
    assert np.isclose(slow[5], r / (r + 1))


def test_one_euro_uses_real_timestamps_and_states():
    a = run(OneEuroPositions(1.0), [0.0, 1.0], dt=1 / 30)
    b = run(OneEuroPositions(1.0), [0.0, 1.0], dt=1 / 10)
    assert b[1] > a[1]
    st = np.full(25, 1, np.int8)
    inferred = run(OneEuroPositions(1.0, inferred_scale=0.5), [0.0, 1.0], states=st)
    assert inferred[1] < a[1]
    f = OneEuroPositions(1.0)
    f.filter(samples([0.0])[0])
    lost = samples([50.0], states=np.zeros(25, np.int8))[0]
    lost.timestamp = 1 / 30
    assert f.filter(lost).positions[0, 0] == 0.0


def test_one_euro_rotations():
    rig = Rig(template())
    f = OneEuroRotations(min_cutoff=1.0, beta=0.0)
    target = qt.from_axis_angle(np.array([0, 0, 1.0]), 1.0)
    out = None
    for i in range(200):
        local = qt.identity(25) if i == 0 else np.tile(target, (25, 1))
        pose = SolvedPose(local, rig.world_from_local(local), np.zeros(3), np.ones(25, bool), None, i / 30)
        out = f.filter(pose)
        if i == 1:
            r = 2 * np.pi / 30
            assert np.isclose(qt.angle(out.local[3]), r / (r + 1), atol=1e-9)
    assert qt.angle_between(out.local[3], target) < 1e-3


def test_holt_double_exponential():
    f = KinectHoltFilter(smoothing=0.5, correction=0.5, prediction=0.5, jitter_radius=0.05,
                         max_deviation_radius=0.04)
    assert np.allclose(run(f, [1.0] * 10), 1.0)
    # Small noise inside the jitter radius is pulled towards the filtered value.
    f = KinectHoltFilter()
    out = run(f, [1.0, 1.0, 1.0, 1.01])
    assert 1.0 < out[3] < 1.005
    # Never further than the maximum deviation radius from the raw position.
    ramp = np.linspace(0, 3, 60)
    out = run(KinectHoltFilter(smoothing=0.9, max_deviation_radius=0.04), ramp)
    assert np.all(np.abs(out - ramp) <= 0.04 + 1e-12)
    # The trend term tracks a ramp without steady lag; prediction leads it by prediction steps.
    slope = ramp[1] - ramp[0]
    lo = run(KinectHoltFilter(smoothing=0.7, prediction=0.0, max_deviation_radius=1.0), ramp)
    hi = run(KinectHoltFilter(smoothing=0.7, prediction=1.0, max_deviation_radius=1.0), ramp)
    assert abs(lo[-1] - ramp[-1]) < 1e-3 * slope * 10
    assert abs(hi[-1] - ramp[-1] - slope) < 1e-3 * slope * 10


def test_delta_threshold_uses_rotation_distance():
    rig = Rig(template())
    f = DeltaThreshold(0.3)

    def pose(angle):
        q = np.tile(qt.from_axis_angle(np.array([0, 0, 1.0]), angle), (25, 1))
        return SolvedPose(q, q.copy(), np.zeros(3), np.ones(25, bool))

    assert np.isclose(qt.angle(f.filter(pose(0.5)).local[2]), 0.5)
    assert np.isclose(qt.angle(f.filter(pose(0.6)).local[2]), 0.5)
    # The sign flip the classic test misses is a 1 rad move here.
    out = f.filter(pose(-0.5))
    assert np.isclose(qt.twist_angle(out.local[2], np.array([0, 0, 1.0])), -0.5)


def test_chain_live_changes_keep_state():
    chain = FilterChain([("smooth", OneEuroPositions(1.0)), ("holt", KinectHoltFilter())],
                        rig=Rig(template()))
    for s in samples(np.linspace(0, 1, 20)):
        last = chain.filter_sample(s)
    euro = chain["smooth"]
    chain.set_params("smooth", min_cutoff=3.0, beta=0.1)
    assert chain["smooth"] is euro and euro.min_cutoff == 3.0 and euro.x is not None
    prev = chain["holt"].last_output.copy()
    chain.replace("holt", ReportAverage(3))
    nxt = chain.filter_sample(samples([1.0])[0].copy(timestamp=20 / 30))
    assert np.abs(nxt.positions - prev).max() < 0.05       # no jump, no restart from zero
    with pytest.raises(ZZError):
        chain.set_params("nope", beta=1)
    with pytest.raises(KeyError):
        chain.set_params("smooth", bogus=1)
    chain.add("delta", DeltaThreshold(0.1))
    assert chain.names() == ["smooth", "holt", "delta"]
