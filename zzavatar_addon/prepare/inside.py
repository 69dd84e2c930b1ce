"""Whether points lie inside a closed (or nearly closed) triangle mesh: ray crossings, by majority."""

import numpy as np

# Seven directions spread over the sphere (none along a file axis, where meshes have edges).
DIRECTIONS = np.array([[0.12, 0.05, 0.99], [0.11, -0.06, -0.99], [0.99, 0.09, 0.07], [-0.98, 0.13, -0.11],
                       [0.07, 0.99, -0.1], [-0.09, -0.99, 0.12], [0.57, -0.58, 0.58]])
DIRECTIONS = DIRECTIONS / np.linalg.norm(DIRECTIONS, axis=1, keepdims=True)


class Surface:
    """Triangles (T, 3, 3) ready for ray casting."""

    def __init__(self, tri):
        self.a = np.ascontiguousarray(tri[:, 0])
        self.e1 = tri[:, 1] - tri[:, 0]
        self.e2 = tri[:, 2] - tri[:, 0]

    def hits(self, origin, direction):
        """Distances along the line (both ways) where it crosses the triangles, sorted (Moller-Trumbore)."""
        p = np.cross(direction, self.e2)
        det = np.einsum("ij,ij->i", self.e1, p)
        ok = np.abs(det) > 1e-18
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s = origin - self.a
        u = np.einsum("ij,ij->i", s, p) * inv
        q = np.cross(s, self.e1)
        v = (q @ direction) * inv
        t = np.einsum("ij,ij->i", self.e2, q) * inv
        return np.sort(t[ok & (u >= 0) & (v >= 0) & (u + v <= 1)])

    def inside(self, points):
        """(P,) bool: inside when most of seven rays cross the surface an odd number of times (a mesh
        with holes, such as open eyes or a mouth, fools a few of them)."""
        out = []
        for point in np.atleast_2d(points):
            odd = sum(int(np.count_nonzero(self.hits(point, d) > 0)) % 2 for d in DIRECTIONS)
            out.append(odd >= 4)
        return np.array(out)

    def longest_inside(self, origin, direction):
        """Midpoint of the longest stretch of the line through origin inside the mesh, or None."""
        t = self.hits(origin, np.asarray(direction, float))
        if len(t) < 2:
            return None
        pairs = t[: len(t) // 2 * 2].reshape(-1, 2)
        k = int(np.argmax(pairs[:, 1] - pairs[:, 0]))
        return origin + direction * pairs[k].mean()

    def inside_stretch(self, origin, direction):
        """Midpoint of the stretch of the line through origin inside the mesh that holds origin (else
        the longest), or None."""
        t = self.hits(origin, np.asarray(direction, float))
        if len(t) < 2:
            return None
        pairs = t[: len(t) // 2 * 2].reshape(-1, 2)
        holding = np.flatnonzero((pairs[:, 0] <= 0) & (pairs[:, 1] >= 0))
        k = int(holding[0]) if len(holding) else int(np.argmax(pairs[:, 1] - pairs[:, 0]))
        return origin + direction * pairs[k].mean()

    def pulled_inside(self, point, reference, samples=24):
        """The point if it is inside, else the point between `reference` and it where the mesh is left,
        moved back a fifth of the way (or the reference when even that is outside)."""
        if self.inside(point)[0]:
            return point
        path = reference + np.linspace(0.0, 1.0, samples)[:, None] * (point - reference)
        ok = self.inside(path)
        last = int(np.argmin(ok)) - 1 if not ok.all() else samples - 1
        if last < 0:
            return reference
        return reference + 0.8 * (path[last] - reference)


def inside(points, vertices, triangles):
    """(P,) bool: whether each point is inside the mesh of these vertices and triangles."""
    return Surface(np.asarray(vertices, float)[np.asarray(triangles)]).inside(points)
