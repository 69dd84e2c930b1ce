"""The live session, drivable tick by tick with any clock.

Each tick drains the source's queue, appends every raw sample to the take being recorded
(flushed as written), runs each driven avatar's facing and position filters on the samples
of its user in order, solves the newest and hands its pose to the avatar's apply callable.
The modal operator calls `tick()` on a window-manager timer; tests and the command line
call it in a loop with their own clock, so all of them run the same code.
"""

import time
from collections import deque

from ..core.errors import ZZError
from ..motion.pipeline import MotionPipeline, prepare_many, step_many

TICK_RATE = 60.0         # ticks per second: the viewport timer's, and the command line's default
HISTORY = 90             # raw samples kept per avatar for calibration (3 s at 30 fps)
STATS_WINDOW = 120       # ticks the latency and work averages run over (2 s at 60 Hz)
FPS_WINDOW = 60          # ticks the pose rate is measured over (1 s at 60 Hz)


class DrivenAvatar:
    """One avatar: its pipeline (facing, filters, solver), the user it follows and how to apply."""

    def __init__(self, name, pipeline, apply, user_id=None):
        self.name = name
        self.pipeline = pipeline
        self.apply = apply
        self.user_id = user_id      # None: the first user the source sees
        self.pose = None
        self.sample = None
        self.history = deque(maxlen=HISTORY)   # recent raw samples, for calibration
        self.applied = 0
        self.fresh = False                # a pose solved this tick, not yet applied


class SessionStats:
    """Ticks, samples, poses applied, rates and latency from a sample's arrival to its pose."""

    def __init__(self):
        self.ticks = 0
        self.samples = 0
        self.applied = 0
        self.recorded = 0
        self.latencies = deque(maxlen=STATS_WINDOW)
        self.work = deque(maxlen=STATS_WINDOW)
        self.tick_times = deque(maxlen=FPS_WINDOW)

    @property
    def latency_ms(self):
        return 1000.0 * sum(self.latencies) / len(self.latencies) if self.latencies else 0.0

    @property
    def work_ms(self):
        return 1000.0 * sum(self.work) / len(self.work) if self.work else 0.0

    @property
    def fps(self):
        """Poses applied per second over the recent ticks."""
        t = self.tick_times
        return (len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 and t[-1] > t[0] else 0.0


class LiveSession:
    """A source, the avatars it drives, and an optional take recorder."""

    def __init__(self, source, clock=time.monotonic):
        self.source = source
        self.clock = clock
        self.avatars = []
        self.recorder = None
        self.senders = []       # where the performance also goes (vmc.sender.SenderThread)
        self.running = False
        self.stats = SessionStats()

    def add_avatar(self, avatar):
        """Drive one more avatar."""
        self.avatars.append(avatar)
        return avatar

    def start(self):
        if not self.source.available():
            raise self.source.problem or ZZError(f"the {self.source.kind} source is not available")
        self.source.start()
        self.running = True

    def stop(self):
        self.running = False
        self.source.stop()
        self.stop_recording()
        for sender in self.senders:
            sender.close()
        self.senders = []

    def send_to(self, sender):
        """Also hand each tick's newest sample of the first user to `sender` (put(sample, tracking), close())."""
        self.senders.append(sender)
        return sender

    def start_recording(self, writer):
        """Append every raw sample from now on to `writer` (a TakeWriter)."""
        self.stop_recording()
        self.recorder = writer

    def stop_recording(self):
        """Close the take being recorded and return it (None when not recording)."""
        writer, self.recorder = self.recorder, None
        if writer is not None:
            writer.close()
        return writer

    def tick(self):
        """Drain, record, filter, solve and apply once; returns the number of poses applied."""
        clock = self.clock
        start = clock()
        samples = self.source.refresh()
        stats = self.stats
        stats.ticks += 1
        applied = 0
        if samples:
            stats.samples += len(samples)
            if self.recorder is not None:
                for s in samples:
                    self.recorder.append(s)
                stats.recorded += len(samples)
            if self.senders:
                users = self.source.users()
                mine = [s for s in samples if s.user_id == users[0]] if users else []
                if mine:
                    tracking = self.source.is_tracking(users[0])
                    for sender in self.senders:
                        sender.put(mine[-1], tracking)
            for uid, group in self._groups().items():
                mine = [s for s in samples if s.user_id == uid]
                if mine:
                    self._step(group, mine)
                    applied += len(group)
            if applied:
                for avatar in self.avatars:
                    if avatar.fresh:
                        avatar.fresh = False
                        avatar.apply(avatar.pose)
                        avatar.applied += 1
        done = clock()
        if applied:
            for avatar in self.avatars:
                arrived = None if avatar.sample is None else self.source.arrived_at(avatar.sample.user_id)
                if arrived is not None:
                    stats.latencies.append(max(0.0, done - arrived))
            stats.applied += applied
            stats.tick_times.append(done)
        stats.work.append(done - start)
        return applied

    def _groups(self):
        """The avatars by the user they follow now (None: the first user the source saw)."""
        groups = {}
        first = ()
        for avatar in self.avatars:
            uid = avatar.user_id
            if uid is None:
                if first == ():
                    users = self.source.users()
                    first = users[0] if users else None
                uid = first
            group = groups.get(uid)
            if group is None:
                groups[uid] = [avatar]
            else:
                group.append(avatar)
        return groups

    @staticmethod
    def _step(group, samples):
        """Step the pipelines of avatars following one user through that user's samples in order.

        Only the newest sample's pose is applied, so the earlier ones go through the facing
        and position filters only (their state must see every sample) and the newest is also
        solved and rotation-filtered. Avatars following the same user step together (their
        shared work done once, their solves in one vectorised call)."""
        pipelines = [a.pipeline for a in group]
        together = (len(group) > 1 and len(set(map(id, pipelines))) == len(group)
                    and all(type(p) is MotionPipeline for p in pipelines))
        newest = samples[-1]
        for s in samples[:-1]:
            if together:
                prepare_many(pipelines, s)
            else:
                for p in pipelines:
                    p.prepare(s)
        poses = step_many(pipelines, newest) if together else [p.step(newest) for p in pipelines]
        for avatar, pose in zip(group, poses):
            avatar.history.extend(samples)
            avatar.pose = pose
            avatar.sample = newest
            avatar.fresh = True

    def facing(self):
        """Per avatar with a facing detector: (name, its FacingDetector)."""
        return [(a.name, a.pipeline.facing.detector) for a in self.avatars
                if getattr(getattr(a.pipeline, "facing", None), "detector", None) is not None]

    def status(self):
        """One line for the panel and the command line."""
        s = self.stats
        tracking = self.source.is_tracking(None)
        facing = self.facing()
        return (f"{self.source.kind}: {self.source.status}, {'tracking' if tracking else 'no user'}"
                + (f" ({facing[0][1].describe()})" if tracking and facing else "")
                + f", {s.fps:.0f} fps, latency {s.latency_ms:.1f} ms, dropped {self.source.stats.dropped}")
