"""The default solver's fast path and batched solve agree with its general code, and run:
each test checks through the solvers' public counters (fast_frames, general_frames) and
the plans' (FastPlan.frames, .count) that the frames it compares took the path it means."""

import numpy as np
import pytest

from zzavatar_addon.core.bvh_format import read_bvh
from zzavatar_addon.core.skeleton import template
from zzavatar_addon.motion.bvh_motion import positions_from_bvh, skeleton_from_bvh
from zzavatar_addon.motion.facing import facing_yaw
from zzavatar_addon.motion.kinect_csv import read_kinect_csv
from zzavatar_addon.motion.one_euro import OneEuroPositions
from zzavatar_addon.motion.pipeline import MotionPipeline, step_many
from zzavatar_addon.motion.sample import PoseSample
from zzavatar_addon.motion.batching import solve_many
from zzavatar_addon.motion.solver_default import DefaultSolver

from ..conftest import shared_file
from .synth import smooth_motion

KEYS = ("local", "world", "translation", "body")


class General(DefaultSolver):
    """The general code only."""

    def fast_ready(self, *args):
        super().fast_ready(*args)
        return False

    def ready_to_batch(self, *args):
        super().ready_to_batch(*args)
        return False


def _same(a, b, tol=1e-12):
    for k in KEYS:
        assert np.abs(getattr(a, k) - getattr(b, k)).max() < tol, k
    assert np.array_equal(a.solved, b.solved)


def _batched(solver, count):
    """Frames solved by a plan of `count` solvers among this solver's plans (it owns the batch's)."""
    return sum(p.frames for p in solver.plans if p.count == count)


def _only_general(*solvers):
    for s in solvers:
        assert s.fast_frames == 0 and s.general_frames > 0


def test_fast_path_matches_general_code_on_kinect_recording():
    rec = read_kinect_csv(shared_file("kinect_v2", "labanotation_joints.csv"))
    fast, slow = DefaultSolver(template()), General(template())
    for s in rec.samples():
        _same(fast.solve(s), slow.solve(s))
    assert fast.fast_frames > 0.9 * len(rec)
    assert fast.fast_frames + fast.general_frames == len(rec)
    _only_general(slow)


@pytest.mark.parametrize("name", ["cmu_01_01.bvh", "pymo_walk.bvh"])
def test_fast_path_matches_general_code_on_bvh_with_holes(name):
    bvh = read_bvh(shared_file("bvh", name))
    sk, p = skeleton_from_bvh(bvh), positions_from_bvh(bvh)[:400]
    p = p.copy()
    p[100:140, 5] = np.nan          # a joint lost for a while: general code, then back
    fast, slow = DefaultSolver(sk), General(sk)
    for i in range(len(p)):
        _same(fast.solve_frame(p[i]), slow.solve_frame(p[i]))
    assert fast.fast_frames > 0.8 * len(p) and fast.general_frames >= 2     # the first frame, the hole
    _only_general(slow)


def test_solve_many_matches_one_by_one():
    rng = np.random.default_rng(11)
    p, _, _ = smooth_motion(rng, 60)
    options = [{}, {"max_twist_step": 0.2}, {"flip_guard": False, "max_twist_step": np.inf}]
    many = [DefaultSolver(template(), **o) for o in options]
    alone = [General(template(), **o) for o in options]
    for i in range(len(p)):
        states = np.full(25, 2, np.int8)
        if i in (20, 21):
            states[7] = 0                # a frame the batch hands to the general code
        samples = [PoseSample(i / 30, p[i] + 0.01 * k, states) for k in range(len(many))]
        for a, b in zip(solve_many(many, samples), [s.solve(x) for s, x in zip(alone, samples)]):
            _same(a, b)
    assert _batched(many[0], 3) > 40
    assert all(s.fast_frames == many[0].fast_frames for s in many)
    _only_general(*alone)


def test_step_many_matches_step():
    rng = np.random.default_rng(12)
    p, _, _ = smooth_motion(rng, 40)

    def pipe():
        from zzavatar_addon.motion.filter_chain import FilterChain
        return MotionPipeline.for_skeleton(template(), filters=FilterChain([("e", OneEuroPositions(1.0, 0.5))]))

    many, alone = [pipe(), pipe(), pipe()], [pipe(), pipe(), pipe()]
    shared = []
    import zzavatar_addon.motion.pipeline as pl
    orig = pl._same_prepare

    def counted(a, b):
        shared.append(orig(a, b))
        return shared[-1]

    pl._same_prepare = counted
    try:
        for i in range(len(p)):
            if i == 20:   # one avatar's filter changed live: it parts from the others
                for group in (many, alone):
                    group[1].filters.set_params("e", beta=2.0)
            s = PoseSample(i / 30, p[i])
            for a, b in zip(step_many(many, s), [x.step(s) for x in alone]):
                _same(a, b)
    finally:
        pl._same_prepare = orig
    assert any(shared) and not all(shared)


def test_facing_yaw_plain_floats_match_numpy():
    rng = np.random.default_rng(13)
    from zzavatar_addon.core.skeleton import INDEX
    for _ in range(200):
        p = rng.normal(size=(25, 3))
        st = rng.integers(0, 3, 25)
        ok = (st > 0) & np.isfinite(p).all(-1)
        pairs = [(INDEX[a], INDEX[b]) for a, b in (("SHOULDER_LEFT", "SHOULDER_RIGHT"), ("HIP_LEFT", "HIP_RIGHT"))
                 if ok[INDEX[a]] and ok[INDEX[b]]]
        got = facing_yaw(p, st)
        if not pairs:
            assert got is None
            continue
        lat = sum(p[a] - p[b] for a, b in pairs)
        w, t = INDEX["WAIST"], INDEX["TORSO"]
        up = p[t] - p[w] if ok[w] and ok[t] else np.array([0.0, 1.0, 0.0])
        fwd = np.cross(lat, up)
        assert abs(got - np.arctan2(fwd[0], -fwd[2])) < 1e-12


class GeneralEuro(OneEuroPositions):
    """One Euro positions without the all-seen shortcut."""

    def _filter_all(self, sample, x, smin, ok=None):
        self._x_finite = False
        try:
            return self.filter(sample)
        finally:
            self._x_finite = bool(np.isfinite(self.x).all())


@pytest.mark.parametrize("which", ["kinect_v2", "sample_take", "some_unseen"])
def test_one_euro_positions_all_seen_shortcut_matches(which, monkeypatch):
    if which == "kinect_v2":
        samples = read_kinect_csv(shared_file("kinect_v2", "labanotation_joints.csv")).samples()
    else:
        from zzavatar_addon.takes.format import read_take
        from ..conftest import SAMPLES
        take = read_take(SAMPLES / "takes" / "sample_take.zztake")
        samples = [PoseSample(t, p, s) for t, p, s in zip(take.timestamps, take.positions, take.states)]
    if which == "some_unseen":        # the feet not tracked in runs of frames, a hand's position lost
        from zzavatar_addon.core.skeleton import INDEX
        for k, s in enumerate(samples):
            if k % 7 < 3:
                s.states[[INDEX["FOOT_LEFT"], INDEX["FOOT_RIGHT"]]] = 0
            if k % 11 == 5:
                s.positions[INDEX["HAND_LEFT"]] = np.nan
    fast, slow = OneEuroPositions(1.0, 0.5), GeneralEuro(1.0, 0.5)
    shortcut = []
    orig = OneEuroPositions._filter_all
    monkeypatch.setattr(OneEuroPositions, "_filter_all",
                        lambda self, *a: (shortcut.append(1), orig(self, *a))[1])
    for s in samples:
        a, b = fast.filter(s), slow.filter(s)
        assert np.array_equal(np.isnan(a.positions), np.isnan(b.positions))
        ok = np.isfinite(a.positions)
        assert np.abs(a.positions[ok] - b.positions[ok]).max() < 1e-12
    if which != "kinect_v2":
        assert len(shortcut) > len(samples) // 2


def test_solve_many_one_shared_sample_matches_one_by_one():
    """Avatars following one user get the very same sample: one set of input rows; a joint
    lost (non-finite) or not tracked hands the frame to the general code."""
    rng = np.random.default_rng(14)
    p, _, _ = smooth_motion(rng, 60)
    options = [{}, {"max_twist_step": 0.2}]
    many = [DefaultSolver(template(), **o) for o in options]
    alone = [General(template(), **o) for o in options]
    for i in range(len(p)):
        pos, states = p[i].copy(), np.full(25, 2, np.int8)
        if i in (20, 21):
            pos[9] = np.nan
        if i == 30:
            states[4] = 0
        x = PoseSample(i / 30, pos, states)
        for a, b in zip(solve_many(many, [x, x]), [s.solve(x) for s in alone]):
            _same(a, b)
    assert _batched(many[0], 2) > 40
    _only_general(*alone)


def _take_samples():
    from zzavatar_addon.takes.format import read_take
    from ..conftest import SAMPLES
    take = read_take(SAMPLES / "takes" / "sample_take.zztake")
    return [PoseSample(t, p, s) for t, p, s in zip(take.timestamps, take.positions, take.states)]


def test_frames_with_joints_not_seen_take_the_fast_path_holding_their_bones():
    """The sample take loses joints now and then (state 0): the bones those joints observe
    keep their local rotation, in a fast plan of their own, the same as the general code."""
    samples = _take_samples()
    lost = [i for i, s in enumerate(samples) if (s.states == 0).any()]
    assert len(lost) > 10
    fast, slow = DefaultSolver(template()), General(template())
    pair, alone = [DefaultSolver(template()), DefaultSolver(template(), max_twist_step=0.2)], \
        [General(template()), General(template(), max_twist_step=0.2)]
    for i, s in enumerate(samples):
        a = fast.solve(s)
        _same(a, slow.solve(s))
        for x, y in zip(solve_many(pair, [s, s]), [g.solve(s) for g in alone]):
            _same(x, y)
        if i in lost:
            assert not a.solved.all()
    # Every frame takes the fast path but the first ones (fresh bones) and the first frame of
    # each new pattern of joints not seen (its plan is built when the pattern repeats).
    patterns = [tuple(np.flatnonzero(s.states == 0)) for s in samples]
    starts = sum(1 for i in range(1, len(samples)) if patterns[i] and patterns[i] != patterns[i - 1])
    assert fast.fast_frames >= len(samples) - starts - 2
    # the pair: the general code only on those frames too (a batched attempt and its
    # per-solver fallback used to take turns at the plan cache, never building the plan)
    general = sum(p.general_frames for p in pair)
    assert general <= 2 * (starts + 2), (general, starts)
    assert _batched(pair[0], 2) >= len(samples) - starts - 2
    assert sum(1 for i in lost if patterns[i] == patterns[i - 1]) > 10
    _only_general(slow, *alone)


@pytest.mark.parametrize("source", ["template", "cmu_01_01.bvh", "pymo_walk.bvh"])
def test_locals_compose_to_the_worlds(source):
    """Locals (what the armature is given) reproduce the world rotations, on the fast and the
    general code, also for root-level bones the source cannot observe (CMU's zero-length
    LHipJoint, RHipJoint, LowerBack), with joints lost for a while."""
    from zzavatar_addon.motion.pose import Rig
    if source == "template":
        sk = template()
        frames = [s.positions for s in _take_samples()[:200]]
    else:
        bvh = read_bvh(shared_file("bvh", source))
        sk, frames = skeleton_from_bvh(bvh), positions_from_bvh(bvh)[:300].copy()
        frames[100:140, 5] = np.nan
    rig = Rig(sk)
    bones = rig.has_bone
    for solver in (DefaultSolver(sk), General(sk)):
        for p in frames:
            pose = solver.solve_frame(p)
            composed = rig.world_from_local(pose.local)
            assert np.abs(np.abs(np.sum(composed[bones] * pose.world[bones], 1)) - 1).max() < 1e-9
        if type(solver) is General:
            _only_general(solver)
        else:
            assert solver.fast_frames > len(frames) // 2


def test_fast_path_flip_guard_and_held_bones_match_general_code():
    """Fast swings (the flip guard binds) and joints lost for a stretch (their bones held),
    two avatars with different twist limits solved together."""
    rng = np.random.default_rng(3)
    base = template().positions.astype(np.float64)
    options = ({}, {"max_twist_step": 0.05, "flip_guard": False})
    many = [DefaultSolver(template(), **o) for o in options]
    alone = [General(template(), **o) for o in options]
    a = 0.0
    for i in range(120):
        p = base.copy()
        a += 1.1 if 80 <= i < 100 else 0.1              # the left forearm swings 6, then 63 degrees a frame
        d = np.array([np.cos(a), np.sin(a), 0.3 * np.sin(2 * a)])
        p[6] = p[5] + 0.25 * d / np.linalg.norm(d)
        p[7] = p[6] + 0.08 * d / np.linalg.norm(d)
        p += rng.normal(0, 0.002, p.shape)
        states = np.full(25, 2, np.int8)
        if 40 <= i < 70:
            states[[9, 10]] = 0                         # the right elbow and wrist lost
        x = PoseSample(i / 30.0, p, states)
        for got, ref in zip(solve_many(many, [x, x]), [s.solve(x) for s in alone]):
            _same(got, ref)
    assert _batched(many[0], 2) > 100
    _only_general(*alone)


def test_handed_out_arrays_never_change():
    """Poses and filtered samples are never written after they are handed out: keep 150
    frames' results, solve 150 more, and the kept ones are as they were."""
    from zzavatar_addon.motion.filter_chain import FilterChain
    samples = _take_samples()
    pipes = [MotionPipeline.for_skeleton(template(), filters=FilterChain([("euro", OneEuroPositions(1.0, 0.5))]))
             for _ in range(2)]
    kept = [step_many(pipes, s) for s in samples[:150]]
    values = [[(p.local.copy(), p.world.copy(), p.translation.copy()) for p in poses] for poses in kept]
    for s in samples[150:] + samples[:150]:
        step_many(pipes, s)
    assert _batched(pipes[0].solver, 2) > 250
    for poses, vals in zip(kept, values):
        for p, (lo, wo, tr) in zip(poses, vals):
            assert np.array_equal(p.local, lo) and np.array_equal(p.world, wo) and np.array_equal(p.translation, tr)


def test_a_copied_solver_solves_as_the_original():
    """A deep copy (as a bake copies a live pipeline) gets plans of its own: its frames equal
    the original's and neither writes into the other's buffers."""
    import copy
    samples = _take_samples()
    a = DefaultSolver(template())
    for s in samples[:60]:
        a.solve(s)
    b = copy.deepcopy(a)
    assert len(b.plans) == 0 < len(a.plans)
    before = b.fast_frames
    for s in samples[60:120]:
        _same(a.solve(s), b.solve(s), tol=1e-15)
    assert b.fast_frames - before > 50
