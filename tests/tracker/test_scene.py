"""The scene: floor by RANSAC and from gravity, a learned background, people told from furniture."""

import numpy as np

from zzavatar_addon.evaluation.synthetic import SENSOR_HEIGHT
from zzavatar_addon.tracker.camera import default_camera
from zzavatar_addon.tracker.frames import to_metres
from zzavatar_addon.tracker.floor import fit_floor_ransac, floor_from_gravity
from zzavatar_addon.tracker.scene import Scene
from zzavatar_addon.tracker.tracker import Tracker

from .helpers import arms_down, box_mesh, rest_pose_frame, scene_frame


def _view(raw):
    scene = Scene(default_camera())
    return scene, scene.view(to_metres(raw[::2, ::2], "disparity"))


def test_floor_ransac_and_gravity():
    scene, view = _view(rest_pose_frame()[0])
    low = view.points[60:][view.valid[60:]].astype(np.float64)
    n, d = fit_floor_ransac(low, np.random.default_rng(1))
    assert n @ [0, 1, 0] > 0.999 and abs(d - SENSOR_HEIGHT) < 0.03
    a = np.radians(10)                      # a tilted sensor: the plane follows
    r = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    n2, d2 = fit_floor_ransac(low @ r.T, np.random.default_rng(2))
    assert np.degrees(np.arccos(np.clip(n2 @ (r @ [0, 1, 0]), -1, 1))) < 1.5
    assert abs(d2 - SENSOR_HEIGHT) < 0.03
    n3, d3 = floor_from_gravity(low, np.array([0, -9.81, 0]))
    assert n3 @ [0, 1, 0] > 0.999 and abs(d3 - SENSOR_HEIGHT) < 0.04


def test_no_floor_in_an_upper_body_view():
    """The bottom rows of a close view cut the body level: that slice is not a floor."""
    raw, _, _ = scene_frame([(0.0, 1.25, 0.9, arms_down(45))], sensor_height=1.4, room=False)
    scene, view = _view(raw)
    scene.people(view)
    assert scene.floor is None


def test_the_person_is_one_blob_matching_the_body():
    raw, _, body = rest_pose_frame(x=0.3, z=3.0, rot=arms_down())
    scene, view = _view(raw)
    blobs = scene.people(view)
    assert len(blobs) == 1
    truth = np.isfinite(body[::4, ::4]) & view.valid
    mask = blobs[0].mask
    assert (mask & truth).sum() / (mask | truth).sum() > 0.85


def test_furniture_and_walls_are_no_people():
    cupboard = box_mesh((-0.9, -SENSOR_HEIGHT + 0.9, 3.2), (0.6, 1.8, 0.5))
    raw, _, _ = rest_pose_frame(extra=cupboard, person=False, wall_z=3.9)
    scene, view = _view(raw)
    # a cupboard as tall as a person, its side in view, may pass the blob's coarse test once the
    # floor is found under it (it was not, by chance, with a single RANSAC draw): it shows no head
    for blob in scene.people(view):
        scene.find_parts(blob)
        assert not blob.headed
    assert Tracker().process(raw[::2, ::2], "disparity") == []


def test_learned_background_removes_a_static_object():
    box = box_mesh((-0.9, -SENSOR_HEIGHT + 0.6, 3.2), (0.5, 1.2, 0.5))   # a cupboard, 1.2 m tall
    tr = Tracker()
    empty = [rest_pose_frame(extra=box, person=False, seed=k)[0] for k in range(3)]
    for k in range(70):   # over 2 s of the room with the cupboard and nobody in it
        tr.process(empty[k % 3][::2, ::2], "disparity", k / 30)
    raw, _, body = rest_pose_frame(x=0.4, z=2.8, extra=box, seed=9, rot=arms_down())
    view = tr.scene.view(to_metres(raw[::2, ::2], "disparity"))
    fg = tr.scene.foreground(view)
    uv = view.camera.project(np.array([-0.9, -SENSOR_HEIGHT + 0.6, 2.95]))
    u, v = int(uv[0]), int(uv[1])
    assert not fg[v - 2:v + 3, u - 2:u + 3].any()          # the cupboard is background
    truth = np.isfinite(body[::4, ::4]) & view.valid
    assert (fg & truth).sum() > 0.9 * truth.sum()          # the person is not
    fresh = Scene(default_camera())                        # without it the cupboard is there
    fresh.floor = tr.scene.floor
    assert fresh.foreground(view)[v - 2:v + 3, u - 2:u + 3].mean() > 0.9


def test_a_person_standing_still_is_never_learnt_as_background():
    tr = Tracker()
    raw, _, _ = rest_pose_frame(rot=arms_down())
    for k in range(100):                                   # the same frame, over 3 s
        out = tr.process(raw[::2, ::2], "disparity", k / 30)
        assert len(out) == 1


def test_a_group_without_a_person_is_analysed_again_only_when_it_changes(monkeypatch):
    """The real PCL room: its walls and furniture, found to hold no person, are passed over
    while they stay the same, analysed again after NO_PERSON_KEPT frames or at once when they
    change; the skeletons are those of analysing every group every frame."""
    from zzavatar_addon.evaluation.real_depth import read_depth
    from zzavatar_addon.tracker import scene as scene_module

    from ..conftest import shared_file
    depth, unit = read_depth(shared_file("kinect_v1", "pcl_person_head_shoulders.pcd"))
    frame = depth[::2, ::2]
    moved = np.roll(frame, 6, axis=1)
    frames = [frame] * 8 + [moved] + [moved] * (scene_module.NO_PERSON_KEPT + 2)

    def run(kept):
        monkeypatch.setattr(scene_module, "NO_PERSON_KEPT", kept)
        splits, counts, out = [], [], []
        real = Scene._split
        monkeypatch.setattr(Scene, "_split", lambda self, view, mask: (splits.append(1), real(self, view, mask))[1])
        tracker = Tracker()
        for k, f in enumerate(frames):
            before = len(splits)
            out.append([(s.user_id, s.positions.copy(), s.states.copy()) for s in tracker.process(f, unit, k / 30)])
            counts.append(len(splits) - before)
        monkeypatch.setattr(Scene, "_split", real)
        return counts, out

    counts, got = run(15)
    every, expected = run(0)
    assert counts[0] == every[0] and max(counts[1:8]) < every[0]    # the room passed over once seen
    assert counts[8] == every[8]                                   # moved: everything analysed again
    assert max(counts[9:8 + 15]) < every[8] and counts[8 + 15] == every[8 + 15]   # and again after 15 frames
    assert len(got) == len(expected)
    for a, b in zip(got, expected):
        assert [u for u, _, _ in a] == [u for u, _, _ in b]
        for (_, pa, sa), (_, pb, sb) in zip(a, b):
            assert np.array_equal(sa, sb) and np.allclose(pa, pb, equal_nan=True, atol=0)


def test_a_forearm_cut_off_by_a_depth_jump_stays_with_its_person():
    """A forearm held up in front of the body, away from it in depth: a component as big as a
    small person's part but with no torso's core, whose points go with the person beside it."""
    arm = box_mesh((0.32, 0.35, 2.55), (0.1, 0.42, 0.08))
    raw, _, _ = scene_frame([(0.0, 2.8, 0.9, arms_down(80))], extra=arm)
    alone, _, _ = scene_frame([], extra=arm, room=False)
    scene, view = _view(raw)
    blobs = scene.people(view)
    assert len(blobs) == 1
    on_arm = _view(alone)[1].valid & view.valid
    assert on_arm.sum() > 40 and blobs[0].mask[on_arm].mean() > 0.9
