"""A mesh's surface graph: nodes carrying surface areas, edges along the surface (the geodesics
are core/geodesic.py's)."""

import numpy as np

from ..core.geodesic import FAR, Graph


class SurfaceGraph(Graph):
    """Nodes at `points` (n, 3) carrying surface `area` (n,), linked by edges a-b along the surface."""

    def __init__(self, points, area, a, b):
        points = np.asarray(points, dtype=np.float64)
        super().__init__(points, a, b, np.linalg.norm(points[a] - points[b], axis=1))
        self.area = np.asarray(area, dtype=np.float64)

    def distances(self, sources, limit=FAR):
        """Geodesic distance (n,) from the source nodes; nodes beyond `limit` stay at FAR."""
        return self.dijkstra(sources, limit=limit)[0]
