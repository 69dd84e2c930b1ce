"""Offline solving: a whole take (or a .zztake, .csv or .bvh file) through an avatar's pipeline, without Blender.

Runs the live session's MotionPipeline (facing, position filters, solver, rotation filters)
over every sample of one user of the take, or the solver's solve_arrays over the whole take
where that gives the same result, and resamples to one value per scene frame.
``zero_phase=True`` runs the filters offline both ways (filtfilt): position filters over the
samples forward, then over the result backward in mirrored time, before the solver; rotation
filters likewise over the solved poses. The two lags cancel, so the result is not delayed
against the unfiltered one. blender/bake.py turns the result into an Action.
"""

import copy
from pathlib import Path

import numpy as np

from ..core.errors import ZZError
from ..motion.facing import SWAP
from ..motion.filter_chain import FilterChain
from ..motion.pipeline import MotionPipeline
from ..motion.sample import PoseSample
from ..sources.factory import source_for_path
from ..sources.vmc import is_vmc_address
from ..takes import timing
from . import catalog

SOLVERS = catalog.names(catalog.SOLVERS)
PROGRESS_EVERY = 64     # samples between two progress reports
# Progress of a solve, as fractions of a bake: positions filtered (zero phase), poses solved, the take done.
FILTERED, SOLVED, DONE = 0.2, 0.7, 0.8


def motion_of(take):
    """A take-like object (timestamps, positions, states, orientations, user_ids, name) from a Take, Recording or path."""
    if isinstance(take, (str, Path)):
        if is_vmc_address(take):
            raise ZZError(f"{take} is a live VMC sender, not a file: record a take from it first "
                          "(play --record, or bake/play --seconds N)")
        path = Path(take)
        source = source_for_path(path)
        rec = source.load()
        rec.name = getattr(getattr(source, "take", None), "name", None) or path.stem
        rec.path = path
        return rec
    for key in ("timestamps", "positions", "states", "user_ids"):
        if not hasattr(take, key):
            raise ZZError(f"bake needs a take (or a .zztake, .csv or .bvh path), not {type(take).__name__}")
    return take


def _samples(motion, user_id):
    """The PoseSamples of one user (None: the take's first user), in time order."""
    idx, uid = _user_rows(motion, user_id)
    ori = getattr(motion, "orientations", None)
    return [PoseSample(motion.timestamps[i], motion.positions[i], motion.states[i],
                       None if ori is None else ori[i], uid) for i in idx]


def _mirrored(items, span, make):
    """Items reversed with timestamps mirrored (t -> span - t), so time still increases."""
    return [make(x, span - x.timestamp) for x in reversed(items)]


def _both_ways(stages, items, span, make, copy=lambda x: x):
    """Items through each filter forward, then backward over mirrored time: zero phase, no lag.
    make(item, t): a copy of the item at time t; copy: protects items a filter may change in place."""
    for f in stages:
        f.reset()
        first = [copy(f.filter(copy(x))) for x in items]
        f.reset()
        back = [copy(f.filter(x)) for x in _mirrored(first, span, make)]
        items = _mirrored(back, span, make)
    return items


def _solve_all(pipeline, samples, zero_phase, report):
    """SolvedPoses of every sample through the pipeline (the live step, or its zero-phase form)."""
    n = len(samples)
    if not zero_phase:
        poses = []
        for i, s in enumerate(samples):
            poses.append(pipeline.step(s))
            if i % PROGRESS_EVERY == 0:
                report(DONE * i / n)
        return poses
    filters = pipeline.filters
    span = samples[0].timestamp + samples[-1].timestamp
    faced = [pipeline.facing.apply(s) for s in samples]
    positions = [f for _, f in filters.stages if f.kind == "position"]
    rotations = [f for _, f in filters.stages if f.kind == "rotation"]
    faced = _both_ways(positions, faced, span, lambda s, t: s.copy(timestamp=t))
    report(FILTERED)
    poses = []
    for i, s in enumerate(faced):
        poses.append(pipeline.solver.solve(s).copy())
        if i % PROGRESS_EVERY == 0:
            report(FILTERED + (SOLVED - FILTERED) * i / n)

    def with_time(p, t):
        out = p.copy()
        out.timestamp = t
        return out

    poses = _both_ways(rotations, poses, span, with_time, copy=lambda p: p.copy())
    if rotations and filters.rig is not None:
        for p in poses:
            p.world = filters.rig.world_from_local(p.local)
    report(DONE)
    return poses


def _user_rows(motion, user_id):
    """Row indices of one user (None: the take's first user) and its id."""
    users = np.asarray(motion.user_ids)
    if len(users) == 0:
        raise ZZError("the take has no samples", getattr(motion, "path", None))
    uid = int(users[0]) if user_id is None else int(user_id)
    idx = np.flatnonzero(users == uid)
    if len(idx) == 0:
        raise ZZError(f"the take has no samples of user {uid} (users: "
                      f"{', '.join(str(u) for u in sorted(set(users.tolist())))})",
                      getattr(motion, "path", None))
    return idx, uid


def _array_ready(pipeline):
    """True when the whole take can go through the solver's solve_arrays: a default or classic
    solver on template joints and no rotation filters (they have no array form)."""
    solver = pipeline.solver
    return (getattr(solver, "name", None) in SOLVERS and hasattr(solver, "solve_arrays")
            and getattr(solver, "template_order", None) is not None
            and not any(f.kind == "rotation" for _, f in pipeline.filters.stages))


def _mirror_arrays(positions, states, orientations):
    """facing.mirror_sample over a whole take: x reflected, left and right joints swapped."""
    p = positions[:, SWAP].copy()
    p[..., 0] *= -1.0
    o = None
    if orientations is not None:
        o = orientations[:, SWAP].copy()
        o[..., 2:] *= -1.0
    return p, states[:, SWAP].copy(), o


def _relabel_arrays(detector, times, positions, states, orientations, uid):
    """facing.relabel_sample on the rows the detector, fed every sample in order, finds relabelled."""
    flags = np.zeros(len(times), bool)
    for i in range(len(times)):
        detector.update(PoseSample.of_arrays(float(times[i]), positions[i], states[i], None, uid))
        flags[i] = detector.relabelled
    if not flags.any():
        return positions, states, orientations
    positions, states = positions.copy(), states.copy()
    positions[flags] = positions[flags][:, SWAP]
    states[flags] = states[flags][:, SWAP]
    if orientations is not None:
        orientations = orientations.copy()
        orientations[flags] = np.nan
    return positions, states, orientations


def _solve_arrays(pipeline, motion, user_id, zero_phase, report):
    """Times (N,), local rotations (N, J, 4) and translations (N, 3) of the take through the
    pipeline, by the solver's solve_arrays over the whole take (see _array_ready).

    The same as stepping the pipeline per sample: the facing detector runs over the samples
    in order and the rows it finds relabelled get their labels swapped back, the facing mode
    is applied to the arrays, position filters run per sample (live, or both ways for zero
    phase) when there are any."""
    idx, uid = _user_rows(motion, user_id)
    times = np.asarray(motion.timestamps, dtype=np.float64)[idx]
    positions = np.asarray(motion.positions, dtype=np.float64)[idx].reshape(len(idx), -1, 3)
    states = np.asarray(motion.states)[idx].astype(np.int8)
    ori = getattr(motion, "orientations", None)
    ori = None if ori is None else np.asarray(ori, dtype=np.float64)[idx].reshape(len(idx), -1, 4)
    positions, states, ori = _relabel_arrays(pipeline.facing.detector, times, positions, states, ori, uid)
    if pipeline.facing.mode == "mirror":
        positions, states, ori = _mirror_arrays(positions, states, ori)
    stages = [f for _, f in pipeline.filters.stages if f.kind == "position"]
    if stages:
        samples = [PoseSample(times[i], positions[i], states[i], None if ori is None else ori[i], uid)
                   for i in range(len(idx))]
        if zero_phase:
            samples = _both_ways(stages, samples, times[0] + times[-1], lambda x, t: x.copy(timestamp=t))
        else:
            for k, x in enumerate(samples):
                for f in stages:
                    x = f.filter(x)
                samples[k] = x
        positions = np.array([x.positions for x in samples])
        states = np.array([x.states for x in samples])
        ori = None if ori is None else np.array([x.orientations for x in samples])
    report(FILTERED)
    solver = pipeline.solver
    order = solver.template_order
    p, st = positions[:, order], states[:, order]
    if solver.name == "classic":
        out = solver.solve_arrays(p, st, times)
    else:
        out = solver.solve_arrays(p, st, None if ori is None else ori[:, order], times)
    report(DONE)
    return times, out["local"], out["translation"]


def make_pipeline(skeleton, solver=catalog.DEFAULT_SOLVER, filters=None, facing=catalog.DEFAULT_FACING):
    """A fresh pipeline for the skeleton: a MotionPipeline given is reset and used; else a solver
    name with a FilterChain (copied: the caller's keeps its state) or None."""
    if isinstance(solver, MotionPipeline):
        solver.reset()
        return solver
    if solver not in SOLVERS:
        raise ZZError(f"solver must be one of {', '.join(SOLVERS)}, not '{solver}'")
    chain = FilterChain() if filters is None else copy.deepcopy(filters)
    if not isinstance(chain, FilterChain):
        raise ZZError("filters must be a FilterChain or None")
    chain.reset()
    return MotionPipeline.for_skeleton(skeleton, kind=solver, filters=chain, facing=facing)


def solve_take(take, skeleton, *, solver=catalog.DEFAULT_SOLVER, filters=None, zero_phase=False, user_id=None,
               facing=catalog.DEFAULT_FACING, progress=None, per_sample=False):
    """Timestamps (N,), local rotations (N, J, 4) and root translations (N, 3) of one user of a take
    (a Take, Recording or .zztake/.csv/.bvh path) solved on a skeleton, in its joint order.

    The whole take goes through the solver's solve_arrays when the pipeline allows (default or
    classic solver, no rotation filters); otherwise, or with per_sample=True, the pipeline is
    stepped sample by sample as the live session does. Both give the same values (tested).
    progress(fraction) is called from 0 to DONE."""
    motion = motion_of(take)
    report = progress or (lambda fraction: None)
    pipeline = make_pipeline(skeleton, solver, filters, facing)
    if per_sample or not _array_ready(pipeline):
        samples = _samples(motion, user_id)
        poses = _solve_all(pipeline, samples, zero_phase, report)
        return (np.array([s.timestamp for s in samples]), np.array([p.local for p in poses]),
                np.array([p.translation for p in poses]))
    return _solve_arrays(pipeline, motion, user_id, zero_phase, report)


def on_frames(times, quats, locations, rate, start, frame_range=None):
    """Per-sample values resampled to one per scene frame over the take: frames (F,), quaternions
    and locations. frame_range=(a, b): only the frames from a to b (a punch-in), which the take must reach."""
    frames, ftimes = timing.frame_grid(times, rate, start)
    q = timing.resample_quaternions(times, quats, ftimes)
    loc = timing.resample(times, locations, ftimes)
    if frame_range is not None:
        a, b = frame_range
        keep = (frames >= a) & (frames <= b)
        if not keep.any():
            raise ZZError(f"the take (frames {frames[0]}..{frames[-1]}) does not reach the punch-in range {a}..{b}")
        frames, q, loc = frames[keep], q[keep], loc[keep]
    return frames, q, loc
