"""Triangle meshes for fitting: reading an OBJ fast, welding, connected parts, vertex areas."""

from pathlib import Path

import numpy as np

from ..core.errors import ZZError
from ..core.files import read_bytes

MAX_VERTICES = 5_000_000      # beyond this a mesh is refused before it is read in full


class Mesh:
    """Vertices (V, 3), triangles (T, 3), and each triangle's OBJ group name index."""

    def __init__(self, vertices, triangles, tri_groups=None, group_names=("",), path=None):
        self.vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
        self.triangles = np.asarray(triangles, dtype=np.int64).reshape(-1, 3)
        self.tri_groups = (np.zeros(len(self.triangles), np.int64) if tri_groups is None
                           else np.asarray(tri_groups, dtype=np.int64))
        self.group_names = tuple(group_names)
        self.path = path

    def transformed(self, matrix, offset=(0.0, 0.0, 0.0)):
        """The same mesh with vertices v @ matrix.T + offset."""
        v = self.vertices @ np.asarray(matrix, float).T + np.asarray(offset, float)
        return Mesh(v, self.triangles, self.tri_groups, self.group_names, self.path)


def read_obj(path, max_vertices=MAX_VERTICES):
    """An OBJ's vertices and faces (fan-triangulated) with their `g` groups; ZZError when there is no mesh."""
    path = Path(path)
    text = read_bytes(path).decode("utf-8", errors="replace")
    count = text.count("\nv ") + text.startswith("v ")
    if count > max_vertices:
        raise ZZError(f"{count} vertices: more than the {max_vertices} a mesh to prepare may have "
                      "(decimate it first)", path)
    verts, tris, groups, names = [], [], [], {"": 0}
    current = 0
    for no, line in enumerate(text.splitlines(), 1):
        if line.startswith("v "):
            fields = line.split()
            try:
                verts.append((float(fields[1]), float(fields[2]), float(fields[3])))
            except (IndexError, ValueError):
                raise ZZError("a 'v' line needs three numbers", path, no) from None
        elif line.startswith("f "):
            try:
                idx = [int(tok.split("/")[0]) for tok in line.split()[1:]]
            except ValueError:
                raise ZZError("bad face line", path, no) from None
            idx = [i - 1 if i > 0 else len(verts) + i for i in idx]
            if len(idx) < 3 or min(idx) < 0 or max(idx) >= len(verts):
                raise ZZError("a face refers to a missing vertex or has fewer than 3", path, no)
            for k in range(1, len(idx) - 1):
                tris.append((idx[0], idx[k], idx[k + 1]))
                groups.append(current)
        elif line.startswith("g ") or line.startswith("o "):
            current = names.setdefault(line[2:].strip(), len(names))
    if not verts or not tris:
        raise ZZError("no mesh in file (no vertices or no faces)", path)
    return Mesh(verts, tris, groups, sorted(names, key=names.get), path)


def weld(vertices, tolerance):
    """Index of the welded vertex for each vertex (positions within `tolerance` merge), and the count."""
    keys = np.floor(np.asarray(vertices) / tolerance).astype(np.int64)
    keys -= keys.min(axis=0)
    span = keys.max(axis=0) + 1
    if np.prod(span.astype(float)) < 2.0 ** 62:      # one integer per cell: a fast 1-D unique
        keys = (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]
        _, inverse = np.unique(keys, return_inverse=True)
    else:
        _, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    return inverse, int(inverse.max()) + 1 if len(inverse) else 0


def triangle_areas(vertices, triangles):
    """Area of every triangle."""
    p = vertices[triangles]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)


def edges_of(triangles):
    """Unique undirected edges (E, 2) of triangles."""
    e = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    return unique_pairs(e)


def unique_pairs(e):
    """The distinct undirected pairs (P, 2) among e (E, 2), smaller index first, none of a node with itself."""
    e = np.sort(np.asarray(e, np.int64), axis=1)
    e = e[e[:, 0] != e[:, 1]]
    if len(e) == 0:
        return e
    n = int(e.max()) + 1
    keys = np.sort(e[:, 0] * n + e[:, 1])          # (sorting beats numpy 2's hashed unique here)
    keys = keys[np.r_[True, keys[1:] != keys[:-1]]]
    return np.stack([keys // n, keys % n], axis=1)


def subdivided(points, triangles):
    """Each triangle cut into four at its edge midpoints: (points, triangles); old points keep their index."""
    e = np.sort(np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]]), axis=1)
    unique, inverse = np.unique(e, axis=0, return_inverse=True)
    inverse = inverse.reshape(3, -1) + len(points)
    mids = 0.5 * (points[unique[:, 0]] + points[unique[:, 1]])
    a, b, c = triangles.T
    ab, bc, ca = inverse
    tris = np.concatenate([np.stack(t, 1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return np.vstack([points, mids]), tris
