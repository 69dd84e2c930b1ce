"""Whether points lie inside a closed (or nearly closed) triangle mesh: ray crossings, by majority."""

import numpy as np

# Seven directions spread over the sphere (none along a file axis, where meshes have edges).
DIRECTIONS = np.array([[0.12, 0.05, 0.99], [0.11, -0.06, -0.99], [0.99, 0.09, 0.07], [-0.98, 0.13, -0.11],
                       [0.07, 0.99, -0.1], [-0.09, -0.99, 0.12], [0.57, -0.58, 0.58]])
DIRECTIONS = DIRECTIONS / np.linalg.norm(DIRECTIONS, axis=1, keepdims=True)


def crossings(origin, direction, tri):
    """How many triangles (T, 3, 3) the ray from origin along direction crosses."""
    return int(np.count_nonzero(hits(origin, direction, tri) > 0))


def inside(points, vertices, triangles):
    """(P,) bool: inside when most of seven rays cross the surface an odd number of times (a mesh with
    holes, such as open eyes or a mouth, fools a few of them)."""
    tri = np.asarray(vertices, float)[np.asarray(triangles)]
    out = []
    for point in np.atleast_2d(points):
        odd = sum(crossings(point, d, tri) % 2 for d in DIRECTIONS)
        out.append(odd >= 4)
    return np.array(out)


def hits(origin, direction, tri):
    """Distances along the line (both ways) where it crosses the triangles (T, 3, 3), sorted (Moller-Trumbore)."""
    e1 = tri[:, 1] - tri[:, 0]
    e2 = tri[:, 2] - tri[:, 0]
    p = np.cross(direction, e2)
    det = (e1 * p).sum(1)
    ok = np.abs(det) > 1e-18
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origin - tri[:, 0]
    u = (s * p).sum(1) * inv
    q = np.cross(s, e1)
    v = (q @ direction) * inv
    t = (e2 * q).sum(1) * inv
    return np.sort(t[ok & (u >= 0) & (v >= 0) & (u + v <= 1)])


def longest_inside(origin, direction, tri):
    """Midpoint of the longest stretch of the line through origin that lies inside the mesh, or None."""
    t = hits(origin, np.asarray(direction, float), tri)
    if len(t) < 2:
        return None
    pairs = t[: len(t) // 2 * 2].reshape(-1, 2)
    k = int(np.argmax(pairs[:, 1] - pairs[:, 0]))
    return origin + direction * pairs[k].mean()


def pulled_inside(point, reference, tri, samples=24):
    """The point if it is inside, else the point between `reference` and it where the mesh is left,
    moved back a fifth of the way (or the reference when even that is outside)."""
    if inside(point, tri_vertices(tri), tri_faces(tri))[0]:
        return point
    path = reference + np.linspace(0.0, 1.0, samples)[:, None] * (point - reference)
    ok = inside(path, tri_vertices(tri), tri_faces(tri))
    last = int(np.argmin(ok)) - 1 if not ok.all() else samples - 1
    if last < 0:
        return reference
    return reference + 0.8 * (path[last] - reference)


def tri_vertices(tri):
    return tri.reshape(-1, 3)


def tri_faces(tri):
    return np.arange(len(tri) * 3).reshape(-1, 3)
