"""The pure fitter: sample avatars stripped and moved, MakeHuman's meshes, and shapes that are no humanoid."""

import functools

import numpy as np
import pytest

from zzavatar_addon.core.errors import ZZError
from zzavatar_addon.core.skeleton import INDEX, JOINTS
from zzavatar_addon.prepare.fit import OPENNI_JOINTS, fit_mesh
from zzavatar_addon.prepare.inside import inside
from zzavatar_addon.prepare.mesh import Mesh, read_obj

from ..conftest import shared_file
from .shapes import MOVES, sphere, spider, stripped

PAIRS = [(j, j.replace("LEFT", "RIGHT")) for j in JOINTS if j.endswith("_LEFT")]


def _fitted_within_limits(name, move):
    """The sample's stripped mesh moved and fitted: every joint within 4% of the height of the
    true one, 2% on average, left and right named from the facing found, not swapped."""
    mesh, truth = stripped(name, move)
    fit = fit_mesh(mesh)
    error = np.linalg.norm(fit.joints - truth, axis=1) / fit.frame.height
    worst = JOINTS[int(np.argmax(error))]
    assert error.max() < 0.04, f"{worst} is {error.max():.3f} of the height from the true joint"
    assert error.mean() < 0.02
    for left, right in PAIRS:
        found = fit.position(left) - fit.position(right)
        true = truth[INDEX[left]] - truth[INDEX[right]]
        assert found @ true > 0, left
    return fit


@pytest.mark.parametrize("move", MOVES, ids=[m[0] for m in MOVES])
def test_humanoid_stripped_turned_rescaled_moved(move):
    fit = _fitted_within_limits("humanoid", move)
    scale = np.linalg.norm(np.asarray(move[1]) * move[2], axis=0)[0]
    assert fit.frame.height == pytest.approx(1.961 * scale, rel=0.01)


@pytest.mark.parametrize("move", MOVES, ids=[m[0] for m in MOVES])
def test_creature_stripped_turned_rescaled_moved(move):
    """The forward-leaning creature with a tail (2.9 m long, 1.9 m tall): up from its two feet, the
    tail an end on the symmetry plane, the spine from the hips to the neck, the raised ankles, with the
    humanoid's limits (measured: at most 3.8% of the height, the waist; mean 1.5%)."""
    fit = _fitted_within_limits("creature", move)
    assert any("balanced on two feet" in note for note in fit.notes)     # not along its long axis
    assert fit.frame.unit_name == {1.0: "metres", 100.0: "centimetres", 0.3: "metres", 39.37: "inches",
                                   1000.0: "millimetres"}[move[2]]


def test_unit_guessed_from_the_height():
    mesh, _ = stripped("humanoid", MOVES[2])    # centimetres
    fit = fit_mesh(mesh)
    assert fit.frame.unit_name == "centimetres"
    assert fit.body_joints()[INDEX["HEAD"], 1] == pytest.approx(1.87, abs=0.06)


def test_given_up_and_facing_are_used():
    mesh, truth = stripped("humanoid", MOVES[1])    # Z up, facing +Y in the file
    fit = fit_mesh(mesh, up="z", facing="+y")
    assert np.allclose(fit.frame.up(), [0, 0, 1]) and np.allclose(fit.frame.front(), [0, 1, 0])
    assert np.linalg.norm(fit.joints - truth, axis=1).max() / fit.frame.height < 0.04
    swapped = fit_mesh(mesh, up="z", facing="-y")   # told it faces the other way: sides swap
    assert swapped.position("HAND_LEFT") @ [1, 0, 0] * fit.position("HAND_LEFT") @ [1, 0, 0] < 0


def _ordered(fit, mesh):
    j = {name: p for name, p in zip(JOINTS, fit.body_joints())}
    y = {name: p[1] for name, p in j.items()}
    for side in ("LEFT", "RIGHT"):
        assert y["HEAD"] > y["NECK"] > y[f"SHOULDER_{side}"] > y[f"HIP_{side}"] > y[f"KNEE_{side}"] \
            > y[f"ANKLE_{side}"] >= y[f"FOOT_{side}"] - 0.02
        shoulder = j[f"SHOULDER_{side}"]
        reach = [np.linalg.norm(j[f"{k}_{side}"] - shoulder) for k in ("ELBOW", "WRIST", "HAND")]
        assert reach[0] < reach[1] < reach[2] + 0.01, side    # the hand at the arm's end
    assert j["HAND_LEFT"][0] < j["ELBOW_LEFT"][0] < j["SHOULDER_LEFT"][0] < 0 < j["SHOULDER_RIGHT"][0]


@functools.lru_cache(maxsize=2)
def _fitted(name):
    mesh = read_obj(shared_file("meshes", name))
    return mesh, fit_mesh(mesh)


@pytest.mark.parametrize("name", ["makehuman_base.obj", "makehuman_proxy741.obj"])
def test_makehuman_openni_joints_inside_and_in_order(name):
    mesh, fit = _fitted(name)
    assert fit.frame.unit_name == "decimetres"
    assert np.allclose(fit.frame.up(), [0, 1, 0]) and np.allclose(fit.frame.front(), [0, 0, 1])
    openni = [INDEX[n] for n in OPENNI_JOINTS]
    skin = mesh.triangles[fit.skin.keep_tris]
    ok = inside(fit.joints[openni], mesh.vertices, skin)
    assert ok.all(), [OPENNI_JOINTS[k] for k in np.flatnonzero(~ok)]
    assert inside(fit.joints, mesh.vertices, skin).all()
    _ordered(fit, mesh)
    assert "A-pose" in fit.notes[-1]


MAKEHUMAN_JOINTS = {"SHOULDER_LEFT": "joint-l-shoulder", "ELBOW_LEFT": "joint-l-elbow", "WRIST_LEFT": "joint-l-hand",
                    "HIP_LEFT": "joint-l-upper-leg", "KNEE_LEFT": "joint-l-knee", "ANKLE_LEFT": "joint-l-ankle",
                    "SHOULDER_RIGHT": "joint-r-shoulder", "ELBOW_RIGHT": "joint-r-elbow", "WRIST_RIGHT": "joint-r-hand",
                    "HIP_RIGHT": "joint-r-upper-leg", "KNEE_RIGHT": "joint-r-knee", "ANKLE_RIGHT": "joint-r-ankle"}


def test_makehuman_limbs_near_its_own_joint_markers():
    """The base mesh's helper cubes mark MakeHuman's joints: the limbs found lie within 4% of the
    height of them (measured: at most 2.3%, mean 1.3%)."""
    base, fit = _fitted("makehuman_base.obj")
    for joint, group in MAKEHUMAN_JOINTS.items():
        cube = base.vertices[np.unique(base.triangles[base.tri_groups == base.group_names.index(group)])].mean(0)
        assert np.linalg.norm(fit.position(joint) - cube) / fit.frame.height < 0.04, joint


def test_makehuman_helpers_left_out_and_listed():
    _, fit = _fitted("makehuman_base.obj")
    names = {name for name, _, _ in fit.skin.left_out}
    assert {"helper-tights", "helper-skirt", "helper-l-eye", "helper-upper-teeth"} <= names
    assert any(n.startswith("joint-") for n in names)
    assert int(fit.skin.keep_verts.sum()) == 13380     # the `body` group: the skin


def test_loose_parts_beside_the_body_are_left_out():
    body, truth = stripped("humanoid", MOVES[0])
    ball = sphere(0.1, centre=(0.6, 1.0, 0.0))           # a prop floating beside it
    both = Mesh(np.vstack([body.vertices, ball.vertices]),
                np.vstack([body.triangles, ball.triangles + len(body.vertices)]))
    fit = fit_mesh(both)
    assert fit.skin.left_out == [("unnamed", 1, len(ball.vertices))]
    assert np.linalg.norm(fit.joints - truth, axis=1).max() / fit.frame.height < 0.04


@pytest.mark.parametrize("mesh, message", [
    (sphere(), "not a humanoid: 1 limb end"),
    (spider(), "not a humanoid"),
    (Mesh([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [(0, 1, 2)]), "too few for a body"),
], ids=["sphere", "spider", "three vertices"])
def test_not_a_humanoid(mesh, message):
    with pytest.raises(ZZError, match=message):
        fit_mesh(mesh)


def test_bad_obj_files(tmp_path):
    empty = tmp_path / "empty.obj"
    empty.write_text("# nothing\n")
    with pytest.raises(ZZError, match="no mesh in file"):
        read_obj(empty)
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nf 1 2 9\n")
    with pytest.raises(ZZError, match="bad.obj:3: a face refers to a missing vertex"):
        read_obj(bad)
    big = tmp_path / "big.obj"
    big.write_text("v 0 0 0\n" * 30 + "f 1 2 3\n")
    with pytest.raises(ZZError, match="30 vertices: more than the 20"):
        read_obj(big, max_vertices=20)
