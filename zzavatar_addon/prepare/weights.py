"""Skin weights without bone heat: the nearest bones by distance to their segments, with a smooth falloff."""

import numpy as np

NEAREST = 3             # bones sharing a vertex
FALLOFF = 0.35          # a bone this share farther than the nearest weighs 1/e as much
CHUNK = 65536           # vertices per block (bounded memory on big meshes)


def segment_distances(points, heads, tails):
    """Distance (P, B) from every point to every bone segment."""
    d = tails - heads
    length2 = np.maximum((d * d).sum(1), 1e-24)
    rel = points[:, None, :] - heads[None]
    t = np.clip((rel * d[None]).sum(-1) / length2, 0.0, 1.0)
    return np.linalg.norm(rel - t[..., None] * d[None], axis=-1)


def nearest_bone_weights(points, heads, tails, progress=None):
    """(P, B) weights, rows summing to 1: each point on its NEAREST closest bones, falling off smoothly."""
    points = np.asarray(points, float)
    out = np.zeros((len(points), len(heads)))
    keep = min(NEAREST, len(heads))
    for start in range(0, len(points), CHUNK):
        d = segment_distances(points[start:start + CHUNK], heads, tails)
        near = np.argsort(d, axis=1)[:, :keep]
        dn = np.take_along_axis(d, near, 1)
        scale = FALLOFF * np.maximum(dn[:, :1], 1e-9 + 1e-3 * dn[:, -1:])
        w = np.exp(-(dn - dn[:, :1]) / scale)
        w /= w.sum(1, keepdims=True)
        np.put_along_axis(out[start:start + CHUNK], near, w, 1)
        if progress:
            progress(min(start + CHUNK, len(points)), len(points))
    return out


def strongest(weights):
    """Index of the strongest bone per row, -1 where a row has no weight."""
    best = np.argmax(weights, axis=1)
    return np.where(weights.max(axis=1) > 0, best, -1)
