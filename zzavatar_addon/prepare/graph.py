"""A surface graph of a mesh (nodes with areas, edges with lengths) and geodesic distances on it."""

import heapq

import numpy as np

FAR = 1.0e18


class SurfaceGraph:
    """Nodes at `points` (n, 3) carrying surface `area` (n,), linked by edges a-b along the surface."""

    def __init__(self, points, area, a, b):
        self.points = np.asarray(points, dtype=np.float64)
        self.area = np.asarray(area, dtype=np.float64)
        self.n = len(self.points)
        length = np.linalg.norm(self.points[a] - self.points[b], axis=1)
        src = np.concatenate([a, b])
        dst = np.concatenate([b, a])
        order = np.argsort(src, kind="stable")
        self.starts = np.searchsorted(src[order], np.arange(self.n + 1)).tolist()
        self.dst = dst[order].tolist()
        self.weight = np.concatenate([length, length])[order].tolist()
        self.a, self.b = np.asarray(a), np.asarray(b)

    def dijkstra(self, sources, limit=FAR):
        """Geodesic distance (n,) from the source nodes; nodes beyond `limit` stay at FAR."""
        starts, dst, weight = self.starts, self.dst, self.weight
        d = [FAR] * self.n
        heap = []
        for s in np.atleast_1d(sources).tolist():
            d[s] = 0.0
            heap.append((0.0, s))
        heapq.heapify(heap)
        pop, push = heapq.heappop, heapq.heappush
        while heap:
            du, u = pop(heap)
            if du > d[u]:
                continue
            for k in range(starts[u], starts[u + 1]):
                v = dst[k]
                nd = du + weight[k]
                if nd < d[v] and nd < limit:
                    d[v] = nd
                    push(heap, (nd, v))
        return np.array(d)

    def neighbour_max(self, values):
        """The largest value among each node's neighbours (-inf for a node without any)."""
        out = np.full(self.n, -np.inf)
        np.maximum.at(out, self.a, values[self.b])
        np.maximum.at(out, self.b, values[self.a])
        return out
