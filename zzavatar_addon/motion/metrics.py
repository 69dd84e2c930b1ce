"""How well a solved motion follows its input: bone direction errors and flips (tests and benchmarks)."""

import numpy as np

from . import quaternions as qt


def vector_angles(u, v):
    """Angles (degrees) between vectors u and v (..., 3), row by row."""
    c = np.sum(u * v, -1) / np.maximum(np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1), 1e-300)
    return np.degrees(np.arccos(np.clip(c, -1, 1)))


def direction_errors(rig, observed, solved):
    """Angles (degrees) between observed and solved bone directions, over frames and directed bones."""
    bones = np.flatnonzero(rig.directed)
    v1 = observed[:, bones] - observed[:, rig.parent[bones]]
    v2 = solved[:, bones] - solved[:, rig.parent[bones]]
    n1 = np.linalg.norm(v1, axis=-1)
    return vector_angles(v1, v2)[(n1 > 1e-9) & np.isfinite(n1)]


def flips(rig, world, observed):
    """(count, largest jump in degrees): frame-to-frame rotation jumps over 90 degrees while the
    bone direction moved less than 90 degrees."""
    bones = np.flatnonzero(rig.directed)
    jump = np.degrees(qt.angle_between(world[1:, bones], world[:-1, bones]))
    d = observed[:, bones] - observed[:, rig.parent[bones]]
    dj = vector_angles(d[1:], d[:-1])
    return int(np.sum((jump > 90) & (dj < 90))), float(jump.max())
