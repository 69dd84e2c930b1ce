"""Rest-pose matching on a real rig without Blender: any bone roll, a rig lying on its back, Euler channels."""

import numpy as np
import pytest

from zzavatar_addon.core.bone_map import auto_map
from zzavatar_addon.core.gltf_skeleton import gltf_rig
from zzavatar_addon.core.rig import Rig
from zzavatar_addon.core.skeleton import INDEX, z_up_to_y_up
from zzavatar_addon.motion import quaternions as qt
from zzavatar_addon.motion.rig_avatar import LIMBS, RigAvatar, euler_values, leg_scale, quaternions_from_euler
from zzavatar_addon.session import offline

from ..conftest import shared_file


def _random_rotations(n, seed):
    q = qt.normalize(np.random.default_rng(seed).normal(size=(n, 4)))
    return qt.to_matrix(q)


def _rest_rotations(rig, seed):
    """Each bone's rest: Y along head to tail, a random roll about it (as Blender's bones are)."""
    out = []
    rolls = np.random.default_rng(seed).uniform(-np.pi, np.pi, len(rig))
    for i in range(len(rig)):
        y = rig.tails[i] - rig.heads[i]
        y = y / np.linalg.norm(y)
        a = np.array([1.0, 0, 0]) if abs(y[0]) < 0.9 else np.array([0, 1.0, 0])
        x = np.cross(y, a)
        x /= np.linalg.norm(x)
        z = np.cross(x, y)
        c, s = np.cos(rolls[i]), np.sin(rolls[i])
        out.append(np.stack([c * x + s * z, y, -s * x + c * z], axis=1))
    return np.array(out)


def _posed_heads(rig, rest, quats, locs):
    """Forward kinematics of pose-bone values as Blender evaluates them (rotation then children)."""
    n = len(rig)
    r = np.empty((len(quats), n, 3, 3))
    h = np.empty((len(quats), n, 3))
    basis = qt.to_matrix(quats)
    for b, p in enumerate(rig.parents):
        if p < 0:
            r[:, b] = rest[b] @ basis[:, b]
            h[:, b] = rig.heads[b] + np.einsum("ij,fj->fi", rest[b], locs[:, b])
        else:
            rel = rest[p].T @ rest[b]
            r[:, b] = r[:, p] @ rel @ basis[:, b]
            h[:, b] = h[:, p] + np.einsum("fij,j->fi", r[:, p], rest[p].T @ (rig.heads[b] - rig.heads[p]))
    return h, r


@pytest.fixture(scope="module")
def kaykit():
    folder = shared_file("rigs", "kaykit_manny")
    return gltf_rig(next(folder.glob("*.gltf")))[0]


@pytest.mark.parametrize("lying", [False, True], ids=["standing", "lying in its file"])
def test_limbs_follow_whatever_the_roll_and_the_rig_axes(kaykit, lying):
    rig = kaykit
    if lying:   # the whole skeleton turned by an arbitrary rotation inside its file
        turn = _random_rotations(1, 3)[0]
        rig = Rig(rig.names, rig.heads @ turn.T, rig.tails @ turn.T, rig.parents)
    rest = _rest_rotations(rig, 5)
    avatar = RigAvatar(rig, rest, auto_map(rig))
    source = shared_file("bvh", "cmu_13_26_wave.bvh")
    times, local, translation = offline.solve_take(source, avatar.skeleton)
    motion = offline.motion_of(source)
    pos = np.asarray(motion.positions).reshape(len(times), -1, 3)
    quats = avatar.pose_quaternions(local[::10])
    locs = avatar.locations(translation[::10] - translation[0], leg_scale(avatar, pos))
    heads, rots = _posed_heads(rig, rest, quats, locs)
    m = avatar.map
    rest_points = avatar._points()

    def posed(joint):
        """A template joint on the posed rig, carried by the bone it sits on."""
        c = m.get({"TORSO": "NECK", "NECK": "HEAD"}.get(joint, joint), m.get(joint, m["TORSO"]))
        off = rest[c].T @ (rest_points[INDEX[joint]] - rig.heads[c])
        return heads[:, c] + np.einsum("fij,j->fi", rots[:, c], off)

    worst = 0.0
    for name, a, b in LIMBS:
        if name == "neck" and "NECK" not in m:
            continue
        d = z_up_to_y_up((posed(b) - posed(a)) @ avatar.facing.T)
        e = pos[::10, INDEX[b]] - pos[::10, INDEX[a]]
        cos = np.einsum("fi,fi->f", d, e) / np.linalg.norm(d, axis=1) / np.linalg.norm(e, axis=1)
        worst = max(worst, float(np.degrees(np.arccos(np.clip(cos, -1, 1))).max()))
    assert worst < 0.01


def test_euler_values_give_the_same_rotation():
    q = qt.normalize(np.random.default_rng(1).normal(size=(50, 4)))
    for order in ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"):
        e = euler_values(q[:, None], [order])[:, 0]
        m = np.eye(3)[None].repeat(len(q), 0)
        for axis in order:             # Blender applies the first letter first
            k = "XYZ".index(axis)
            c, s = np.cos(e[:, k]), np.sin(e[:, k])
            r = np.zeros((len(q), 3, 3))
            i, j = [x for x in range(3) if x != k]
            r[:, k, k] = 1
            r[:, i, i], r[:, j, j] = c, c
            r[:, i, j], r[:, j, i] = -s, s
            if k == 1:
                r[:, i, j], r[:, j, i] = s, -s
            m = r @ m
        np.testing.assert_allclose(m, qt.to_matrix(q), atol=1e-9)
        np.testing.assert_allclose(qt.to_matrix(quaternions_from_euler(e, order)), qt.to_matrix(q), atol=1e-9)
