"""Host-side BVH build: binned SAH over triangles in NumPy, flattened into arrays.

This module owns the acceleration structure's construction and layout. It runs outside `jit` and knows
nothing of JAX, rays or shading; `jaxss.trace` traverses what it builds.

Layout (depth-first, so a node's left child is the next node):
  lo, hi   [N, 3] float32  node bounds, rounded outward from the float64 build so they stay conservative
  left     [N] int32       left child index, or -1 for a leaf
  right    [N] int32       right child index, or -1 for a leaf
  first    [N] int32       first triangle slot of a leaf (into `order`), 0 for inner nodes
  count    [N] int32       triangle count of a leaf, 0 for inner nodes
  order    [T] int32       slot -> original triangle index; a leaf owns slots [first, first + count)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N_BINS = 16


@dataclass(frozen=True)
class BVH:
    """A BVH flattened into host arrays (NumPy), nodes numbered depth-first: a node's left child is the next node.

    Attributes:
        lo, hi: [N, 3] float32 node bounds, rounded outward from the float64 build so they stay conservative.
        left: [N] int32 left child index, or -1 for a leaf.
        right: [N] int32 right child index, or -1 for a leaf.
        first: [N] int32 first triangle slot of a leaf (into `order`), 0 for inner nodes.
        count: [N] int32 triangle count of a leaf, 0 for inner nodes.
        order: [T] int32 slot -> original triangle index; a leaf owns slots [first, first + count).
        depth: the number of levels of the tree (1 for a single leaf).
        max_leaf: the `max_leaf` the tree was built with.
    """

    lo: np.ndarray
    hi: np.ndarray
    left: np.ndarray
    right: np.ndarray
    first: np.ndarray
    count: np.ndarray
    order: np.ndarray
    depth: int
    max_leaf: int

    @property
    def n_nodes(self) -> int:
        return int(self.lo.shape[0])


def _area(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    e = np.maximum(hi - lo, 0.0)
    return 2.0 * (e[..., 0] * e[..., 1] + e[..., 1] * e[..., 2] + e[..., 2] * e[..., 0])


# Nodes with at most this many triangles find their binned split by sorting their own bins instead of
# scanning all N_BINS: the same candidates and costs, less work for the many small nodes deep in the tree.
_SWEEP_MAX = 16
# Most (node, axis, bin) cells scanned at once, to bound the temporary arrays.
_CHUNK_CELLS = 1 << 18


def _area_cm(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """`_area` for component-major bounds [3, ...]."""
    e0, e1, e2 = np.maximum(hi - lo, 0.0)
    return 2.0 * (e0 * e1 + e1 * e2 + e2 * e0)


def _scan(x: np.ndarray, op, axis: int, reverse: bool = False) -> np.ndarray:
    """Inclusive scan of `op` along a short axis, one slice at a time (faster than ufunc.accumulate here)."""
    x = np.moveaxis(x, axis, 0)
    out = np.empty_like(x)
    idx = range(x.shape[0] - 1, -1, -1) if reverse else range(x.shape[0])
    prev = None
    for i in idx:
        if prev is None:
            out[i] = x[i]
        else:
            op(out[prev], x[i], out=out[i])
        prev = i
    return np.moveaxis(out, 0, axis)


def _ranges(start: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Concatenation of arange(start[j], start[j] + n[j]) over j."""
    base = np.cumsum(n) - n
    return np.repeat(start - base, n) + np.arange(int(n.sum()))


def _binned(lt, ht, b, start, n):
    """Binned SAH for nodes scanned over all bins. Returns per node the best cost (inf: none), axis and bin.

    lt, ht [3, n_tri] are the level's triangle bounds (component-major), b [n_tri, 3] their bins; node j
    owns rows [start[j], start[j] + n[j]).
    """
    m = n.shape[0]
    best = np.empty(m)
    arg = np.empty(m, np.int64)
    per_chunk = max(1, _CHUNK_CELLS // (3 * N_BINS))
    for a in range(0, m, per_chunk):
        z = min(a + per_chunk, m)
        k = z - a
        rows = _ranges(start[a:z], n[a:z])
        lab = np.repeat(np.arange(k), n[a:z])
        lanes = 3 * k
        cells = N_BINS * lanes
        # cell = bin * lanes + node * 3 + axis: scans over bins then run with the lanes contiguous
        key = b[rows] * lanes + (lab[:, None] * 3 + np.arange(3))
        counts = np.zeros(cells, np.int64)
        blo = np.full((3, cells), np.inf)
        bhi = np.full((3, cells), -np.inf)
        tl, th = lt[:, rows], ht[:, rows]
        for axis in range(3):
            ka = key[:, axis]
            counts += np.bincount(ka, minlength=cells)
            for c in range(3):
                np.minimum.at(blo[c], ka, tl[c])
                np.maximum.at(bhi[c], ka, th[c])
        counts = counts.reshape(N_BINS, lanes)
        blo = blo.reshape(3, N_BINS, lanes)
        bhi = bhi.reshape(3, N_BINS, lanes)
        # split after bin s: left = bins <= s (prefix), right = bins > s (suffix)
        llo = _scan(blo[:, :-1], np.minimum, 1)
        lhi = _scan(bhi[:, :-1], np.maximum, 1)
        rlo = _scan(blo[:, 1:], np.minimum, 1, reverse=True)
        rhi = _scan(bhi[:, 1:], np.maximum, 1, reverse=True)
        lc = np.cumsum(counts[:-1], 0)
        rc = np.repeat(n[a:z], 3)[None] - lc
        cost = _area_cm(llo, lhi) * lc + _area_cm(rlo, rhi) * rc
        cost = np.where((lc > 0) & (rc > 0), cost, np.inf)
        # [bin, node, axis] -> [node, axis * bin]; argmin takes the lowest axis, then the lowest bin, on ties
        cost = cost.reshape(N_BINS - 1, k, 3).transpose(1, 2, 0).reshape(k, -1)
        arg[a:z] = np.argmin(cost, 1)
        best[a:z] = cost[np.arange(k), arg[a:z]]
    axis, s = np.divmod(arg, N_BINS - 1)
    return best, axis, s


def _sorted_bins(lt, ht, b, start, n, width):
    """Same result as `_binned` for nodes of at most `width` triangles, found by sorting each node's bins.

    Splitting after any bin between two occupied ones gives the same partition and cost, and the first
    of them is the occupied one, so the candidates are the boundaries between distinct bins in sorted order.
    """
    m = n.shape[0]
    j = np.arange(width)
    valid = j < n[:, None]
    rows = start[:, None] + np.where(valid, j, 0)  # [m, width]
    n_left = j[:-1] + 1
    n_right = n[:, None] - n_left
    cost = np.empty((m, 3, width - 1))
    split_bin = np.empty((m, 3, width - 1), np.int64)
    for axis in range(3):
        key = np.where(valid, b[rows, axis], N_BINS)  # padding sorts last
        perm = np.argsort(key, axis=1, kind="stable")
        ks = np.take_along_axis(key, perm, 1)
        r = np.take_along_axis(rows, perm, 1)
        v = ks < N_BINS
        tl = np.where(v, lt[:, r], np.inf)  # [3, m, width]
        th = np.where(v, ht[:, r], -np.inf)
        llo = _scan(tl[:, :, :-1], np.minimum, 2)
        lhi = _scan(th[:, :, :-1], np.maximum, 2)
        rlo = _scan(tl[:, :, 1:], np.minimum, 2, reverse=True)
        rhi = _scan(th[:, :, 1:], np.maximum, 2, reverse=True)
        c = _area_cm(llo, lhi) * n_left + _area_cm(rlo, rhi) * n_right
        ok = v[:, 1:] & (ks[:, 1:] != ks[:, :-1])
        cost[:, axis] = np.where(ok, c, np.inf)
        split_bin[:, axis] = ks[:, :-1]
    cost = cost.reshape(m, -1)
    arg = np.argmin(cost, 1)
    best = cost[np.arange(m), arg]
    return best, arg // (width - 1), split_bin.reshape(m, -1)[np.arange(m), arg]


def _best_splits(lo, hi, cen, start, n, lab):
    """Binned SAH over the three axes for every node of a level at once.

    lo, hi, cen [n_tri, 3] are the level's triangles grouped by node (node j owns rows
    [start[j], start[j] + n[j]), lab [n_tri] its node). Returns per node the best cost (inf when no split
    separates the centroids) and per triangle whether it falls left of that split (bin <= s).
    """
    m = n.shape[0]
    clo = np.minimum.reduceat(cen, start, axis=0)
    chi = np.maximum.reduceat(cen, start, axis=0)
    extent = chi - clo
    spread = extent > 0
    scale = np.where(spread, N_BINS / np.where(spread, extent, 1.0), 0.0)
    b = ((cen - clo[lab]) * scale[lab]).astype(np.int64)
    np.clip(b, 0, N_BINS - 1, out=b)
    lt = np.ascontiguousarray(lo.T)
    ht = np.ascontiguousarray(hi.T)
    best = np.full(m, np.inf)
    axis = np.zeros(m, np.int64)
    s = np.zeros(m, np.int64)
    groups = [(n > _SWEEP_MAX, None)]
    width = 2
    while width <= _SWEEP_MAX:
        groups.append(((n > width // 2) & (n <= width), width))
        width *= 2
    for sel, width in groups:
        ids = np.flatnonzero(sel)
        if ids.size == 0:
            continue
        if width is None:
            res = _binned(lt, ht, b, start[ids], n[ids])
        else:
            res = _sorted_bins(lt, ht, b, start[ids], n[ids], width)
        best[ids], axis[ids], s[ids] = res
    go_left = b[np.arange(lab.shape[0]), axis[lab]] <= s[lab]
    return best, go_left


def build_bvh(v0: np.ndarray, v1: np.ndarray, v2: np.ndarray, max_leaf: int = 4) -> BVH:
    """Build a binned-SAH BVH over triangles given by their vertices (host side, NumPy).

    Degenerate triangles are kept (the intersection test never reports them). An empty input gives one
    empty leaf, so traversal has the same shapes as for any other scene.

    The tree is built one level at a time, every node of a level at once, then renumbered depth-first.
    A node with at most `max_leaf` triangles is a leaf (a traversal step tests a whole leaf at once, so a
    split would only add steps); a larger node takes its best SAH split, or is halved in list order when all its
    centroids coincide. Children keep their parent's triangle order.

    Args:
        v0, v1, v2: [T, 3] the triangles' vertices, float64 world space.
        max_leaf: the largest triangle count of a leaf.

    Returns:
        The `BVH`; its bounds are rounded outward to float32.
    """
    t = v0.shape[0]
    if t == 0:
        z = np.zeros((1, 3), np.float32)
        neg = np.full(1, -1, np.int32)
        zero = np.zeros(1, np.int32)
        return BVH(z, z, neg, neg, zero, zero, np.zeros(0, np.int32), 1, max_leaf)
    tlo = np.minimum(np.minimum(v0, v1), v2)
    thi = np.maximum(np.maximum(v0, v1), v2)
    cen = 0.5 * (tlo + thi)

    # Breadth-first build. `tri` holds the level's triangles grouped by node, node j owning
    # tri[start[j] : start[j] + n[j]]; the children of the k-th split node are nodes 2k, 2k + 1 of the
    # next level. Per level we keep the node bounds, counts, split flags and the triangles of its leaves.
    levels = []
    tri = np.arange(t)
    n = np.array([t], np.int64)
    while n.size:
        m = n.size
        start = np.cumsum(n) - n
        lab = np.repeat(np.arange(m), n)
        lo_t, hi_t = tlo[tri], thi[tri]
        lo = np.minimum.reduceat(lo_t, start, axis=0)
        hi = np.maximum.reduceat(hi_t, start, axis=0)
        cost, go_left = _best_splits(lo_t, hi_t, cen[tri], start, n, lab)
        separable = np.isfinite(cost)
        split = (n > max_leaf) & separable
        # All centroids coincide: split in the middle of the node's list.
        halve = (n > max_leaf) & ~separable
        split |= halve
        rank = np.arange(tri.shape[0]) - start[lab]
        go_left = np.where(halve[lab], rank < n[lab] // 2, go_left)

        is_leaf_t = ~split[lab]
        levels.append((lo, hi, n, split, tri[is_leaf_t]))

        # Stable partition of the split nodes' triangles into their children, left child first.
        keep = ~is_leaf_t
        tri, lab, go_left = tri[keep], lab[keep], go_left[keep]
        child = 2 * (np.cumsum(split) - 1)[lab] + (~go_left)
        n = np.bincount(child, minlength=2 * int(split.sum()))
        tri = tri[np.argsort(child, kind="stable")]

    # Subtree sizes bottom-up, then depth-first numbering and slot ranges top-down.
    depth = len(levels)
    sizes = [None] * depth
    sizes[-1] = np.ones(levels[-1][2].size, np.int64)
    for d in range(depth - 2, -1, -1):
        sz = np.ones(levels[d][2].size, np.int64)
        sz[levels[d][3]] += sizes[d + 1][0::2] + sizes[d + 1][1::2]
        sizes[d] = sz
    n_nodes = int(sizes[0][0])
    lo_all = np.empty((n_nodes, 3))
    hi_all = np.empty((n_nodes, 3))
    left = np.full(n_nodes, -1, np.int32)
    right = np.full(n_nodes, -1, np.int32)
    first = np.zeros(n_nodes, np.int32)
    count = np.zeros(n_nodes, np.int32)
    order = np.empty(t, np.int32)
    pre = np.zeros(1, np.int64)
    slot = np.zeros(1, np.int64)
    for d, (lo, hi, n, split, leaf_tri) in enumerate(levels):
        lo_all[pre], hi_all[pre] = lo, hi
        leaf = ~split
        first[pre[leaf]] = slot[leaf]
        count[pre[leaf]] = n[leaf]
        nl = n[leaf]
        base = np.cumsum(nl) - nl
        order[np.repeat(slot[leaf] - base, nl) + np.arange(leaf_tri.shape[0])] = leaf_tri
        if d + 1 == depth:
            break
        ps, ss = pre[split], slot[split]
        n_next = levels[d + 1][2]
        nxt_pre = np.empty(n_next.size, np.int64)
        nxt_slot = np.empty(n_next.size, np.int64)
        nxt_pre[0::2] = ps + 1
        nxt_pre[1::2] = ps + 1 + sizes[d + 1][0::2]
        nxt_slot[0::2] = ss
        nxt_slot[1::2] = ss + n_next[0::2]
        left[ps] = nxt_pre[0::2]
        right[ps] = nxt_pre[1::2]
        pre, slot = nxt_pre, nxt_slot

    return BVH(
        lo=np.nextafter(lo_all.astype(np.float32), np.float32(-np.inf)),
        hi=np.nextafter(hi_all.astype(np.float32), np.float32(np.inf)),
        left=left,
        right=right,
        first=first,
        count=count,
        order=order,
        depth=depth,
        max_leaf=max_leaf,
    )
