"""The surface graph of a depth image: pixels linked to their 8 neighbours when close in space.

Geodesic distances on it (Dijkstra, pure Python over a few thousand nodes) follow the body's
surface, so a hand stays far from the torso even when the arm is bent in front of it."""

import numpy as np

from ..core.geodesic import Graph
from ..core.vectors import norms, squared_norms

BRIDGE_STRIDE = 8           # main-part nodes sampled when looking for a fragment's nearest
BLOCK_PAIRS = 1 << 17       # point-target pairs measured at once (bounds the distance matrix)
_OFFSETS = ((0, 1), (1, -1), (1, 0), (1, 1))      # right, and the three below: each link once


class SurfaceGraph(Graph):
    """Nodes are the pixels of `mask`; links join 8-neighbours whose points are within max_step."""

    def __init__(self, points, mask, max_step, bridge=0.0):
        h, w = mask.shape
        self.shape = (h, w)
        ys, xs = np.nonzero(mask)
        self.ys, self.xs = ys, xs
        self.points = points[ys, xs].astype(np.float64)
        n = len(ys)
        index = np.full((h + 2, w + 2), -1, np.int64)       # padded: no bounds checks
        index[ys + 1, xs + 1] = np.arange(n)
        a_list, b_list = [], []
        for dy, dx in _OFFSETS:
            b = index[ys + 1 + dy, xs + 1 + dx]
            ok = b >= 0
            a_list.append(np.flatnonzero(ok))
            b_list.append(b[ok])
        a = np.concatenate(a_list)
        b = np.concatenate(b_list)
        length = norms(self.points[a] - self.points[b])
        keep = length < np.minimum(max_step[ys[a], xs[a]], max_step[ys[b], xs[b]])
        self.n = n
        self._link(a[keep], b[keep], length[keep])
        if bridge > 0:
            self._bridge(bridge)

    def _bridge(self, gap):
        """Link every smaller component to the largest by its closest pair of points, when
        they are within `gap` m (a hand held in front of the body, cut off by a depth jump)."""
        lab, count = self.components()
        if count < 2:
            return
        main = np.argmax(np.bincount(lab))
        main_nodes = np.flatnonzero(lab == main)
        mp = self.points[main_nodes]
        a, b, length = self._edges
        coarse = mp[::BRIDGE_STRIDE]
        # each fragment's node nearest a sparse sample of the main part, then that node's
        # nearest main node (a hand is found exactly enough; no full distance matrix)
        others = np.flatnonzero(lab != main)
        _, near2 = _nearest(self.points[others], coarse)
        order = np.lexsort((near2, lab[others]))           # by fragment, nearest first
        first = np.flatnonzero(np.r_[True, np.diff(lab[others][order]) != 0])
        ends = others[order[first]]
        j, d2 = _nearest(self.points[ends], mp)
        ok = d2 < gap * gap
        if ok.any():
            self._link(np.concatenate([a, ends[ok]]), np.concatenate([b, main_nodes[j[ok]]]),
                       np.concatenate([length, np.sqrt(d2[ok])]))

    def subgraph(self, keep):
        """The graph of the nodes `keep` (n,) bool, with the links among them (no distance is
        measured again), and the new index of every old node (-1 if dropped)."""
        index = np.full(self.n, -1)
        index[keep] = np.arange(int(keep.sum()))
        out = SurfaceGraph.__new__(SurfaceGraph)
        out.shape = self.shape
        out.ys, out.xs, out.points = self.ys[keep], self.xs[keep], self.points[keep]
        out.n = int(keep.sum())
        a, b, length = self._edges
        both = keep[a] & keep[b]
        out._link(index[a[both]], index[b[both]], length[both])
        if hasattr(self, "inner"):
            out.inner = self.inner[keep]
        return out, index

def _nearest(points, targets):
    """For each point, the index of its nearest target and the squared distance (in blocks)."""
    index = np.empty(len(points), np.int64)
    d2 = np.empty(len(points))
    rows = max(1, BLOCK_PAIRS // max(len(targets), 1))
    for s in range(0, len(points), rows):
        block = squared_norms(points[s:s + rows, None, :] - targets[None])
        index[s:s + rows] = np.argmin(block, 1)
        d2[s:s + rows] = block[np.arange(len(block)), index[s:s + rows]]
    return index, d2


def fill_holes(z, passes=2, min_neighbours=5, max_spread=0.08):
    """Depth (h, w) metres with small holes (0) filled from their neighbours where those agree."""
    z = z.copy()
    h, w = z.shape
    shifts = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx]
    for _ in range(passes):
        pad = np.pad(z, 1)
        have = pad > 0
        count = np.zeros((h, w), np.int8)
        for dy, dx in shifts:
            count += have[1 + dy:h + 1 + dy, 1 + dx:w + 1 + dx]
        ys, xs = np.nonzero((z <= 0) & (count >= min_neighbours))
        if not len(ys):
            break
        # only the holes' neighbours are looked at (most pixels have no hole beside them)
        nb = np.stack([pad[ys + 1 + dy, xs + 1 + dx] for dy, dx in shifts])
        ok = nb > 0
        big = np.where(ok, nb, -np.inf).max(0)
        small = np.where(ok, nb, np.inf).min(0)
        mean = np.where(ok, nb, 0).sum(0) / count[ys, xs]
        fill = big - small < max_spread
        z[ys[fill], xs[fill]] = mean[fill]
    return z


def inner(mask, points, max_step, focal, depth):
    """Pixels of mask at least `depth` m inside it: no silhouette edge or depth jump nearer
    (erosions alternating 4- and 8-neighbour steps, each a pixel's width at its depth);
    the image border is no edge."""
    h, w = mask.shape
    lx = mask[:, 1:] & mask[:, :-1] & (
        norms(points[:, 1:] - points[:, :-1]) < max_step[:, 1:])
    ly = mask[1:] & mask[:-1] & (norms(points[1:] - points[:-1]) < max_step[1:])
    z = points[..., 2]
    need = np.where(mask, depth * focal / np.maximum(z, 1e-3), 0.0)   # steps to survive
    alive = mask.copy()
    steps = int(np.ceil(need.max())) if mask.any() else 0
    survived = np.zeros((h, w), np.float32)
    for k in range(steps):
        a = alive
        keep = a.copy()
        keep[:, 1:] &= a[:, :-1] & lx
        keep[:, :-1] &= a[:, 1:] & lx
        keep[1:] &= a[:-1] & ly
        keep[:-1] &= a[1:] & ly
        if k % 2:                      # diagonal neighbours every other step
            keep[1:, 1:] &= a[:-1, :-1]
            keep[1:, :-1] &= a[:-1, 1:]
            keep[:-1, 1:] &= a[1:, :-1]
            keep[:-1, :-1] &= a[1:, 1:]
        alive = keep
        survived += alive
        if not alive.any():
            break
    return mask & (survived >= need - 0.5)
