"""Real Kinect v1 depth of people (shared data): a skeleton from a cold start on every frame."""

import pytest

from zzavatar_addon.evaluation.real_depth import check, legs_check, legs_not_tracked, person_points, read_depth
from zzavatar_addon.tracker.camera import default_camera
from zzavatar_addon.tracker.frames import to_metres
from zzavatar_addon.tracker.tracker import Tracker

from ..conftest import shared_data_dir

COLD_FRAMES = 5


def _frames():
    base = shared_data_dir()
    if base is None:
        return []
    return sorted((base / "depth_real" / "skeltrack").glob("depth-data-*"))


def _track(path):
    depth, unit = read_depth(path)
    tr = Tracker()
    first = out = None
    for k in range(COLD_FRAMES):               # a fresh tracker fed the frame repeatedly
        out = tr.process(depth[::2, ::2], unit, k / 30)
        if out and first is None:
            first = k
    return depth, unit, first, out


@pytest.mark.parametrize("path", _frames(), ids=lambda p: p.name)
def test_every_real_frame_gives_a_skeleton_that_fits_the_person(path):
    depth, unit, first, out = _track(path)
    assert first is not None and first < COLD_FRAMES
    points = person_points(to_metres(depth, unit), default_camera())
    results = check(out[0], points)
    failed = {k: round(float(v), 3) for k, (ok, v) in results.items() if not ok}
    assert not failed, failed
    assert legs_not_tracked(out[0])           # head to waist in view: the legs are not there
    assert legs_check(out[0], points, default_camera()) == (True, "not tracked")


def test_the_check_fails_a_wrong_skeleton():
    frames = _frames()
    if not frames:
        pytest.skip("../shared/data is absent")
    depth, unit, _, out = _track(frames[0])
    points = person_points(to_metres(depth, unit), default_camera())
    wrong = out[0].copy(positions=out[0].positions[:, [0, 1, 2]] * [-1, 1, 1])   # mirrored
    assert not all(ok for ok, _ in check(wrong, points).values())
    moved = out[0].copy(positions=out[0].positions + [0, 0, 0.3])             # 30 cm behind
    assert not all(ok for ok, _ in check(moved, points).values())


def test_head_and_shoulders_point_cloud():
    base = shared_data_dir()
    path = None if base is None else base / "kinect_v1" / "pcl_person_head_shoulders.pcd"
    if path is None or not path.exists():
        pytest.skip("the shared PCD cloud is absent")
    depth, unit, first, out = _track(path)
    assert unit == "m" and depth.shape == (480, 640)
    assert first is not None
    points = person_points(to_metres(depth, unit), default_camera())
    results = check(out[0], points, default_camera().subsampled(2))
    for name in ("HEAD", "SHOULDER_LEFT", "SHOULDER_RIGHT", "head near the top", "HAND_LEFT",
                 "HAND_RIGHT"):
        assert results[name][0], (name, results[name])
    assert results["HAND_LEFT"][1] is None and results["HAND_RIGHT"][1] is None   # out of view
    assert legs_not_tracked(out[0])


def test_a_fakenect_pgm_frame_reads_as_disparity(tmp_path):
    from .helpers import rest_pose_frame
    from zzavatar_addon.tracker.tracker import Tracker as T
    raw = rest_pose_frame()[0]
    path = tmp_path / "depth-1.0-0.pgm"
    path.write_bytes(b"P5 640 480 65535\n" + raw.astype(">u2").tobytes())
    depth, unit = read_depth(path)
    assert unit == "disparity" and (depth == raw).all()
    assert len(T().process(depth[::2, ::2], unit)) == 1


def test_the_legs_check_takes_a_full_body_view_and_fails_legs_off_the_body():
    from zzavatar_addon.core.skeleton import INDEX
    from .helpers import rest_pose_frame
    raw, _, _ = rest_pose_frame()
    tr = Tracker()
    for k in range(COLD_FRAMES):
        out = tr.process(raw[::2, ::2], "disparity", k / 30)
    cam = default_camera()
    points = person_points(to_metres(raw, "disparity"), cam)
    assert legs_check(out[0], points, cam) == (True, "tracked, on the surface")
    pos = out[0].positions.copy()
    pos[INDEX["FOOT_LEFT"]] += [0.0, 0.0, -0.4]            # 40 cm in front of the body
    ok, what = legs_check(out[0].copy(positions=pos), points, cam)
    assert not ok and "foot_left" in what
    pos = out[0].positions.copy()
    pos[INDEX["KNEE_RIGHT"]] += [0.0, -3.0, 0.0]           # below the picture, still tracked
    ok, what = legs_check(out[0].copy(positions=pos), points, cam)
    assert not ok and "knee_right out of view" in what
