"""Float64 NumPy brute-force ray-triangle oracle (Moller-Trumbore), independent of the JAX kernels."""

from __future__ import annotations

import numpy as np


def closest_hit_f64(v0, v1, v2, origins, directions, t_max=np.inf, chunk=256):
    """Closest hit of every ray against every triangle in float64.

    Returns (t [N], tri [N], b1 [N], b2 [N], margin [N]): miss t = inf, tri = -1; ties in t go to the lower
    index. `margin` is the smallest barycentric coordinate of the hit (how far inside the triangle it lies,
    relative to its size), so tests can exclude rays that graze an edge.
    """
    v0, v1, v2 = (np.asarray(x, np.float64) for x in (v0, v1, v2))
    o = np.asarray(origins, np.float64)
    d = np.asarray(directions, np.float64)
    n = o.shape[0]
    t_out = np.full(n, np.inf)
    tri_out = np.full(n, -1, np.int64)
    b1_out = np.zeros(n)
    b2_out = np.zeros(n)
    margin = np.zeros(n)
    tm = np.broadcast_to(np.asarray(t_max, np.float64), (n,))
    if v0.shape[0] == 0:
        return t_out, tri_out, b1_out, b2_out, margin
    e1 = v1 - v0
    e2 = v2 - v0
    for s in range(0, n, chunk):
        oo = o[s : s + chunk, None, :]
        dd = d[s : s + chunk, None, :]
        p = np.cross(dd, e2[None])
        det = np.einsum("rtk,tk->rt", p, e1)
        ok = det != 0
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tv = oo - v0[None]
        u = np.einsum("rtk,rtk->rt", tv, p) * inv
        q = np.cross(tv, e1[None])
        v = np.einsum("rtk,rtk->rt", dd, q) * inv
        t = np.einsum("tk,rtk->rt", e2, q) * inv
        w = 1.0 - u - v
        hit = ok & (u >= 0) & (v >= 0) & (w >= 0) & (t > 0) & (t <= tm[s : s + chunk, None])
        t = np.where(hit, t, np.inf)
        best = np.argmin(t, axis=1)  # argmin takes the first (lowest index) among equal minima
        rows = np.arange(best.shape[0])
        bt = t[rows, best]
        found = np.isfinite(bt)
        t_out[s : s + chunk] = bt
        tri_out[s : s + chunk] = np.where(found, best, -1)
        b1_out[s : s + chunk] = np.where(found, u[rows, best], 0.0)
        b2_out[s : s + chunk] = np.where(found, v[rows, best], 0.0)
        margin[s : s + chunk] = np.where(found, np.minimum(np.minimum(u, v), w)[rows, best], 0.0)
    return t_out, tri_out, b1_out, b2_out, margin
