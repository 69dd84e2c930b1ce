"""A tick bringing several samples of a user solves only the newest; its filters see them all."""

import numpy as np
import pytest

from zzavatar_addon.core.skeleton import template
from zzavatar_addon.motion.filter_chain import FilterChain
from zzavatar_addon.motion.one_euro import OneEuroPositions, OneEuroRotations
from zzavatar_addon.motion.pipeline import MotionPipeline
from zzavatar_addon.session.live import HISTORY, DrivenAvatar, LiveSession
from zzavatar_addon.sources.files import TakeSource
from zzavatar_addon.takes.format import TakeWriter, read_take

from ..conftest import SAMPLES

TAKE = SAMPLES / "takes" / "sample_take.zztake"
TICKS = 40


def _pipeline():
    chain = FilterChain([("euro", OneEuroPositions(min_cutoff=1.0, beta=0.5)),
                         ("euro_rot", OneEuroRotations(min_cutoff=1.0, beta=0.5))])
    return MotionPipeline.for_skeleton(template(), filters=chain)


def _solved(pipeline):
    return pipeline.solver.fast_frames + pipeline.solver.general_frames


def _same_pose(a, b):
    assert a.timestamp == b.timestamp
    for key in ("local", "world", "translation"):
        assert np.abs(getattr(a, key) - getattr(b, key)).max() < 1e-12


def _same_position_state(a, b):
    fa, fb = a.filters["euro"], b.filters["euro"]
    assert fa.t == fb.t and np.array_equal(fa.x, fb.x) and np.array_equal(fa.dx, fb.dx)
    da, db = a.facing.detector, b.facing.detector
    assert (da.seen, da.away, da.yaw, da.facing_sensor) == (db.seen, db.away, db.yaw, db.facing_sensor)


@pytest.mark.parametrize("avatars", [1, 2])
def test_three_samples_a_tick_one_solve_each_filters_see_all(avatars, tmp_path):
    source = TakeSource(TAKE, speed=None, batch=3, threaded=False)
    session = LiveSession(source, clock=source.clock)
    applied = [[] for _ in range(avatars)]
    for k in range(avatars):
        session.add_avatar(DrivenAvatar(f"a{k}", _pipeline(), applied[k].append))
    session.start()
    session.start_recording(TakeWriter(tmp_path / "rec.zztake", source.kind))
    same = TakeSource(TAKE, speed=None, batch=3, threaded=False)     # the same samples, for the reference
    same.start()
    newest = _pipeline()        # prepared on the first two samples of each tick, stepped on the third
    every = _pipeline()         # stepped on every sample
    sent = []
    for i in range(TICKS):
        session.tick()
        samples = same.refresh()
        assert len(samples) == 3
        sent += samples
        newest.prepare(samples[0])
        newest.prepare(samples[1])
        want = newest.step(samples[2])
        for s in samples:
            every.step(s)
        for k, avatar in enumerate(session.avatars):
            assert _solved(avatar.pipeline) == i + 1        # one solve a tick, not three
            _same_pose(applied[k][-1], want)
            _same_position_state(avatar.pipeline, every)
            assert len(avatar.history) == min(HISTORY, 3 * (i + 1))
            assert [h.timestamp for h in avatar.history][-3:] == [s.timestamp for s in samples]
    session.stop()
    same.stop()
    assert _solved(every) == 3 * TICKS and _solved(newest) == TICKS
    assert all(len(a) == TICKS for a in applied)
    take = read_take(tmp_path / "rec.zztake")      # every raw sample is recorded
    assert np.array_equal(take.timestamps, [s.timestamp for s in sent])
    assert np.abs(take.positions - np.array([s.positions for s in sent])).max() < 1e-6
