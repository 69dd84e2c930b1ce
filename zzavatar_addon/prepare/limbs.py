"""Limb ends (geodesic extremities) and slices across a limb (level sets of the distance from its end)."""

import numpy as np

from ..core.errors import ZZError
from ..core.geodesic import FAR

MIN_REACH = 0.25        # a limb end lies at least this share of the height from the belly, along the skin
SEPARATION = 0.2        # two limb ends are at least this share of the height apart along the skin
BALL = 0.08             # and nothing within this share around one is farther from the belly
MAX_ENDS = 12


class Slices:
    """Level sets of the geodesic distance from a limb end, `step` apart and 3 steps wide (smooth on
    coarse meshes): centre, radius (rms distance from the centre), area, and area beyond the plane x = 0."""

    def __init__(self, points, area, distance, step, reach, side=0.0):
        self.step = step
        inside = distance < reach
        k = np.floor(distance[inside] / step).astype(np.int64)
        p, a = points[inside], area[inside]
        n = int(reach / step) + 1

        def sums(values):
            s = np.bincount(k, values, minlength=n + 2)[:n + 2]
            return np.convolve(s, np.ones(3), mode="same")[:n]

        self.area = sums(a)
        w = np.maximum(self.area, 1e-300)
        self.centre = np.stack([sums(a * p[:, i]) for i in range(3)], 1) / w[:, None]
        moment = sums(a * (p ** 2).sum(1)) / w
        self.radius = np.sqrt(np.maximum(moment - (self.centre ** 2).sum(1), 0.0))
        self.across = sums(a * (p[:, 0] * side < 0)) / w if side else np.zeros(n)
        self.empty = self.area <= 0
        self.distance = (np.arange(n) + 0.5) * step


def limb_ends(graph, points, height, centre_node):
    """Geodesic extremities seen from the belly: [(node, distance from the belly, its distance field)]."""
    d0 = graph.distances(centre_node)
    if np.any(d0 >= FAR):
        raise ZZError("the skin is not connected")
    peak = np.flatnonzero((d0 >= graph.neighbour_max(d0)) & (d0 > MIN_REACH * height))
    peak = peak[np.argsort(-d0[peak])]
    ends = []
    for v in peak.tolist():
        if any(field[v] < SEPARATION * height for _, _, field in ends):
            continue
        ball = graph.distances(v, limit=BALL * height)
        if np.any(d0[ball < FAR] > d0[v] + 1e-12):
            continue
        ends.append((v, float(d0[v]), graph.distances(v)))
        if len(ends) >= MAX_ENDS:
            break
    return d0, ends
