"""The pose source interface (after the report's ZZkinect) and file playback through a thread and a queue."""

import collections
import queue
import threading
import time

import numpy as np

from ..core.errors import ZZError
from ..core.queues import drain, put_newest
from ..motion.sample import TRACKED, PoseSample, RichSample


class SourceStats:
    """Samples received from the producer, dropped when the queue was full, delivered, and rates."""

    def __init__(self):
        self.received = 0
        self.dropped = 0
        self.delivered = 0
        self._refreshes = collections.deque(maxlen=32)
        self._stamps = collections.deque(maxlen=64)

    def note_delivered(self, when, samples):
        self.delivered += len(samples)
        self._refreshes.append((when, len(samples)))
        for s in samples:
            self._stamps.append(s.timestamp)

    @property
    def fps(self):
        """Samples delivered per second of clock time over the last refreshes that brought any."""
        if len(self._refreshes) < 2:
            return 0.0
        span = self._refreshes[-1][0] - self._refreshes[0][0]
        count = sum(n for _, n in self._refreshes) - self._refreshes[0][1]
        return count / span if span > 0 else 0.0

    @property
    def sample_rate(self):
        """Samples per second of the source's own timestamps (the sensor's frame rate)."""
        if len(self._stamps) < 2 or self._stamps[-1] <= self._stamps[0]:
            return 0.0
        return (len(self._stamps) - 1) / (self._stamps[-1] - self._stamps[0])

    def as_dict(self):
        return {"received": self.received, "dropped": self.dropped, "delivered": self.delivered,
                "fps": round(self.fps, 2), "sample_rate": round(self.sample_rate, 2)}


class PoseSource:
    """One interface for every source: start/stop, refresh (non-blocking), latest skeleton per user."""

    kind = "none"
    version = "1"
    # What its samples carry beyond the template, for takes: {"bones": names, "blend_shapes": names}
    take_layout = {}

    def __init__(self, clock=time.monotonic, stale_after=0.5):
        self.clock = clock
        self.stale_after = stale_after
        self.stats = SourceStats()
        self.status = "stopped"
        self.problem = None     # the ZZError that keeps the source from starting, if it said
        self.running = False
        self._latest = {}
        self._arrived = {}
        self.blends = {}        # blend-shape values in force {name: value} (sources that have them)

    def getVersion(self):
        """The report's ZZkinect name for `version`."""
        return f"{self.kind} {self.version}"

    def available(self):
        """Whether the source can start (device present, file readable)."""
        return False

    def start(self):
        self.running = True

    def stop(self):
        self.running = False

    def _pull(self):
        """New samples since the last call (subclasses)."""
        return []

    def refresh(self):
        """Drain the samples that arrived since the last call (never blocks) and return them."""
        samples = self._pull()
        if samples:
            now = self.clock()
            self.stats.note_delivered(now, samples)
            for s in samples:
                self._latest[s.user_id] = s
                self._arrived[s.user_id] = now
        return samples

    def users(self):
        """User ids seen so far, in order of first appearance."""
        return list(self._latest)

    def arrived_at(self, user_id):
        """The clock time at which a user's latest sample was handed over by refresh(), or None."""
        return self._arrived.get(user_id)

    def _user(self, user_id):
        if user_id is None:
            return next(iter(self._latest), None)
        return user_id

    def skeleton(self, user_id=None):
        """The latest PoseSample of a user (None: the first user seen), or None."""
        return self._latest.get(self._user(user_id))

    def is_tracking(self, user_id=None):
        """Whether a user has a recent sample with at least one tracked joint."""
        uid = self._user(user_id)
        s = self._latest.get(uid)
        if s is None or self.clock() - self._arrived[uid] > self.stale_after:
            return False
        return bool(np.any(s.states == TRACKED))

    def color_image(self):
        """The sensor's colour image as an (H, W, 3) uint8 array, or None when it has none."""
        return None

    def sensor_image(self, kind, since=None):
        """(serial, RGBA float32 (H, W, 4) rows bottom-up) of the sensor's "color" or "depth"
        image for the viewport background, or None when there is none or nothing newer than
        serial `since` (the image is then not converted again)."""
        return None

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()


class Recording:
    """Samples held as arrays for playback: timestamps (N,), positions (N,25,3), states (N,25);
    bones (N,B,7) and blends (N,S) make its samples RichSamples."""

    def __init__(self, timestamps, positions, states, orientations=None, user_ids=None, bones=None, blends=None):
        self.timestamps = np.asarray(timestamps, dtype=np.float64)
        self.positions = np.asarray(positions, dtype=np.float64)
        self.states = np.asarray(states, dtype=np.int8)
        self.orientations = orientations
        n = len(self.timestamps)
        self.user_ids = np.zeros(n, dtype=np.int64) if user_ids is None else np.asarray(user_ids)
        self.bones, self.blends = bones, blends
        if n == 0:
            raise ZZError("the recording has no samples")
        if self.positions.shape != (n, 25, 3) or self.states.shape != (n, 25):
            raise ZZError(f"recording arrays have shapes {self.positions.shape} and "
                          f"{self.states.shape}, expected ({n}, 25, 3) and ({n}, 25)")
        if orientations is not None:
            self.orientations = np.asarray(orientations, dtype=np.float64).reshape(n, 25, 4)
        self.duration = float(self.timestamps[-1] - self.timestamps[0])
        self.period = self.duration / (n - 1) if n > 1 else 1.0 / 30
        self._times = self.timestamps.tolist()     # Python numbers for sample(), once
        self._users = [int(u) for u in self.user_ids.tolist()]

    def __len__(self):
        return len(self.timestamps)

    def sample(self, i, time_offset=0.0):
        ori = None if self.orientations is None else self.orientations[i]
        if self.bones is None and self.blends is None:
            return PoseSample.of_arrays(self._times[i] + time_offset, self.positions[i], self.states[i],
                                        ori, self._users[i])
        s = RichSample.of_arrays(self._times[i] + time_offset, self.positions[i], self.states[i], ori,
                                 self._users[i])
        s.bones = None if self.bones is None else self.bones[i]
        s.blends = None if self.blends is None else self.blends[i]
        return s


class FileSource(PoseSource):
    """Plays a Recording at its own timestamps times `speed`, or as fast as possible (speed=None)."""

    # threaded=True: a background thread waits for each sample's time on `clock` and pushes
    # it into a bounded queue (in real time a full queue drops its oldest sample, counted;
    # as fast as possible the thread waits for room, nothing is dropped). threaded=False:
    # refresh() itself takes the samples due by clock(), or `batch` per call as fast as
    # possible, which is deterministic for tests and the command line.

    def __init__(self, clock=time.monotonic, speed=1.0, loop=False, threaded=True,
                 queue_size=256, batch=1, stale_after=0.5):
        super().__init__(clock, stale_after)
        self.speed = speed
        self.loop = loop
        self.threaded = threaded
        self.batch = batch
        self.queue = queue.Queue(maxsize=queue_size)
        self.recording = None
        self.error = None
        self._thread = None
        self._stop = threading.Event()
        self._next = 0
        self._lap = 0
        self._t0 = 0.0

    def load(self):
        """Read the file into a Recording (subclasses; raise ZZError with file and line)."""
        raise NotImplementedError

    def available(self):
        try:
            if self.recording is None:
                self.recording = self.load()
        except ZZError as exc:
            self.problem = exc
            self.status = f"error: {exc}"
            return False
        return True

    def start(self):
        """Load the file (errors raise ZZError) and start playing from its first sample."""
        if self.running:
            return
        if self.recording is None:
            self.recording = self.load()
        self._next, self._lap = 0, 0
        self._t0 = self.clock()
        self._stop.clear()
        self.running = True
        self.status = "playing"
        if self.threaded:
            self._thread = threading.Thread(target=self._run, name=f"zzavatar-{self.kind}",
                                            daemon=True)
            self._thread.start()

    def stop(self):
        """Stop playing and join the thread; samples already queued are discarded."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self.running = False
        if not self.status.startswith(("finished", "error")):
            self.status = "stopped"
        drain(self.queue)

    @property
    def finished(self):
        return self.recording is not None and not self.loop and self._next >= len(self.recording)

    def _due(self, i):
        """Clock time at which sample i (of the current lap) is due."""
        rec = self.recording
        return self._t0 + (self._lap * (rec.duration + self._period()) +
                           rec.timestamps[i] - rec.timestamps[0]) / self.speed

    def _period(self):
        return self.recording.period

    def _take_next(self):
        """The next sample, advancing laps when looping; None at the end."""
        rec = self.recording
        if self._next >= len(rec):
            if not self.loop:
                return None
            self._next, self._lap = 0, self._lap + 1
        s = rec.sample(self._next, self._lap * (rec.duration + self._period()))
        self._next += 1
        return s

    def _run(self):
        try:
            while not self._stop.is_set():
                if self.finished:
                    self.status = "finished"
                    return
                if self.speed is not None:
                    if self._next >= len(self.recording):
                        self._next, self._lap = 0, self._lap + 1
                    wait = self._due(self._next) - self.clock()
                    if wait > 0:
                        self._stop.wait(min(wait, 0.005))
                        continue
                self._push(self._take_next())
        except Exception as exc:  # reported through status, never lost in the thread
            self.error = exc
            self.status = f"error: {exc}"

    def _push(self, sample):
        self.stats.received += 1
        if self.speed is None:
            while not self._stop.is_set():
                try:
                    self.queue.put(sample, timeout=0.05)
                    return
                except queue.Full:
                    continue
            return
        self.stats.dropped += put_newest(self.queue, sample)

    def _pull(self):
        if not self.running:
            return []
        if self.threaded:
            return drain(self.queue)
        out = []
        if self.speed is None:
            while len(out) < self.batch and not self.finished:
                out.append(self._take_next())
        else:
            now = self.clock()
            while not self.finished:
                if self._next >= len(self.recording):
                    self._next, self._lap = 0, self._lap + 1
                if self._due(self._next) > now:
                    break
                out.append(self._take_next())
        self.stats.received += len(out)
        if self.finished:
            self.status = "finished"
        return out
