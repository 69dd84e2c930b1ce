"""The compiled kernel: built and loaded where a compiler is, used by the live path, equal to
the numpy code, checked on first use, and never handing out an array it writes again."""

import copy
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from zzavatar_addon import native
from zzavatar_addon.core.skeleton import template
from zzavatar_addon.motion import solver_default
from zzavatar_addon.motion.filter_chain import FilterChain
from zzavatar_addon.motion.kinect_csv import read_kinect_csv
from zzavatar_addon.motion.one_euro import OneEuroPositions
from zzavatar_addon.motion.pipeline import MotionPipeline, step_many
from zzavatar_addon.motion.sample import PoseSample
from zzavatar_addon.motion.solver_default import DefaultSolver, solve_many
from zzavatar_addon.takes.format import read_take

from ..conftest import REPO, SAMPLES
from ._data import shared

needs_kernel = pytest.mark.skipif(native.LIB is None, reason=f"the compiled kernel is {native.STATUS}")


def _take_samples():
    take = read_take(SAMPLES / "takes" / "sample_take.zztake")
    return [PoseSample(t, p, s) for t, p, s in zip(take.timestamps, take.positions, take.states)]


def _with(on, fn):
    old = native.use(on)
    try:
        return fn()
    finally:
        native.use(old)


def test_kernel_is_built_where_there_is_a_compiler():
    """`make test` builds the kernel first: with a C compiler on the machine it must load."""
    if not any(shutil.which(c) for c in (os.environ.get("CC") or "cc", "gcc", "clang")):
        pytest.skip("no C compiler on this machine: the numpy code is used")
    if os.environ.get("ZZAVATAR_NATIVE") == "0":
        pytest.skip("disabled by ZZAVATAR_NATIVE=0")
    assert native.LIB is not None, f"{native.STATUS}: run scripts/build_kernel.py (make does)"


def test_platform_tags_follow_the_manifest():
    assert native.platform_tag("linux", "x86_64") == "linux-x64"
    assert native.platform_tag("win32", "AMD64") == "windows-x64"
    assert native.platform_tag("darwin", "arm64") == "macos-arm64"
    assert native.platform_tag("darwin", "x86_64") == "macos-x64"
    assert native.library_path("windows-x64").name == "zzkernel-windows-x64.dll"
    assert native.library_path("macos-arm64").name == "zzkernel-macos-arm64.dylib"
    manifest = (REPO / "blender_manifest.toml").read_text()
    for tag in ("linux-x64", "windows-x64", "macos-arm64", "macos-x64"):
        assert f'"{tag}"' in manifest


def test_environment_variable_turns_the_kernel_off():
    code = "from zzavatar_addon import native; print(native.LIB is None, native.STATUS)"
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True,
                         env={**os.environ, "ZZAVATAR_NATIVE": "0"}).stdout
    assert out.strip() == "True disabled by ZZAVATAR_NATIVE=0"


def _two_avatars(samples, options=({}, {"max_twist_step": 0.2})):
    solvers = [DefaultSolver(template(), **o) for o in options]
    return [solve_many(solvers, [s, s]) for s in samples]


@needs_kernel
@pytest.mark.parametrize("which", ["sample_take", "kinect_v2"])
def test_kernel_solves_as_the_numpy_code(which, monkeypatch):
    """Two avatars with different twist limits, frame by frame: the kernel's poses equal the
    numpy fast path's to 1e-12, and the kernel solved most frames (lost joints included)."""
    samples = (_take_samples() if which == "sample_take"
               else read_kinect_csv(shared("kinect_v2", "labanotation_joints.csv")).samples())
    calls = []
    orig = solver_default._NativePlan.solve

    def counted(self, *args):
        out = orig(self, *args)
        calls.append(out is not None)
        return out

    monkeypatch.setattr(solver_default._NativePlan, "solve", counted)
    got = _with(True, lambda: _two_avatars(samples))
    assert sum(calls) > 0.8 * len(samples)
    calls.clear()
    ref = _with(False, lambda: _two_avatars(samples))
    assert not calls
    for a, b in zip(got, ref):
        for x, y in zip(a, b):
            for k in ("local", "world", "translation", "body"):
                assert np.abs(getattr(x, k) - getattr(y, k)).max() < 1e-12, k
            assert np.array_equal(x.solved, y.solved)


@needs_kernel
def test_kernel_flip_guard_and_held_bones_match_numpy():
    """Fast swings (the flip guard binds) and joints lost for a stretch (their bones held)."""
    rng = np.random.default_rng(3)
    base = template().positions.astype(np.float64)
    samples = []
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
        samples.append(PoseSample(i / 30.0, p, states))
    got = _with(True, lambda: _two_avatars(samples, ({}, {"max_twist_step": 0.05, "flip_guard": False})))
    ref = _with(False, lambda: _two_avatars(samples, ({}, {"max_twist_step": 0.05, "flip_guard": False})))
    for a, b in zip(got, ref):
        for x, y in zip(a, b):
            assert np.abs(x.local - y.local).max() < 1e-12
            assert np.abs(x.world - y.world).max() < 1e-12


@needs_kernel
def test_handed_out_arrays_never_change():
    """Poses and filtered samples are views into the kernel's output chunks: keep 150
    frames' results, solve 150 more, and the kept ones are as they were."""
    samples = _take_samples()
    pipes = [MotionPipeline.for_skeleton(template(), filters=FilterChain([("euro", OneEuroPositions(1.0, 0.5))]))
             for _ in range(2)]
    kept = [step_many(pipes, s) for s in samples[:150]]
    values = [[(p.local.copy(), p.world.copy(), p.translation.copy()) for p in poses] for poses in kept]
    for s in samples[150:] + samples[:150]:
        step_many(pipes, s)
    for poses, vals in zip(kept, values):
        for p, (lo, wo, tr) in zip(poses, vals):
            assert np.array_equal(p.local, lo) and np.array_equal(p.world, wo) and np.array_equal(p.translation, tr)


@needs_kernel
def test_a_kernel_that_disagrees_is_caught_on_its_first_frame():
    """A plan whose kernel computes something else (here: its rest directions corrupted) is
    found out on its first frame by the numpy check, warns once, and solves with numpy."""
    samples = _take_samples()[:20]
    ref = _with(False, lambda: [DefaultSolver(template()).solve(s) for s in samples[:1]])
    solver = DefaultSolver(template())
    native._state["warned"] = False
    orig = solver_default._NativePlan.__init__

    def corrupted(self, plan):
        orig(self, plan)
        self._keep["dirs"][:] = self._keep["dirs"][:, ::-1]

    mp = pytest.MonkeyPatch()
    mp.setattr(solver_default._NativePlan, "__init__", corrupted)
    try:
        with pytest.warns(RuntimeWarning, match="disagrees"):
            poses = [solver.solve(s) for s in samples]
    finally:
        mp.undo()
    assert all(p.native is None for p in solver._plans.values())
    assert np.abs(poses[0].local - ref[0].local).max() < 1e-12


@needs_kernel
def test_filter_copies_get_buffers_of_their_own():
    """A baked re-solve deep-copies the filter chain: the copy filters as the original does
    and writes nothing of the original's."""
    samples = _take_samples()[:60]
    a = OneEuroPositions(1.0, 0.5)
    for s in samples[:30]:
        a.filter(s)
    b = copy.deepcopy(a)
    assert b._native is not a._native and b._native.x is not a._native.x
    for s in samples[30:]:
        x, y = a.filter(s), b.filter(s)
        assert np.array_equal(x.positions, y.positions)
