"""The One Euro filter (Casiez, Roussel and Vogel, CHI 2012) for joint positions and bone rotations.

Per joint (or bone), with real time steps dt from the timestamps:
``alpha(fc) = 1 / (1 + 1 / (2 pi fc dt))``; the derivative of the signal (from the previous
filtered value) is low-passed at ``d_cutoff``; the signal at
``fc = min_cutoff + beta * |derivative|`` (Hz; the derivative's norm for 3D positions in
m/s, angular speed in rad/s for rotations, low-passed by slerp). Tracking state: inferred
joints use ``fc * inferred_scale`` (more smoothing), joints not tracked hold their last
filtered value; for rotations, bones not solved this frame hold likewise.
"""

import math

import numpy as np

from . import quaternions as qt

DEFAULT_DT = 1.0 / 30.0
# Row dot products: numpy >= 2's vecdot ufunc, else einsum.
_vdot = getattr(np, "vecdot", None) or (lambda a, b: np.einsum("...i,...i->...", a, b))
_min, _sum = np.minimum.reduce, np.add.reduce     # ndarray.min, .sum without their Python-level wrappers


def alpha(cutoff, dt):
    r = 2.0 * np.pi * cutoff * dt
    return r / (r + 1.0)


class _Euro:
    def __init__(self, min_cutoff=1.0, beta=0.0, d_cutoff=1.0, inferred_scale=0.5):
        self.min_cutoff = float(min_cutoff)
        self.beta = float(beta)
        self.d_cutoff = float(d_cutoff)
        self.inferred_scale = float(inferred_scale)
        self.reset()

    def params(self):
        return {"min_cutoff": self.min_cutoff, "beta": self.beta, "d_cutoff": self.d_cutoff,
                "inferred_scale": self.inferred_scale}

    def set_params(self, **params):
        """Change any of min_cutoff, beta, d_cutoff, inferred_scale; the state is kept."""
        for k, v in params.items():
            if k not in self.params():
                raise KeyError(f"unknown One Euro parameter '{k}'")
            setattr(self, k, float(v))

    def reset(self):
        self.x = None
        self.dx = None
        self.t = None
        self.last_output = None
        self._x_finite = False   # positions: every joint of x finite (fast path)

    def _dt(self, t):
        dt = DEFAULT_DT if self.t is None else t - self.t
        return dt if dt > 1e-6 else DEFAULT_DT


class OneEuroPositions(_Euro):
    """One Euro on (25, 3) joint positions (PoseSample in, PoseSample out)."""

    kind = "position"

    def seed(self, positions, timestamp=None):
        self.reset()
        self.x = np.array(positions, dtype=np.float64)
        self._x_finite = bool(np.isfinite(self.x).all())
        self.dx = np.zeros(len(self.x))
        self.t = timestamp
        self.last_output = self.x.copy()

    def filter(self, sample):
        x = sample.positions
        states = sample.states
        smin = int(_min(states))
        if self.x is not None and self._x_finite:
            if smin > 0 and math.isfinite(_sum(x, None)):
                return self._filter_all(sample, x, smin)
            return self._filter_all(sample, x, smin, (states > 0) & np.isfinite(x).all(-1))
        ok = (states > 0) & np.isfinite(x).all(-1)
        if self.x is None:
            self.x = np.where(ok[:, None], x, np.nan)
            self._x_finite = bool(ok.all())
            self.dx = np.zeros(len(x))
            self.t = sample.timestamp
            self.last_output = self.x.copy()
            return sample.copy(positions=self.x.copy())
        dt = self._dt(sample.timestamp)
        new = ok & ~np.isfinite(self.x).all(-1)
        prev = np.where(new[:, None], x, self.x)
        delta = x - prev
        speed = np.sqrt(np.einsum("ij,ij->i", delta, delta)) / dt
        ad = alpha(self.d_cutoff, dt)
        dx = self.dx + ad * (speed - self.dx)
        cutoff = self.min_cutoff + self.beta * dx
        cutoff = np.where(sample.states == 1, cutoff * self.inferred_scale, cutoff)
        a = alpha(cutoff, dt)
        out = prev + a[:, None] * delta
        out = np.where(ok[:, None], out, self.x)
        self.dx = np.where(ok, dx, self.dx)
        self._x_finite = bool(np.isfinite(out).all())
        self.x = out
        self.t = sample.timestamp
        self.last_output = out
        return sample.copy(positions=out.copy())


    def _filter_all(self, sample, x, smin, ok=None):
        """filter() when every joint was seen before, and every one is now (ok None) or those
        in `ok` (the others keep their output and speed): the same arithmetic, with the
        scalar factors folded (fewer numpy calls on these small arrays)."""
        dt = self._dt(sample.timestamp)
        prev = self.x
        delta = x - prev if ok is None else np.where(ok[:, None], x - prev, 0.0)
        ad = alpha(self.d_cutoff, dt)
        dx = np.sqrt(_vdot(delta, delta))
        dx *= ad / dt
        dx += (1.0 - ad) * self.dx
        k = 2.0 * math.pi * dt      # alpha(fc) = k fc / (k fc + 1), fc = min_cutoff + beta dx
        r = dx * (k * self.beta)
        r += k * self.min_cutoff
        if smin == 1 or ok is not None:
            r = np.where(sample.states == 1, r * self.inferred_scale, r)
        a = r / (r + 1.0)
        out = delta * a[:, None]
        out += prev
        self.dx = dx if ok is None else np.where(ok, dx, self.dx)
        self.x = out
        self.t = sample.timestamp
        self.last_output = out
        return sample.copy(positions=out.copy())


class OneEuroRotations(_Euro):
    """One Euro on per-bone local quaternions (SolvedPose in, SolvedPose out; world is
    recomputed by the filter chain)."""

    kind = "rotation"

    def seed(self, local, timestamp=None):
        self.reset()
        self.x = np.array(local, dtype=np.float64)
        self.dx = np.zeros(len(self.x))
        self.t = timestamp
        self.last_output = self.x.copy()

    def filter(self, pose):
        q = pose.local
        if self.x is None:
            self.seed(q, pose.timestamp)
            return pose
        dt = self._dt(pose.timestamp)
        speed = qt.angle_between(self.x, q) / dt
        ad = alpha(self.d_cutoff, dt)
        dx = self.dx + ad * (speed - self.dx)
        a = alpha(self.min_cutoff + self.beta * dx, dt)
        out = qt.slerp(self.x, q, a)
        out = qt.hemisphere_align(out, q)
        self.x, self.dx, self.t = out, dx, pose.timestamp
        self.last_output = out
        res = pose.copy()
        res.local = out.copy()
        return res
