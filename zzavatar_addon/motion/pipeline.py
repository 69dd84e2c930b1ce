"""The per-avatar motion pipeline the live session calls: facing, filters, solver, filters."""

from .batching import solve_many
from .facing import FacingMode
from .filter_chain import FilterChain
from .one_euro import OneEuroPositions
from .pose import Rig
from .solver_classic import ClassicSolver
from .solver_default import DefaultSolver


class MotionPipeline:
    """PoseSample -> SolvedPose for one avatar; solver, filters and mode change live.

    solver: an object with solve(sample) -> SolvedPose and reset() (DefaultSolver,
    ClassicSolver or Retargeter); filters: a FilterChain (empty by default)."""

    def __init__(self, solver, filters=None, facing="follow"):
        self.solver = solver
        self.rig = getattr(solver, "rig", None) or Rig(solver.skeleton)
        self.filters = filters if filters is not None else FilterChain()
        self.filters.rig = self.rig
        self.facing = FacingMode(facing)

    @classmethod
    def for_skeleton(cls, skeleton, kind="default", present=None, filters=None, facing="follow", **options):
        solver = (DefaultSolver(skeleton, present=present, **options) if kind == "default"
                  else ClassicSolver(skeleton, present=present, **options))
        return cls(solver, filters, facing)

    def set_solver(self, solver):
        """Swap the solver (filters keep their state)."""
        self.solver = solver
        self.rig = getattr(solver, "rig", None) or Rig(solver.skeleton)
        self.filters.rig = self.rig

    def step(self, sample):
        """One frame: facing mode, position filters, solver, rotation filters."""
        return self.finish(self.solver.solve(self.prepare(sample)))

    def prepare(self, sample):
        """The first half of step: facing mode and position filters."""
        return self.filters.filter_sample(self.facing.apply(sample))

    def finish(self, pose):
        """The second half of step: rotation filters."""
        return self.filters.filter_pose(pose)

    def reset(self):
        self.solver.reset()
        self.filters.reset()
        self.facing.detector.reset()


def step_many(pipelines, sample):
    """``[p.step(sample) for p in pipelines]`` for distinct pipelines (avatars following the
    same user), with the work they share done once: the prepare stage (see `prepare_many`)
    and the solvers' work in one vectorised call where it can be."""
    if len(pipelines) == 1:
        return [pipelines[0].step(sample)]
    poses = solve_many([p.solver for p in pipelines], prepare_many(pipelines, sample))
    return [p.finish(pose) for p, pose in zip(pipelines, poses)]


def prepare_many(pipelines, sample):
    """``[p.prepare(sample) for p in pipelines]`` for distinct pipelines, done once for
    pipelines in the same state with the same settings (see `_same_prepare`)."""
    if len(pipelines) == 1:
        return [pipelines[0].prepare(sample)]
    # Each pipeline takes its prepared sample from the first earlier one that prepares its
    # own and would compute the same (judged on the states before this step).
    owners = []         # (pipeline, index in pipelines) of those preparing their own
    source = []
    for i, p in enumerate(pipelines):
        j = i
        for q, k in owners:
            if _same_prepare(q, p):
                j = k
                break
        if j == i:
            owners.append((p, i))
        source.append(j)
    prepared = []
    for i, p in enumerate(pipelines):
        j = source[i]
        if j == i:
            prepared.append(p.prepare(sample))
        else:
            _copy_prepare_state(pipelines[j], p)
            prepared.append(prepared[j])
    return prepared


def _position_stages(pipeline):
    return [f for _, f in pipeline.filters.stages if f.kind == "position"]


def _same_prepare(a, b):
    """True when b's prepare (facing, then position filters) would compute exactly what
    a's does from the same sample: same facing mode and detector state, and position
    filters all One Euro with the same parameters and the same state (the very arrays: a
    filter replaces its state arrays, never writes into them). Before their first sample
    two such pipelines qualify; once one's settings change they part for good."""
    if a.facing.mode != b.facing.mode:
        return False
    da, db = a.facing.detector, b.facing.detector
    if (da.facing_sensor, da.yaw, da.relabelled, da.away_threshold, da.back_threshold) != \
            (db.facing_sensor, db.yaw, db.relabelled, db.away_threshold, db.back_threshold):
        return False
    fa, fb = _position_stages(a), _position_stages(b)
    if len(fa) != len(fb):
        return False
    for x, y in zip(fa, fb):
        if type(x) is not OneEuroPositions or type(y) is not OneEuroPositions:
            return False
        if (x.min_cutoff, x.beta, x.d_cutoff, x.inferred_scale) != (y.min_cutoff, y.beta, y.d_cutoff, y.inferred_scale):
            return False
        if not (x.x is y.x and x.dx is y.dx and x.last_output is y.last_output and x.t == y.t
                and x._x_finite == y._x_finite):
            return False
    return True


def _copy_prepare_state(a, b):
    """b's facing and position-filter state after a's prepare (what b's own would give)."""
    da, db = a.facing.detector, b.facing.detector
    db.facing_sensor, db.yaw, db.relabelled, db.seen, db.away = (da.facing_sensor, da.yaw, da.relabelled,
                                                                 da.seen, da.away)
    for x, y in zip(_position_stages(a), _position_stages(b)):
        y.x, y.dx, y.t, y.last_output, y._x_finite = x.x, x.dx, x.t, x.last_output, x._x_finite
