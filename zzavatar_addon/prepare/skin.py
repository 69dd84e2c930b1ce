"""The body's skin in a mesh: its largest connected part, the loose parts left out, its surface graph."""

from collections import Counter

import numpy as np

from ..core.errors import ZZError
from ..core.geodesic import min_labels
from .graph import SurfaceGraph
from .mesh import edges_of, subdivided, triangle_areas, unique_pairs, weld

MAX_NODES = 40_000          # larger skins are clustered into about this many graph nodes
FINE = 250                  # graph edges are cut to under a 250th of the mesh's size
MIN_VERTICES = 20           # a body needs at least this many vertices


class Skin:
    """The kept part of a mesh: triangle mask, vertex mask, its graph and each vertex's graph node."""

    def __init__(self, mesh, keep_tris, keep_verts, graph, triangles, node_of_vertex, left_out):
        self.mesh = mesh
        self.keep_tris = keep_tris
        self.keep_verts = keep_verts
        self.graph = graph
        self.triangles = triangles      # (T, 3) graph nodes: the skin's surface at the graph's resolution
        self.node_of_vertex = node_of_vertex
        self.left_out = left_out        # [(name, parts, vertices)] of the loose parts not kept


def find_skin(mesh, max_nodes=MAX_NODES):
    """Keep the largest connected part by area (vertices at one position count as one)."""
    v = mesh.vertices
    if len(v) < MIN_VERTICES or len(mesh.triangles) < MIN_VERTICES:
        raise ZZError(f"{len(v)} vertices and {len(mesh.triangles)} faces: too few for a body "
                      f"(at least {MIN_VERTICES} of each)", mesh.path)
    if not np.all(np.isfinite(v)):
        raise ZZError("the mesh has vertices at infinite or undefined positions", mesh.path)
    size = float(np.linalg.norm(v.max(0) - v.min(0)))
    if size <= 0:
        raise ZZError("every vertex of the mesh is at one point", mesh.path)
    welded, count = weld(v, size * 1e-6)
    tris = welded[mesh.triangles]
    good = (tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & (tris[:, 0] != tris[:, 2])
    edges = edges_of(tris[good])
    label = min_labels(count, edges[:, 0], edges[:, 1])
    area = triangle_areas(v, mesh.triangles)
    tri_label = label[tris[:, 0]]
    part_area = np.bincount(tri_label[good], area[good], minlength=count)
    main = int(np.argmax(part_area))
    keep_tris = good & (tri_label == main)
    left_out = _left_out(mesh, tri_label, good, main)
    keep_verts = np.zeros(len(v), bool)
    keep_verts[mesh.triangles[keep_tris].ravel()] = True
    graph, triangles, node_of_welded = _graph(v, welded, count, tris[keep_tris], area[keep_tris], size, max_nodes)
    node_of_vertex = np.where(keep_verts, node_of_welded[welded], -1)
    return Skin(mesh, keep_tris, keep_verts, graph, triangles, node_of_vertex, left_out)


def _left_out(mesh, tri_label, good, main):
    """(group name, parts, vertices) of every part but the main one, by its most common group."""
    names = {}
    others = np.flatnonzero(good & (tri_label != main))
    for part in np.unique(tri_label[others]):
        tris = others[tri_label[others] == part]
        group = Counter(mesh.tri_groups[tris].tolist()).most_common(1)[0][0]
        name = mesh.group_names[group] if group < len(mesh.group_names) and mesh.group_names[group] else "unnamed"
        verts = len(np.unique(mesh.triangles[tris]))
        parts, total = names.get(name, (0, 0))
        names[name] = (parts + 1, total + verts)
    return sorted(((n, p, c) for n, (p, c) in names.items()), key=lambda x: -x[2])


def _graph(v, welded, count, wtris, area, size, max_nodes):
    """The graph on welded vertices (cut finer when coarse, clustered into voxels when there are more
    than max_nodes), and its triangles."""
    pos = np.zeros((count, 3))
    np.add.at(pos, welded, v)
    pos /= np.maximum(np.bincount(welded, minlength=count), 1)[:, None]
    # A coarse mesh is cut finer (its shape unchanged) so that slices across it hold nodes.
    while len(wtris) * 4 <= 2.5 * max_nodes and _median_edge(pos, wtris) > size / FINE:
        pos, wtris = subdivided(pos, wtris)
        count = len(pos)
        area = triangle_areas(pos, wtris)
    used = np.unique(wtris)
    node = np.full(count, -1)
    if len(used) > max_nodes:
        total = float(area.sum())
        cell = np.sqrt(total / max_nodes) * 0.9
        node[used], _ = weld(pos[used], cell)
    else:
        node[used] = np.arange(len(used))
    n = int(node.max()) + 1
    node_area = np.zeros(n)
    for k in range(3):
        np.add.at(node_area, node[wtris[:, k]], area / 3.0)
    vert_area = np.zeros(count)
    for k in range(3):
        np.add.at(vert_area, wtris[:, k], area / 3.0)
    points = np.zeros((n, 3))
    np.add.at(points, node[used], pos[used] * vert_area[used, None])
    points /= np.maximum(node_area, 1e-300)[:, None]
    e = unique_pairs(node[edges_of(wtris)])
    t = node[wtris]
    t = t[(t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 0] != t[:, 2])]
    return SurfaceGraph(points, node_area, e[:, 0], e[:, 1]), t, node


def _median_edge(pos, tris):
    return float(np.median(np.linalg.norm(pos[tris[:, 0]] - pos[tris[:, 1]], axis=1)))
