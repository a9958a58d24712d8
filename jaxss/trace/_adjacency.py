"""Triangle adjacency across edges (host side, NumPy): the neighbour of each triangle across each of its edges.

The silhouette test of SAS needs, per frame, the edges whose two triangles face the camera differently. The
neighbours are found once per scene: vertices are merged by exact position (a mesh split along seams, as the
built-in primitives are at their corners and uv seams, still joins there), and two triangles of one object that
share an edge's two merged vertices are neighbours across it. An edge with no second triangle, or with more
than two (not a 2-manifold there), or shared by two triangles wound in opposite senses, has no neighbour: every
view counts it as a silhouette, which only flags more.
"""

from __future__ import annotations

import numpy as np


def edge_neighbours(vertices: np.ndarray, faces: np.ndarray, obj: np.ndarray) -> np.ndarray:
    """The neighbour of each triangle across each edge, within its object.

    Edge i of triangle (a, b, c) is the one opposite corner i: (b, c), (c, a), (a, b), the order of the edge
    planes in `jaxss.trace.CameraTiles.planes`.

    Args:
        vertices: [V, 3] vertex positions.
        faces: [T, 3] vertex indices.
        obj: [T] the object of each triangle.

    Returns:
        int32 [T, 3]: the neighbouring triangle's index, or -1 (a boundary or non-manifold edge, an edge whose two
        corners merge (a degenerate triangle's), or one the two triangles run in the same direction).
    """
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    t = f.shape[0]
    out = np.full((t, 3), -1, np.int32)
    if t == 0:
        return out
    _, merged = np.unique(np.asarray(vertices, np.float64).reshape(-1, 3), axis=0, return_inverse=True)
    m = merged.reshape(-1)[f]  # [T, 3] merged corners
    u = np.stack([m[:, 1], m[:, 2], m[:, 0]], 1).reshape(-1)  # edge i: corners i + 1, i + 2
    v = np.stack([m[:, 2], m[:, 0], m[:, 1]], 1).reshape(-1)
    lo, hi = np.minimum(u, v), np.maximum(u, v)
    o = np.repeat(np.asarray(obj, np.int64).reshape(-1), 3)
    keys = np.stack([o, lo, hi], 1)
    _, group, count = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    group = group.reshape(-1)
    order = np.argsort(group, kind="stable")
    g_sorted = group[order]
    # edges of a group of exactly two (a manifold edge of two distinct triangles) are each other's neighbour
    pair = (count[g_sorted] == 2) & (lo[order] != hi[order])
    first = pair & np.concatenate([[True], g_sorted[1:] != g_sorted[:-1]])
    a = order[first]
    b = order[np.flatnonzero(first) + 1]
    # the two triangles must run the edge in opposite directions (wound alike): across a flipped one the sign of
    # V says nothing of facing, so it has no neighbour there and its edge always counts as a silhouette
    ok = (a // 3 != b // 3) & (u[a] == v[b])
    flat = out.reshape(-1)
    flat[a[ok]] = b[ok] // 3
    flat[b[ok]] = a[ok] // 3
    return out
