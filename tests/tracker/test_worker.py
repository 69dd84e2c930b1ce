"""The tracker runs off the calling thread (in a thread or a process of its own): fed the newest
frame, it survives bad ones, and a process that dies is replaced."""

import os
import sys
import threading
import time

import numpy as np
import pytest

from zzavatar_addon.tracker.process import TrackerProcess
from zzavatar_addon.tracker.tracker import Tracker
from zzavatar_addon.tracker.worker import TrackerWorker

from ..conftest import process_gone
from .helpers import arms_down, rest_pose_frame

WORKERS = [TrackerWorker, TrackerProcess]


class _Recording(Tracker):
    """A real tracker that notes the thread and the frames it was given (where it runs)."""

    def __init__(self, hold=0.0):
        super().__init__()
        self.threads, self.given, self.hold = set(), [], hold

    def process(self, depth, unit, timestamp=0.0, gravity=None):
        self.threads.add(threading.get_ident())
        self.given.append(timestamp)
        time.sleep(self.hold)
        return super().process(depth, unit, timestamp, gravity)


def _wait(cond, seconds=30.0):
    end = time.monotonic() + seconds
    while not cond() and time.monotonic() < end:
        time.sleep(0.01)
    return cond()


@pytest.fixture(scope="module")
def raw():
    return rest_pose_frame(rot=arms_down())[0][::2, ::2]


def test_a_thread_tracks_off_the_calling_thread(raw):
    tracker = _Recording()
    worker = TrackerWorker(tracker, "disparity")
    worker.start()
    try:
        worker.submit(raw, 1.0)
        assert _wait(lambda: worker.tracked == 1)
        samples = worker.drain()
    finally:
        worker.stop()
    assert threading.get_ident() not in tracker.threads and len(tracker.threads) == 1
    assert len(samples) == 1 and samples[0].timestamp == 1.0 and worker.users == [1]
    assert worker.drain() == []


def test_a_process_tracks_outside_this_process_and_ends_with_stop(raw):
    tracker = _Recording()
    worker = TrackerProcess(tracker, "disparity")
    worker.start()
    try:
        worker.submit(raw, 1.0)
        assert _wait(lambda: worker.tracked == 1), worker.last_error
        samples = worker.drain()
        pid = worker.pid
    finally:
        worker.stop()
    assert tracker.given == [] and pid not in (None, os.getpid()) and not worker.in_process
    assert len(samples) == 1 and samples[0].timestamp == 1.0 and worker.users == [1]
    assert samples[0].positions[3, 1] > samples[0].positions[0, 1]      # head above the spine base
    assert not worker.running and process_gone(pid)


@pytest.mark.parametrize("kind", WORKERS, ids=lambda k: k.__name__)
def test_the_newest_frame_wins(kind, raw):
    worker = kind(_Recording(hold=0.4), "disparity")
    worker.start()
    try:
        worker.submit(raw, 0.0)
        assert _wait(lambda: worker.tracked == 1), worker.last_error
        worker.submit(raw, 1.0)                          # taken at once, then tracked for 0.4 s
        time.sleep(0.1)
        for t in (2.0, 3.0, 4.0):                        # three more while it is busy
            worker.submit(raw, t)
        assert _wait(lambda: worker.tracked == 3)
    finally:
        worker.stop()
    assert [s.timestamp for s in worker.drain()] == [0.0, 1.0, 4.0] and worker.dropped == 2


@pytest.mark.parametrize("kind", WORKERS, ids=lambda k: k.__name__)
def test_bad_frames_are_reported_and_tracking_goes_on(kind, raw):
    worker = kind(Tracker(), "disparity")
    worker.start()
    try:
        for bad in (np.zeros((7, 9), np.uint16), np.zeros((0,), np.uint16),
                    np.full((240, 320), 5000, np.uint16), np.full((240, 320), np.nan),
                    np.zeros((240, 320, 3), np.uint16), np.array([[None]])):
            worker.submit(bad, 0.0)
            assert _wait(lambda: worker.failed + worker.tracked > 0)
            assert worker.failed == 1, worker.last_error
            worker.failed = worker.tracked = 0
        assert worker.running and worker.last_error
        worker.submit(raw, 5.0)
        assert _wait(lambda: worker.tracked == 1)
        assert [s.timestamp for s in worker.drain()] == [5.0]
        if kind is TrackerProcess:
            assert worker.restarts == 0
    finally:
        worker.stop()
    assert not worker.running


def test_a_process_that_dies_is_replaced(raw):
    worker = TrackerProcess(Tracker(), "disparity")
    worker.start()
    try:
        worker.submit(raw, 1.0)
        assert _wait(lambda: worker.tracked == 1)
        first = worker.pid
        os.kill(first, 9)
        for t in (2.0, 3.0, 4.0, 5.0, 6.0):
            worker.submit(raw, t)
            time.sleep(0.5)
            if worker.tracked > 1:
                break
        assert _wait(lambda: worker.tracked > 1), worker.last_error
        assert worker.restarts == 1 and worker.pid != first and "exit code -9" in worker.last_error
    finally:
        worker.stop()
    assert process_gone(first) and process_gone(worker.pid)


def test_a_frame_sent_while_stopping_ends_quietly(raw):
    """stop() closes the child's input while the courier may be sending it a frame: that
    frame is dropped, with no traceback (make demo printed one as it ended)."""
    worker = TrackerProcess(Tracker(), "disparity")
    worker.start()
    try:
        worker.submit(raw, 1.0)
        assert _wait(lambda: worker.tracked == 1), worker.last_error
        child = worker._child
        worker._stop = True
        child.stdin.close()                    # what stop() does first
        assert worker._track(raw, 2.0) == (None, None, 0.0)
        assert worker.restarts == 0
    finally:
        worker.stop()
    assert process_gone(child.pid)


def test_without_a_python_to_start_it_tracks_in_a_thread(raw, monkeypatch):
    monkeypatch.setattr(sys, "executable", "/nonexistent/python")
    worker = TrackerProcess(Tracker(), "disparity")
    worker.start()
    try:
        worker.submit(raw, 1.0)
        assert _wait(lambda: worker.tracked == 1)
    finally:
        worker.stop()
    assert "could not start" in worker.in_process and [s.timestamp for s in worker.drain()] == [1.0]


def test_a_process_works_for_the_package_installed_as_an_extension(as_extension, raw):
    """Installed, the package is bl_ext.user_default.zzavatar (packages the child's Python does not
    have): the child imports it under that name, and the skeletons come back."""
    installed = as_extension("tracker.process")
    tracker = as_extension("tracker.tracker").Tracker()
    assert as_extension("core.child").PACKAGE == "bl_ext.user_default.zzavatar"
    worker = installed.TrackerProcess(tracker, "disparity")
    worker.start()
    try:
        worker.submit(raw, 1.0)
        assert _wait(lambda: worker.tracked == 1), worker.last_error
    finally:
        worker.stop()
    samples = worker.drain()
    assert not worker.in_process and len(samples) == 1
    assert type(samples[0]).__module__ == "bl_ext.user_default.zzavatar.motion.sample"
