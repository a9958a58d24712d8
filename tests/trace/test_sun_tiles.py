"""Shadow rays through a directional light's grid, against float64 brute force and the BVH any-hit reference."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from jaxss.trace import any_hit, build_geometry, build_sun_tiles, sun_occluded

GRID = 16  # a small grid keeps the programs small; the default grid is tested through the renderer
# axis-parallel, oblique, and grazing (nearly in the fan's plane) directions towards the light
DIRECTIONS = {"axis": (0.0, 0.0, 1.0), "oblique": (0.3, -0.5, 1.0), "grazing": (1.0, 0.2, 2e-3)}
M = 4096  # shadow rays per query: every test traces this many (fewer repeated up to it), so they share programs


def occluded(st, o, own=None):
    """`sun_occluded` of every ray of `o` [n <= M, 3] (all active), the batch repeated up to M rays."""
    n = o.shape[0]
    k = np.arange(M) % n
    own = jnp.full(M, -1, jnp.int32) if own is None else jnp.asarray(np.asarray(own, np.int32)[k])
    occ, _ = sun_occluded(st, jnp.asarray(np.asarray(o, np.float32)[k]), own, jnp.ones(M, bool))
    return np.asarray(occ)[:n]


def _ray_crossings(v, f, l_dir, o):
    """float64 Moller-Trumbore: per ray o + t l, the t of every triangle's plane crossing and the edge margin."""
    a, b, c = (v[f[:, k]][None] for k in range(3))
    d = np.broadcast_to(l_dir, o.shape)[:, None, :]
    e1, e2 = b - a, c - a
    pv = np.cross(d, e2)
    det = np.sum(e1 * pv, -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        tv = o[:, None, :] - a
        u = np.sum(tv * pv, -1) * inv
        qv = np.cross(tv, e1)
        w = np.sum(d * qv, -1) * inv
        t = np.sum(e2 * qv, -1) * inv
    margin = np.minimum(np.minimum(u, w), 1 - u - w)
    return t, margin, det


def _soup(l_dir, rng):
    """Random triangles, a flat fan of 8 triangles (twin edges, a shared centre) and 200 tiny triangles; origins
    at random, beneath the fan's spokes and centre along -l, and beneath the tiny triangles."""
    n = 300
    v = (rng.uniform(-1, 1, (n, 1, 3)) + rng.normal(scale=0.15, size=(n, 3, 3))).reshape(-1, 3)
    f = np.arange(3 * n).reshape(n, 3)
    ang = np.linspace(0, 2 * np.pi, 9)[:-1]
    ring = np.stack([0.5 * np.cos(ang), 0.5 * np.sin(ang), np.full(8, 1.5)], 1)
    base = v.shape[0]
    v = np.concatenate([v, [[0.0, 0.0, 1.5]], ring])
    f = np.concatenate([f, [[base, base + 1 + k, base + 1 + (k + 1) % 8] for k in range(8)]])
    tiny_c = np.array([0.3, -0.2, 2.5]) + rng.uniform(-0.05, 0.05, (200, 1, 3))
    tiny = (tiny_c + rng.normal(scale=0.004, size=(200, 3, 3))).reshape(-1, 3)
    f = np.concatenate([f, v.shape[0] + np.arange(600).reshape(200, 3)])
    v = np.concatenate([v, tiny])
    m = M
    o = rng.uniform(-1.6, 1.6, (m, 3))
    s = rng.uniform(0.1, 0.9, 256)[:, None]
    spokes = np.array([0.0, 0.0, 1.5]) + s * (ring[np.arange(256) % 8] - [0.0, 0.0, 1.5])
    spokes[:8] = [0.0, 0.0, 1.5]  # the fan's centre, where all eight triangles meet
    o[:256] = spokes - l_dir * rng.uniform(0.1, 1.0, (256, 1))
    aim = tiny_c[rng.integers(0, 200, 1024), 0] + rng.normal(scale=0.006, size=(1024, 3))
    o[256:1280] = aim - l_dir * 0.05
    return v, f, o


@pytest.fixture(scope="module", params=list(DIRECTIONS))
def case(request):
    l_dir = np.asarray(DIRECTIONS[request.param], np.float64)
    l_dir = l_dir / np.linalg.norm(l_dir)
    v, f, o = _soup(l_dir, np.random.default_rng(11))
    return request.param, v, f, l_dir, o


def _bvh(v, f, o, l_dir, act):
    geom, _ = build_geometry(v, f, np.zeros(f.shape[0], np.int32), np.arange(f.shape[0], dtype=np.int32))
    d = jnp.asarray(np.broadcast_to(l_dir, o.shape), jnp.float32)
    t_max = jnp.full(o.shape[0], jnp.inf, jnp.float32)
    ref, st = any_hit(geom, jnp.asarray(o, jnp.float32), d, t_max, jnp.asarray(act))
    assert not np.asarray(st).any()
    return np.asarray(ref)


def _ties(t, margin, det, scale):
    """Rays with a crossing within rounding of a triangle edge, or of the origin."""
    near_edge = (np.abs(margin) < 1e-4) & (t > -1e-4 * scale)
    near_origin = (margin >= 0) & (det != 0) & (np.abs(t) < 1e-4 * scale)
    return np.any(near_edge | near_origin, axis=1)


def test_directional_occlusion_agrees_with_float64_brute_force_and_the_bvh(case):
    name, v, f, l_dir, o = case
    st = build_sun_tiles(v[f], l_dir, GRID)
    assert int(st.bins.status) == 0 and int(st.n_lost) == 0
    act = np.ones(o.shape[0], bool)
    act[::7] = False
    occ, cnt = sun_occluded(st, jnp.asarray(o, jnp.float32), jnp.full(o.shape[0], -1, jnp.int32), jnp.asarray(act))
    occ = np.asarray(occ)
    assert not occ[~act].any()  # inactive rays report not occluded
    v32, o32 = v.astype(np.float32).astype(np.float64), o.astype(np.float32).astype(np.float64)
    t, margin, det = _ray_crossings(v32, f, l_dir, o32)
    truth = np.any((margin >= 0) & (det != 0) & (t > 0), axis=1) & act
    tie = _ties(t, margin, det, 1.0)
    wrong = (occ != truth) & ~tie
    assert not wrong.any(), (name, np.nonzero(wrong)[0][:10])
    if name != "grazing":  # seen along a grazing direction the fan is a sliver: few origins lie beneath it
        assert occ[:256][act[:256]].all()  # under the fan's spokes and centre (twin edges): no light leaks
    assert 0.05 < occ[256:1280].mean() < 0.95  # the tiny triangles block some of the rays aimed at them
    assert 0.1 < occ.mean() < 0.9
    assert int(cnt["pairs"]) > 0 and int(cnt["lanes"]) >= int(cnt["pairs"])
    assert not ((_bvh(v, f, o, l_dir, act) != occ) & ~tie).any()


def test_the_own_triangle_is_skipped_and_occluders_below_the_origin_do_not_count(case):
    name, v, f, l_dir, _ = case
    st = build_sun_tiles(v[f], l_dir, GRID)
    c = v[f[:300]].mean(1)
    o = c - l_dir * 1e-3  # just beneath each triangle's centroid, seen from the light: the own triangle crosses
    own = np.arange(300)
    occ_own, occ_any = occluded(st, o, own), occluded(st, o)
    t, margin, det = _ray_crossings(v, f, l_dir, o)
    assert occ_any[np.abs(det[own, own]) > 1e-3].all()  # without the index, the own triangle blocks
    other = (margin >= 0) & (det != 0) & (t > 0)
    other[own, own] = False
    tie = ((np.abs(margin) < 1e-4) & (t > -1e-4)) | ((margin >= 0) & (np.abs(t) < 1e-4))
    tie[own, own] = False
    clear = ~np.any(tie, axis=1)
    expect = np.any(other, axis=1)
    assert 0 < expect.sum() < 300
    assert np.array_equal(occ_own[clear], expect[clear])
    # the same origins moved above their triangles (towards the light): only triangles above them count
    up = c + l_dir * 1e-3
    occ_up = occluded(st, up)
    t2, m2, d2 = _ray_crossings(v, f, l_dir, up)
    clear2 = ~_ties(t2, m2, d2, 1.0)
    assert np.array_equal(occ_up[clear2], np.any((m2 >= 0) & (d2 != 0) & (t2 > 0), axis=1)[clear2])


@pytest.mark.parametrize("scale", [1e-4, 1e5])
def test_hard_case_scales_agree_with_the_bvh(scale, case):
    """The whole scene scaled by 1e-4 or 1e5: the same occlusion as the BVH on every ray outside the ties."""
    name, v, f, l_dir, o = case
    v, o = v * scale, o * scale
    st = build_sun_tiles(v[f], l_dir, GRID)
    act = np.ones(o.shape[0], bool)
    occ, _ = sun_occluded(st, jnp.asarray(o, jnp.float32), jnp.full(o.shape[0], -1, jnp.int32), jnp.asarray(act))
    t, margin, det = _ray_crossings(v, f, l_dir, o)
    tie = _ties(t, margin, det, scale)
    assert not ((np.asarray(occ) != _bvh(v, f, o, l_dir, act)) & ~tie).any(), name
    assert np.isfinite(np.asarray(st.records)).all()


def test_records_that_overflow_in_float32_are_counted_not_silently_dropped():
    tri = np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]] * 4) + np.arange(4)[:, None, None]
    assert int(build_sun_tiles(tri, np.array([0.2, 0.3, 1.0]), GRID).n_lost) == 0
    assert int(build_sun_tiles(tri * 1e25, np.array([0.2, 0.3, 1.0]), GRID).n_lost) == 4  # areas overflow
