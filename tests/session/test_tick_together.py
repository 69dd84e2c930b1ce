"""Avatars following the same user are stepped together; each gets what it would alone."""

import numpy as np

from zzavatar_addon.core.skeleton import template
from zzavatar_addon.motion.filter_chain import FilterChain
from zzavatar_addon.motion.one_euro import OneEuroPositions
from zzavatar_addon.motion.pipeline import MotionPipeline
from zzavatar_addon.session.live import DrivenAvatar, LiveSession
from zzavatar_addon.sources.files import TakeSource

from ..conftest import SAMPLES

TAKE = SAMPLES / "takes" / "sample_take.zztake"


def _run(steps, ticks=120):
    source = TakeSource(TAKE, speed=None, batch=2, threaded=False, loop=True)
    session = LiveSession(source, clock=source.clock)
    out = [[] for _ in steps]
    for k, step in enumerate(steps):
        chain = FilterChain([("euro", OneEuroPositions(min_cutoff=1.0, beta=0.5))])
        pipe = MotionPipeline.for_skeleton(template(), filters=chain, max_twist_step=step)
        session.add_avatar(DrivenAvatar(f"a{k}", pipe, out[k].append))
    session.start()
    for _ in range(ticks):
        session.tick()
    session.stop()
    return session, out


def test_avatars_of_one_user_together_match_each_alone():
    steps = (0.3, 0.4, 0.5)
    session, together = _run(steps)
    assert session.stats.applied == 3 * len(together[0]) > 100
    for k, step in enumerate(steps):
        _, (alone,) = _run((step,))
        assert len(alone) == len(together[k])
        for a, b in zip(together[k], alone):
            assert np.abs(a.local - b.local).max() < 1e-12
            assert np.abs(a.world - b.world).max() < 1e-12
            assert np.abs(a.translation - b.translation).max() < 1e-12


def test_status_and_counts_say_when_the_user_turns_away():
    from zzavatar_addon.motion import quaternions as qt
    from zzavatar_addon.sources.base import FileSource, Recording

    tpl = template().positions
    angles = np.radians(np.r_[np.arange(0, 181, 5), np.arange(180, -1, -5)])
    bodies = np.array([qt.rotate(qt.from_axis_angle(np.array([0.0, 1.0, 0.0]), -a), tpl) for a in angles])

    class Turning(FileSource):
        kind = "turning"

        def load(self):
            return Recording(np.arange(len(bodies)) / 30, bodies, np.full((len(bodies), 25), 2))

    source = Turning(speed=None, threaded=False)
    session = LiveSession(source, clock=source.clock)
    session.add_avatar(DrivenAvatar("a", MotionPipeline.for_skeleton(template()), lambda pose: None))
    session.start()
    lines = []
    for _ in bodies:
        session.tick()
        lines.append(session.status())
    (name, detector), = session.facing()
    assert name == "a" and detector.seen == len(bodies)
    # away beyond 110 degrees, back within 70: the samples from 115 out to 180 and back to 75
    assert detector.away == len([a for a in np.degrees(angles[:37]) if a > 110]) + \
        len([a for a in np.degrees(angles[37:]) if a >= 70])
    assert "facing the sensor" in lines[0] and "turned away" in lines[36] and "facing the sensor" in lines[-1]
