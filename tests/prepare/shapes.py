"""Test meshes: the sample avatars stripped of their rigs and moved, and shapes that are no humanoid."""

import numpy as np

from zzavatar_addon.core.sk_format import read_sk
from zzavatar_addon.core.skeleton import JOINTS
from zzavatar_addon.prepare.mesh import Mesh, read_obj

from ..conftest import SAMPLES


def rotation(axis, degrees):
    """Rotation matrix about an axis."""
    a = np.radians(degrees)
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k


# (name, rotation, scale, offset): the file's axes turned, its unit changed, the body moved.
MOVES = (
    ("as made", np.eye(3), 1.0, (0.0, 0.0, 0.0)),
    ("Z up", rotation((1, 0, 0), 90), 1.0, (0.0, 0.0, 0.0)),
    ("turned 37 degrees, centimetres, moved", rotation((0, 1, 0), 37), 100.0, (50.0, -20.0, 300.0)),
    ("any rotation, a third", rotation((1, 2, 3), 71), 0.3, (1.0, 2.0, 3.0)),
    ("upside down, inches", rotation((1, 0, 0), 180) @ rotation((0, 1, 0), 120), 39.37, (0.0, 0.0, 0.0)),
    ("lying, millimetres, far away", rotation((1, 1, 0), 150), 1000.0, (0.0, 5000.0, 0.0)),
)


def stripped(name, move):
    """A sample avatar's skin without groups or rig, moved; and its true joints moved with it."""
    mesh = read_obj(SAMPLES / name / f"{name}.obj")
    skeleton = read_sk(SAMPLES / name / f"{name}.sk")
    truth = np.array([skeleton.position(j) for j in JOINTS])
    _, turn, scale, offset = move
    m = turn * scale
    return Mesh(mesh.vertices, mesh.triangles).transformed(m, offset), truth @ m.T + np.asarray(offset)


def sphere(radius=1.0, rings=24, segments=48, centre=(0.0, 0.0, 0.0)):
    """A closed UV sphere."""
    theta = np.linspace(0, np.pi, rings + 1)[1:-1]
    phi = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    v = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3)
    v = np.vstack([[0, 0, 1], v, [0, 0, -1]]) * radius + np.asarray(centre)
    tris = []
    n = segments
    for s in range(n):
        tris.append((0, 1 + s, 1 + (s + 1) % n))
    for r in range(rings - 2):
        for s in range(n):
            a, b = 1 + r * n + s, 1 + r * n + (s + 1) % n
            tris += [(a, a + n, b), (b, a + n, b + n)]
    last = len(v) - 1
    base = 1 + (rings - 2) * n
    for s in range(n):
        tris.append((base + s, last, base + (s + 1) % n))
    return Mesh(v, tris)


def spider(legs=8):
    """One connected mesh: a round body with `legs` long thin legs reaching down and out all round it."""
    mesh = sphere(1.0, rings=96, segments=192)
    v = mesh.vertices
    r = np.full(len(v), 0.35)
    for k in range(legs):
        a = 2 * np.pi * (k + 0.5) / legs
        d = np.array([np.cos(a), np.sin(a), -0.6])
        d /= np.linalg.norm(d)
        r += 1.2 * np.exp(-((1.0 - v @ d) / 0.004))
    return Mesh(v * r[:, None] + [0.0, 0.0, 1.0], mesh.triangles)
