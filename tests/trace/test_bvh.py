"""BVH build: layout and structural invariants of `jaxss.trace.build_bvh` (host side, NumPy only)."""

from __future__ import annotations

import numpy as np
import pytest

from jaxss.trace import BVH, build_bvh
from jaxss.trace import _bvh as bvh_mod

FIELDS = ("lo", "hi", "left", "right", "first", "count", "order")


def _soup(n: int, seed: int) -> np.ndarray:
    """n random triangles [n, 3 vertices, 3]: small triangles scattered in a box, a few clusters."""
    rng = np.random.default_rng(seed)
    centre = rng.uniform(-5.0, 5.0, (n, 1, 3))
    centre[: n // 3] *= 0.01  # a dense cluster next to the sparse rest
    return centre + rng.normal(0.0, 0.3, (n, 3, 3))


def _build(tris: np.ndarray, max_leaf: int) -> BVH:
    return build_bvh(tris[:, 0], tris[:, 1], tris[:, 2], max_leaf=max_leaf)


def _check(b: BVH, tris: np.ndarray, max_leaf: int) -> None:
    t = tris.shape[0]
    nn = b.n_nodes
    assert b.max_leaf == max_leaf
    assert b.lo.shape == b.hi.shape == (nn, 3)
    assert b.lo.dtype == b.hi.dtype == np.float32
    for f in ("left", "right", "first", "count", "order"):
        assert getattr(b, f).dtype == np.int32, f
    for f in ("left", "right", "first", "count"):
        assert getattr(b, f).shape == (nn,), f
    assert b.order.shape == (t,)

    # every triangle appears exactly once
    assert np.array_equal(np.sort(b.order), np.arange(t))

    leaf = b.left < 0
    inner = ~leaf
    assert np.array_equal(leaf, b.right < 0)
    assert np.all(b.count[leaf] <= max_leaf)
    assert np.all(b.count[leaf] >= 1)
    assert np.all(b.first[inner] == 0) and np.all(b.count[inner] == 0)

    # depth-first layout: left child is the next node, right child after the left subtree
    idx = np.flatnonzero(inner)
    assert np.all(b.left[idx] == idx + 1)
    assert np.all(b.right[idx] > b.left[idx])
    assert np.all(b.right[idx] < nn)

    # connected: every node reached from the root exactly once; depth is the real maximum depth
    seen = np.zeros(nn, np.int64)
    size = np.ones(nn, np.int64)
    node_depth = np.zeros(nn, np.int64)
    seen[0] = 1
    node_depth[0] = 1
    stack = [0]
    post = []
    while stack:
        i = stack.pop()
        post.append(i)
        if b.left[i] >= 0:
            for c in (b.left[i], b.right[i]):
                seen[c] += 1
                node_depth[c] = node_depth[i] + 1
                stack.append(int(c))
    assert np.all(seen == 1)
    assert b.depth == node_depth.max()
    for i in reversed(post):
        if b.left[i] >= 0:
            size[i] = 1 + size[b.left[i]] + size[b.right[i]]
    assert size[0] == nn
    assert np.all(b.right[idx] == b.left[idx] + size[b.left[idx]])

    # leaves own consecutive slot ranges in node order that tile [0, T)
    cnt = b.count[leaf].astype(np.int64)
    assert np.array_equal(b.first[leaf], np.cumsum(cnt) - cnt)
    assert cnt.sum() == t

    # bounds are conservative: leaf bounds hold their triangles' vertices, inner bounds their children's
    lo, hi = b.lo.astype(np.float64), b.hi.astype(np.float64)
    for i in np.flatnonzero(leaf):
        v = tris[b.order[b.first[i] : b.first[i] + b.count[i]]].reshape(-1, 3)
        assert np.all(lo[i] <= v) and np.all(v <= hi[i])
        v32 = v.astype(np.float32)
        assert np.all(b.lo[i] <= v32) and np.all(v32 <= b.hi[i])
    for c in ("left", "right"):
        ch = getattr(b, c)[idx]
        assert np.all(b.lo[idx] <= b.lo[ch]) and np.all(b.hi[ch] <= b.hi[idx])


@pytest.mark.parametrize("n", [1, 2, 3, 7, 100, 1001])
@pytest.mark.parametrize("max_leaf", [1, 2, 4, 8])
def test_random_soup(n, max_leaf):
    tris = _soup(n, seed=n * 10 + max_leaf)
    _check(_build(tris, max_leaf), tris, max_leaf)


@pytest.mark.parametrize("max_leaf", [1, 4, 8])
def test_coincident_centroids(max_leaf):
    one = _soup(1, seed=3)
    tris = np.repeat(one, 50, axis=0)
    b = _build(tris, max_leaf)
    _check(b, tris, max_leaf)
    # halved in list order, so the depth stays logarithmic
    assert b.depth <= int(np.ceil(np.log2(50 / max_leaf))) + 2


def test_coincident_cluster_among_others():
    rng = np.random.default_rng(5)
    tris = np.concatenate([np.repeat(_soup(1, seed=4), 30, axis=0), _soup(20, seed=6)])
    tris = tris[rng.permutation(tris.shape[0])]
    _check(_build(tris, 4), tris, 4)


def test_flat_and_degenerate():
    tris = _soup(300, seed=8)
    tris[:100, :, 2] = 0.5  # axis-aligned plane
    tris[100:150, 1] = tris[100:150, 0]  # degenerate (segments)
    tris[150:160, :] = tris[150:160, :1]  # degenerate (points)
    _check(_build(tris, 4), tris, 4)


def test_empty():
    z = np.zeros((0, 3))
    b = build_bvh(z, z, z, max_leaf=4)
    assert b.n_nodes == 1 and b.depth == 1 and b.max_leaf == 4
    assert b.lo.shape == b.hi.shape == (1, 3) and b.lo.dtype == np.float32
    assert b.left.tolist() == [-1] and b.right.tolist() == [-1]
    assert b.first.tolist() == [0] and b.count.tolist() == [0]
    assert b.order.shape == (0,) and b.order.dtype == np.int32


def test_split_search_paths_agree(monkeypatch):
    """Small nodes sort their bins, large ones scan all bins in chunks: all settings give the same tree."""
    tris = np.concatenate([_soup(1500, seed=9), np.repeat(_soup(1, seed=10), 40, axis=0)])
    ref = _build(tris, 4)
    _check(ref, tris, 4)
    for sweep_max, chunk in [(1, 1 << 18), (64, 1 << 18), (16, 3 * bvh_mod.N_BINS * 3)]:
        monkeypatch.setattr(bvh_mod, "_SWEEP_MAX", sweep_max)
        monkeypatch.setattr(bvh_mod, "_CHUNK_CELLS", chunk)
        b = _build(tris, 4)
        for f in FIELDS:
            assert np.array_equal(getattr(b, f), getattr(ref, f)), (sweep_max, chunk, f)
        assert b.depth == ref.depth


def test_splits_follow_sah():
    """Two far-apart clusters: the root splits between them, and leaves end at max_leaf or below."""
    rng = np.random.default_rng(11)
    a = rng.normal(0.0, 0.05, (64, 3, 3))
    c = rng.normal(0.0, 0.05, (64, 3, 3)) + np.array([100.0, 0.0, 0.0])
    tris = np.concatenate([a, c])[rng.permutation(128)]
    b = _build(tris, 4)
    _check(b, tris, 4)
    below = [bool(b.hi[c, 0] < 50.0) for c in (b.left[0], b.right[0])]
    above = [bool(b.lo[c, 0] > 50.0) for c in (b.left[0], b.right[0])]
    assert sorted(below) == [False, True] and sorted(above) == [False, True]
