"""From a cold start: no start pose, several people, upper-body views, leaving and coming back."""

import numpy as np
import pytest

from zzavatar_addon.core.skeleton import INDEX
from zzavatar_addon.evaluation.score import OPENNI_INDEX, run
from zzavatar_addon.evaluation.synthetic import render_sequence
from zzavatar_addon.motion.sample import NOT_TRACKED, TRACKED
from zzavatar_addon.tracker.tracker import Tracker

from ..conftest import shared_file
from .helpers import arms_down, scene_frame

LEGS = [INDEX[f"{j}_{s}"] for j in ("KNEE", "ANKLE", "FOOT") for s in ("LEFT", "RIGHT")]


def _mpjpe15(sample, truth):
    return float(np.linalg.norm(sample.positions - truth, axis=1)[OPENNI_INDEX].mean())


def test_standing_with_arms_down_is_found_on_the_first_frame():
    raw, truth, _ = scene_frame([(0.2, 2.9, 0.9, arms_down())])
    out = Tracker().process(raw[::2, ::2], "disparity")
    assert len(out) == 1 and out[0].user_id == 1
    assert _mpjpe15(out[0], truth[0]) < 0.06
    assert (out[0].states[OPENNI_INDEX] == TRACKED).mean() > 0.8


def test_a_t_pose_calibrates_the_user():
    tr = Tracker()
    for k in range(12):
        raw, truth, _ = scene_frame([(-0.2, 3.0, 0.9, None)], seed=k)
        out = tr.process(raw[::2, ::2], "disparity", k / 30)
    user = tr.users[out[0].user_id]
    assert user.calibrated
    assert abs(user.shape.stature / (0.9 * 1.9707) - 1) < 0.04
    assert _mpjpe15(out[0], truth[0]) < 0.05


def test_two_touching_people_get_their_own_ids_nearest_first():
    tr = Tracker()
    ids, errs = [], []
    for k in range(8):
        raw, truth, _ = scene_frame([(-0.29, 2.8, 0.9, arms_down(80)), (0.29, 2.9, 0.88, arms_down(60))], seed=k)
        out = tr.process(raw[::2, ::2], "disparity", k / 30)
        assert len(out) == 2
        assert out[0].positions[1, 2] < out[1].positions[1, 2]     # the nearer one first
        ids.append([s.user_id for s in out])
        errs.append([_mpjpe15(s, t) for s, t in zip(out, truth)])
    assert all(i == ids[0] for i in ids) and len(set(ids[0])) == 2
    assert np.max(errs) < 0.1 and np.mean(errs, axis=0).max() < 0.08, errs


def test_three_touching_people_keep_one_id_each():
    """Three people shoulder to shoulder, the third turned, an arm held across the body (the
    torso's core cut into chest and hips, the hips beside the middle person's): one id each."""
    from zzavatar_addon.evaluation.synthetic import touching
    data = shared_file("bvh", "cmu_13_26_wave.bvh").parents[1]
    res = run(touching(data, 3, frames=36))
    ids = [r["ids"] for r in res]
    assert [len(i) for i in ids] == [1, 1, 1] and len({i[0] for i in ids}) == 3, ids


def test_a_user_started_too_small_grows_to_the_stature_measured():
    from zzavatar_addon.tracker.body import BodyShape, F
    from zzavatar_addon.tracker.user import User
    x = BodyShape(0.7).rest
    user = User(1, x, np.ones(len(F), bool), 0.7, np.array([0.0, 1.0, 0.0]), 0.0)
    grown = [user.measured_stature(s) for s in (1.74, 1.72, 1.3, 1.75, 1.73, 1.71, 1.74)]
    assert grown == [False] * 6 + [True] and abs(user.shape.stature - 1.73) < 0.03
    for s in (1.4, 1.35, 1.45, 1.4, 1.38, 1.42, 1.4):       # a crouch measures short: no shrinking
        assert not user.measured_stature(s)
    assert abs(user.shape.stature - 1.73) < 0.03


def test_a_person_turned_away_with_an_arm_across_is_fitted_again():
    """Turned 50-60 degrees from the sensor, an arm across the body: the first skeleton is too
    small and the fit folds (the head down on the shoulders); the stature measured later and
    the head found again and again far from the fitted one restart it."""
    from zzavatar_addon.evaluation.synthetic import render_scene, starting_at
    data = shared_file("bvh", "cmu_13_26_wave.bvh").parents[1]
    seq = render_scene("turned", [(starting_at("wave_late", data, 2.8), 0.88, (0.0, 0.0))], seed=5)
    res = run(seq)[0]
    head = [np.linalg.norm(s.positions[INDEX["HEAD"]] - seq.truth[i, 0, INDEX["HEAD"]])
            for i, s in enumerate(res["samples"]) if s is not None and i >= len(seq.raw) // 2]
    assert res["ids"] == [1] and np.mean(head) < 0.25, np.mean(head)      # 0.36 m when never restarted


def test_upper_body_view_legs_not_tracked():
    # the sensor 1.4 m up, the person 1.25 m away: head to hips in view
    tr = Tracker()
    for k in range(3):
        raw, truth, _ = scene_frame([(0.0, 1.25, 0.9, arms_down(45))], seed=k, sensor_height=1.4)
        out = tr.process(raw[::2, ::2], "disparity", k / 30)
    assert len(out) == 1
    s = out[0]
    assert (s.states[LEGS] == NOT_TRACKED).all()
    upper = [INDEX[n] for n in ("HEAD", "SHOULDER_LEFT", "SHOULDER_RIGHT", "ELBOW_LEFT", "ELBOW_RIGHT")]
    assert (s.states[upper] == TRACKED).all()
    assert np.linalg.norm(s.positions[upper] - truth[0][upper], axis=1).mean() < 0.06


def test_no_more_users_than_asked():
    raw, _, _ = scene_frame([(-0.6, 3.0, 0.9, arms_down()), (0.6, 3.0, 0.9, arms_down())])
    assert len(Tracker(max_users=1).process(raw[::2, ::2], "disparity")) == 1


@pytest.fixture(scope="module")
def jacks():
    data = shared_file("bvh", "cmu_jumping_jacks_mixed_orders.bvh").parents[1]
    return render_sequence("jacks", data, frames=45)


def test_accuracy_on_jumping_jacks_from_a_cold_start(jacks):
    (r,) = run(jacks)
    assert r["init_frame"] is not None and r["init_frame"] <= 5
    assert r["tracked"] >= 0.95
    assert r["mpjpe15"] < 50, r["mpjpe15"]
    assert r["mpjpe25"] < 80, r["mpjpe25"]


def test_accuracy_check_can_fail(jacks):
    """The same scoring on a tracker that ignores the depth after its first skeleton fails."""
    (frozen,) = run(jacks, tracker=_Frozen(Tracker()))
    assert frozen["mpjpe15"] > 60


class _Frozen:
    def __init__(self, tr):
        self.tr = tr
        self.first = None

    def process(self, depth, unit, t):
        if self.first is None:
            self.first = self.tr.process(depth, unit, t)
        return [s.copy(timestamp=t) for s in self.first]


def test_leaving_and_coming_back_is_found_again():
    data = shared_file("bvh", "cmu_13_26_wave.bvh").parents[1]
    seq = render_sequence("leave", data, frames=165)
    tr = Tracker(seq.camera)
    found, errs = [], []
    for i, raw in enumerate(seq.raw):
        out = tr.process(raw[::2, ::2], "disparity", i / 30)
        found.append(bool(out))
        errs.append(_mpjpe15(out[0], seq.truth[i]) if out else np.nan)
    t = np.arange(len(seq.raw)) / 30
    away = (t > 2.4) & (t < 3.4)
    assert not any(f for f, a in zip(found, away) if a)
    back = t > 4.6                                       # in place again since 4.5 s
    assert all(f for f, b in zip(found, back) if b)
    assert np.nanmean(np.array(errs)[back]) < 0.06


def test_a_room_with_five_people_and_a_sofa():
    """Five people at 2.5 to 3.5 m, two touching, one cut in two by another's arm across it,
    a sofa behind: five users, each on a person of their own, nobody on the sofa or the wall."""
    from .helpers import box_mesh
    people = [(-1.1, 3.4, 0.9, arms_down(70)), (-0.35, 3.0, 0.95, arms_down(40)),
              (0.15, 3.05, 0.88, arms_down(80)), (0.9, 2.5, 0.92, None), (1.6, 3.5, 0.85, arms_down(60))]
    sofa = box_mesh((1.2, -0.75, 4.0), (1.6, 0.5, 0.6))
    raw, truth, _ = scene_frame(people, extra=sofa, wall_z=4.4)
    tr = Tracker()
    for k in range(3):
        out = tr.process(raw[::2, ::2], "disparity", k / 30)
    assert len(out) == 5 and len({s.user_id for s in out}) == 5
    whose = [int(np.argmin(np.linalg.norm(truth[:, 1] - s.positions[1], axis=1))) for s in out]
    assert sorted(whose) == [0, 1, 2, 3, 4]
    errs = sorted(_mpjpe15(s, truth[p]) for s, p in zip(out, whose))
    assert errs[2] < 0.09, errs                          # the median person
    assert [round(float(s.positions[1, 2]), 1) for s in out] == sorted(
        round(float(s.positions[1, 2]), 1) for s in out)  # nearest first


def _capsule_points(x, names, rng, n=60, r=0.03):
    """Points around the segments between consecutive joints `names` of fitted joints x."""
    from zzavatar_addon.tracker.body import F
    out = []
    for a, b in zip(names, names[1:]):
        t = rng.random((n, 1))
        out.append(x[F[a]] + t * (x[F[b]] - x[F[a]]) + rng.normal(0, r, (n, 3)))
    return np.concatenate(out)


def test_a_hand_joined_to_another_users_blob_goes_to_the_user_it_fits():
    """A hand held in front of another person, its arm hidden behind them, is joined to that
    person's blob only: users whose blobs' boxes meet share their points by their bodies."""
    from types import SimpleNamespace
    from zzavatar_addon.tracker.body import F, BodyShape
    from zzavatar_addon.tracker.tracker import _shared_points
    from zzavatar_addon.tracker.user import User
    rng = np.random.default_rng(0)
    up = np.array([0.0, 1.0, 0.0])

    def user(uid, x_off, reach):
        x = BodyShape(0.9).rest + np.array([x_off, -1.4, 2.8])
        for side in ("LEFT", "RIGHT"):                  # arms down
            sh = x[F[f"SHOULDER_{side}"]]
            for k, j in enumerate(("ELBOW", "WRIST", "INDEX")):
                x[F[f"{j}_{side}"]] = sh + np.array([0.0, -(0.27, 0.5, 0.6)[k], 0.0])
        if reach:                                         # the arm toward the other reaches across in front
            sh = x[F["SHOULDER_LEFT"]]
            x[F["ELBOW_LEFT"]] = sh + np.array([-0.05, -0.22, -0.12])
            x[F["WRIST_LEFT"]] = sh + np.array([-0.3, -0.25, -0.3])
            x[F["INDEX_LEFT"]] = sh + np.array([-0.38, -0.25, -0.33])
        return User(uid, x, np.ones(len(F), bool), 0.9, up, 0.0)

    a, b = user(1, -0.25, False), user(2, 0.25, True)      # shoulder to shoulder
    assert b.x[F["SHOULDER_LEFT"], 0] < b.x[F["SHOULDER_RIGHT"], 0]   # its left arm faces a
    torso = ("WAIST", "ROOT", "TORSO", "NECK")
    hand = _capsule_points(b.x, ("WRIST_LEFT", "INDEX_LEFT"), rng, n=40, r=0.015)
    a_pts = np.concatenate([_capsule_points(a.x, torso, rng, r=0.06),
                            _capsule_points(a.x, ("TORSO", "SHOULDER_RIGHT"), rng), hand])
    b_pts = np.concatenate([_capsule_points(b.x, torso, rng, r=0.06),
                            _capsule_points(b.x, ("SHOULDER_LEFT", "ELBOW_LEFT"), rng)])

    def blob(points, group):
        return SimpleNamespace(group=group, graph=SimpleNamespace(points=points))

    out = _shared_points([(blob(a_pts, 0), a), (blob(b_pts, 1), b)])
    near_hand = lambda q: int((np.linalg.norm(q[:, None] - hand[None], axis=-1).min(1) < 1e-9).sum())  # noqa: E731
    assert near_hand(out[id(b)]) == len(hand) and near_hand(out[id(a)]) == 0
    # blobs whose boxes stay apart keep their own points
    b_far = b_pts + np.array([1.5, 0.0, 0.0])
    assert _shared_points([(blob(a_pts, 0), a), (blob(b_far, 1), b)]) == {}


def test_a_pelvis_half_turned_against_the_chest_gets_its_legs_swapped():
    """Hips and shoulders pointing opposite ways cannot be: the side less turned to the sensor
    (legs or arms) was taken for the other, and is swapped; a user turned away whole keeps
    their pose."""
    from zzavatar_addon.tracker.body import F, BodyShape
    from zzavatar_addon.tracker.user import _SWAP_ARMS, _SWAP_LEGS, _half_turned
    up = np.array([0.0, 1.0, 0.0])
    x = BodyShape(0.9).rest + np.array([0.0, -1.4, 2.8])     # facing the sensor
    assert x[F["HIP_LEFT"], 0] < x[F["HIP_RIGHT"], 0]          # the user's left at -x
    assert _half_turned(x, up) is None
    assert _half_turned(x[_SWAP_LEGS], up) is _SWAP_LEGS
    assert _half_turned(x[_SWAP_ARMS], up) is _SWAP_ARMS
    assert np.array_equal(x[_SWAP_LEGS][_SWAP_LEGS], x)
    turned = x * np.array([-1.0, 1.0, 1.0])                     # mirrored: turned away, consistent
    assert _half_turned(turned, up) is None


@pytest.mark.parametrize("z", [2.5, 3.2])
def test_a_person_standing_side_on_is_found(z):
    """Turned 80 degrees from the sensor the torso is too narrow for the usual core (8 cm in
    from its edges): a shallower one finds it (no user at all before)."""
    from zzavatar_addon.tracker.rotations import rot_axis
    turn = rot_axis(np.array([0.0, 1.0, 0.0]), np.radians(80))
    raw, truth, _ = scene_frame([(0.0, z, 0.9, turn @ arms_down())])
    tr = Tracker()
    for k in range(5):
        out = tr.process(raw[::2, ::2], "disparity", k / 30)
    assert len(out) == 1
    spine = [INDEX[n] for n in ("WAIST", "ROOT", "NECK", "HEAD")]
    assert np.linalg.norm(out[0].positions[spine] - truth[0, spine], axis=1).max() < 0.12


def test_the_floor_of_a_busy_room_is_found_on_the_first_frame():
    """Five people and a sofa leave a quarter of the lower picture's points on the floor: one
    RANSAC draw missed it on 12 of 40 seeds (then nothing was looked for until frame 5)."""
    from .helpers import box_mesh
    people = [(-1.1, 3.4, 0.9, arms_down(70)), (-0.35, 3.0, 0.95, arms_down(40)),
              (0.15, 3.05, 0.88, arms_down(80)), (0.9, 2.5, 0.92, None), (1.6, 3.5, 0.85, arms_down(60))]
    raw, _, _ = scene_frame(people, extra=box_mesh((1.2, -0.75, 4.0), (1.6, 0.5, 0.6)), wall_z=4.4)
    missed = 0
    for seed in range(40):
        tr = Tracker(seed=seed)
        tr.process(raw[::2, ::2], "disparity", 0.0)
        floor = tr.scene.floor
        # the floor lies 1 m below the sensor: its height where the people stand, 3 m away
        missed += floor is None or abs((floor[1] + 3.0 * floor[0][2]) / floor[0][1] - 1.0) > 0.05
    assert missed == 0, missed


def test_a_furnished_room_of_five_gives_five_users_from_a_cold_start():
    """The benchmark's room (one person half hidden behind another, one turned side-on, two side
    by side; a side wall, a table, a cabinet): everyone a user of their own within 5 frames."""
    from zzavatar_addon.evaluation.synthetic import room
    data = shared_file("bvh", "cmu_13_26_wave.bvh").parents[1]
    seq = room(data, frames=5)
    tr = Tracker(seq.camera)
    for k in range(5):
        out = tr.process(seq.raw[k, ::2, ::2], "disparity", k / 30)
    whose = [int(np.argmin(np.linalg.norm(seq.truth[4, :, 1] - s.positions[1], axis=1))) for s in out]
    assert sorted(whose) == [0, 1, 2, 3, 4] and len({s.user_id for s in out}) == 5
