"""A graph of surface points linked with lengths, and geodesic distances over it (Dijkstra in
pure Python: a few thousand nodes, heapq). The tracker's depth-image graph and the avatar
preparation's mesh graph are both one."""

import heapq

import numpy as np

FAR = 1.0e9                 # m: the distance of a node no source reaches


class Graph:
    """Nodes at `points` (n, 3); undirected links a-b (each once) of the given lengths."""

    def __init__(self, points, a, b, length):
        self.points = np.asarray(points, dtype=np.float64)
        self.n = len(self.points)
        self._link(np.asarray(a), np.asarray(b), np.asarray(length, dtype=np.float64))

    def _link(self, a, b, length):
        self._edges = (a, b, length)
        src = np.concatenate([a, b])
        dst = np.concatenate([b, a])
        wt = np.concatenate([length, length])
        order = np.argsort(src, kind="stable")
        self.dst = dst[order]
        self.weight = wt[order]
        self.starts = np.zeros(self.n + 1, np.int64)
        np.cumsum(np.bincount(src, minlength=self.n), out=self.starts[1:])
        self.degree = np.diff(self.starts)
        self._lists = None

    def _adjacency(self):
        if self._lists is None:
            self._lists = (self.starts.tolist(), self.dst.tolist(), self.weight.tolist())
        return self._lists

    def dijkstra(self, sources, dist=None, pred=None, limit=FAR, changed=None):
        """Geodesic distances (n,) and predecessors (n,) from source nodes (distance 0), or
        lowering given ones (dist, pred) by new sources; nodes beyond `limit` stay FAR.
        changed: a list that receives every node whose distance was lowered."""
        d = [FAR] * self.n if dist is None else dist.tolist()
        p = [-1] * self.n if pred is None else pred.tolist()
        sources = np.atleast_1d(sources)
        if dist is None and len(sources) > 1:
            # a source whose neighbours are all sources lowers nothing: it is not queued
            # (a torso core's inside: the same distances and predecessors, fewer pops)
            inner = self._inner_sources(sources)
            for s in sources[inner].tolist():
                d[s] = 0.0
            if changed is not None:
                changed.extend(sources[inner].tolist())
            sources = sources[~inner]
        self.relax(sources, d, p, limit, changed)
        return np.array(d), np.array(p, np.int64)

    def _inner_sources(self, sources):
        """(len(sources),) bool: the sources all of whose neighbours are sources."""
        is_source = np.zeros(self.n, bool)
        is_source[sources] = True
        outward = np.zeros(self.n, bool)
        owner = np.repeat(np.arange(self.n), self.degree)      # each CSR link's first node
        outward[owner[is_source[owner] & ~is_source[self.dst]]] = True
        return ~outward[sources]

    def relax(self, sources, d, p, limit=FAR, changed=None):
        """dijkstra on distances and predecessors held as Python lists, lowered in place (a
        caller adding sources one after another converts no array on each call)."""
        starts, dst, weight = self._adjacency()
        heap = []
        for s in np.atleast_1d(sources).tolist():
            d[s] = 0.0
            p[s] = -1
            heap.append((0.0, s))
        heapq.heapify(heap)
        pop, push = heapq.heappop, heapq.heappush
        note = changed.append if changed is not None else None
        while heap:
            du, u = pop(heap)
            if du > d[u]:
                continue
            if note is not None:
                note(u)
            for k in range(starts[u], starts[u + 1]):
                v = dst[k]
                nd = du + weight[k]
                if nd < d[v] and nd < limit:
                    d[v] = nd
                    p[v] = u
                    push(heap, (nd, v))

    def path(self, pred, node):
        """Nodes from `node` back to its source along the predecessors."""
        out = []
        while node >= 0 and len(out) <= self.n:
            out.append(node)
            node = pred[node]
        return np.array(out, np.int64)

    def components(self, among=None):
        """Component label (n,) of every node and the count; with `among` (n,) bool, of the
        subgraph of those nodes only (-1 for the others)."""
        a, b, _ = self._edges
        if among is not None:
            keep = among[a] & among[b]
            a, b = a[keep], b[keep]
        lab = min_labels(self.n, a, b)
        if among is None:
            inv = first_node_order(lab)
            return inv, int(inv.max()) + 1 if self.n else 0
        inv = first_node_order(lab, among)
        return inv, int(inv.max()) + 1 if among.any() else 0

    def neighbour_max(self, values):
        """The largest value among each node's neighbours (-inf for a node without any)."""
        a, b, _ = self._edges
        out = np.full(self.n, -np.inf)
        np.maximum.at(out, a, values[b])
        np.maximum.at(out, b, values[a])
        return out


def roots(pred):
    """The source node at the end of every node's predecessor chain (itself for sources)."""
    r = np.where(pred >= 0, pred, np.arange(len(pred)))
    while True:
        nxt = r[r]
        if np.array_equal(nxt, r):
            return r
        r = nxt


def min_labels(n, a, b):
    """Each of n nodes labelled with the smallest node of its component, for links a-b (each
    label hooked to the smaller one across a link, then every chain of labels shortened)."""
    lab = np.arange(n)
    while True:
        la, lb = lab[a], lab[b]
        diff = la != lb
        if not diff.any():
            return lab
        # a link whose ends share a label keeps them together from now on: it is dropped
        a, b, la, lb = a[diff], b[diff], la[diff], lb[diff]
        np.minimum.at(lab, np.maximum(la, lb), np.minimum(la, lb))
        while True:
            nxt = lab[lab]
            if np.array_equal(nxt, lab):
                break
            lab = nxt


def first_node_order(lab, among=None):
    """Components numbered 0, 1, ... in the order of their smallest node, from min_labels'
    labels (np.unique's inverse, without its sort); with `among` (n,) bool, the numbers of
    those nodes' components only (-1 for the other nodes)."""
    n = len(lab)
    first = lab == np.arange(n)
    if among is not None:
        first &= among
    number = np.cumsum(first) - 1
    out = number[lab]
    if among is not None:
        out[~among] = -1
    return out
