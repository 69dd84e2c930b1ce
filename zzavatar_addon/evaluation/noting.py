"""A tracker that notes where it runs, for tests and benchmarks of the tracker's worker."""

import threading

from ..tracker.tracker import Tracker


class NotingTracker(Tracker):
    """The real tracker, noting the thread of every call made in this process (`calls`): a
    copy sent to the tracker's own process notes its calls there, so `calls` stays empty."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.calls = []

    @property
    def threads(self):
        return set(self.calls)

    def process(self, depth, unit, timestamp=0.0, gravity=None):
        self.calls.append(threading.get_ident())
        return super().process(depth, unit, timestamp, gravity)
