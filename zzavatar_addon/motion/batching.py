"""Which plan a frame takes: each solver's cache of fast plans, and solving several avatars at once.

`solve_many` is the live session's call for avatars following one user (through
pipeline.step_many): one FastPlan for all of them when every solver is a DefaultSolver
whose frame qualifies, else each solver's own `solve`.
"""

import math

import numpy as np

from .solver_plan import FastPlan

_min, _sum = np.minimum.reduce, np.add.reduce      # ndarray.min, .sum without their Python-level wrappers

MAX_PLANS = 16                  # plans kept per solver; one more clears them all
MAX_HELD = 64                   # patterns of joints seen whose held bones are remembered
PENDING_PATTERNS = 2            # patterns of joints not seen remembered until they repeat (see PlanCache)


class PlanCache:
    """A solver's plans by key: at most MAX_PLANS (one more clears them all). A plan for a
    pattern of joints not seen (held) is built only when that pattern was asked for before,
    among the last PENDING_PATTERNS asked without a plan (a batched attempt and its
    per-solver fallback ask for different keys in one frame). A joint lost once goes through
    the general code (building a plan costs about as much, and would push useful plans out);
    a lost joint that stays lost, or comes back lost, gets its plan."""

    def __init__(self):
        self._plans = {}
        self._pending = ()
        self.held = {}      # (plan key, joints seen) -> each solver's held bones (see solve_many)

    def __deepcopy__(self, memo):
        return PlanCache()      # a copied solver builds plans of its own (a plan's buffers are its alone)

    def __len__(self):
        return len(self._plans)

    def __iter__(self):
        return iter(list(self._plans.values()))

    def peek(self, key):
        """The plan for key, or None (nothing built)."""
        return self._plans.get(key)

    def get(self, key, build, held=False):
        """The plan for key, made by build() when missing; None for a held pattern not due yet."""
        plan = self._plans.get(key)
        if plan is None and (not held or self._due(key)):
            if len(self._plans) > MAX_PLANS:
                self._plans.clear()
                self.held.clear()
            plan = self._plans[key] = build()
        return plan

    def _due(self, key):
        due = key in self._pending
        if not due:
            self._pending = self._pending[1 - PENDING_PATTERNS:] + (key,)
        return due


def solve_many(solvers, samples):
    """Solve one PoseSample per solver (each solver's own state; distinct solvers), in one
    vectorised pass when every solver is a DefaultSolver on template joints whose frame
    takes the fast path (duck-typed: `ready_to_batch`); else one by one. Returns the SolvedPoses, the same as
    ``[s.solve(x) for s, x in zip(solvers, samples)]`` to rounding."""
    count = len(solvers)
    if count > 1:
        first = samples[0]
        shared = True       # one sample for all: one set of rows
        key = []
        for s, x in zip(solvers, samples):
            # the per-solver conditions of the fast path (the joints' own are checked stacked)
            ready = getattr(s, "ready_to_batch", None)
            if ready is None or s.template_order is None or not ready(x.positions, x.states, x.orientations):
                break
            shared = shared and x is first
            key.append((id(s), s.layout.version, s.max_twist_step, s.flip_guard))
        else:
            key = (shared, *key)
            owner = solvers[0]
            joints = len(first.positions)
            row_count = joints if shared else joints * count

            def rows():
                return [s.template_order + (0 if shared else k * joints) for k, s in enumerate(solvers)]

            plan = owner.plans.peek(key)
            if plan is None and len(set(map(id, solvers))) == count:
                plan = owner.plans.get(key, lambda: FastPlan(solvers, rows(), row_count))
            if plan is not None:
                if shared:
                    positions, states = first.positions, first.states
                else:
                    positions = np.concatenate([x.positions for x in samples])
                    states = np.concatenate([x.states for x in samples])
                if not (_min(states) >= plan.min_state and math.isfinite(_sum(positions, None)) if plan.need_all
                        else (np.isfinite(positions.take(plan.need, 0)).all()
                              and (states.take(plan.need) >= plan.need_min).all())):
                    # some joints not seen: the bones they observe are held, in a plan of their own
                    held_rows = rows()
                    seen = (key, ((states >= owner.min_state) & np.isfinite(positions).all(-1)).tobytes())
                    memo = owner.plans.held
                    held = memo.get(seen) if all(s.min_state == owner.min_state for s in solvers) else None
                    if held is None:
                        held = [s.held_bones(positions, states, r) for s, r in zip(solvers, held_rows)]
                        if len(memo) >= MAX_HELD:
                            memo.clear()
                        memo[seen] = held
                    plan = None if any(h is None for h in held) else owner.plans.get(
                        (*key, *(h.tobytes() for h in held)),
                        lambda: FastPlan(solvers, held_rows, row_count, held), held=True)
                if plan is not None:
                    poses = plan.solve(solvers, positions, [x.timestamp for x in samples])
                    if poses is not None:
                        return poses
    return [s.solve(x) for s, x in zip(solvers, samples)]
