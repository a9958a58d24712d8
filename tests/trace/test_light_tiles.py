"""Shadow rays through a point light's cube of cells, against float64 brute force and the BVH any-hit reference."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from jaxss.trace import (
    EPS_LIGHT,
    EPS_SURFACE,
    Status,
    any_hit,
    bucket,
    build_geometry,
    build_light_tiles,
    light_occluded,
)
from jaxss.trace._bundle import bin_ranges, bin_rays, count_entries, morton

GRID = 16  # small cube faces keep the programs small; the default grid is tested through the renderer
M = 4096  # shadow rays per query: every test traces this many (fewer repeated up to it), so they share programs


def padded(tri):
    """[T, 3, 3] corners padded with zero-area rows up to the bucket, as `Geometry.tri_verts` is (row k is still
    triangle k): the soup with and without an extra triangle shares the binning programs."""
    return np.concatenate([tri, np.zeros((bucket(tri.shape[0]) - tri.shape[0], 3, 3))])


def repeated(*arrays):
    """Per-ray arrays repeated cyclically up to M rays."""
    k = np.arange(M) % len(arrays[0])
    return tuple(np.asarray(a)[k] for a in arrays)


def _segment_crossings(v, f, light, o):
    """float64: per ray, the t in (0, 1) along L + t (o - L) of every triangle crossing, and the edge margin."""
    a, b, c = (v[f[:, k]][None] for k in range(3))
    lp = np.asarray(light, np.float64)
    d = (o - lp)[:, None, :]
    e1, e2 = b - a, c - a
    pv = np.cross(d, e2)
    det = np.sum(e1 * pv, -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        tv = lp - a
        u = np.sum(tv * pv, -1) * inv
        qv = np.cross(tv, e1)
        w = np.sum(d * qv, -1) * inv
        t = np.sum(e2 * qv, -1) * inv
    margin = np.minimum(np.minimum(u, w), 1 - u - w)
    return t, margin, det


@pytest.fixture(scope="module")
def soup():
    """Random triangles, a flat fan under the light (twin edges, a shared vertex on the light's axis) and a
    cloud of tiny triangles far from the light (where float32 edge planes are least accurate)."""
    rng = np.random.default_rng(7)
    n = 300
    centre = rng.uniform(-1, 1, (n, 1, 3))
    v = (centre + rng.normal(scale=0.15, size=(n, 3, 3))).reshape(-1, 3)
    f = np.arange(3 * n).reshape(n, 3)
    light = np.array([0.0, 0.0, 2.5])
    ang = np.linspace(0, 2 * np.pi, 9)[:-1]
    ring = np.stack([0.5 * np.cos(ang), 0.5 * np.sin(ang), np.zeros(8)], 1)
    base = v.shape[0]
    v = np.concatenate([v, [[0.0, 0.0, 0.0]], ring])
    f = np.concatenate([f, [[base, base + 1 + k, base + 1 + (k + 1) % 8] for k in range(8)]])
    tiny_c = np.array([0.3, -0.2, -4.0]) + rng.uniform(-0.05, 0.05, (200, 1, 3))
    tiny = (tiny_c + rng.normal(scale=0.004, size=(200, 3, 3))).reshape(-1, 3)
    f = np.concatenate([f, v.shape[0] + np.arange(600).reshape(200, 3)])
    v = np.concatenate([v, tiny])
    m = M
    o = rng.uniform(-1.6, 1.6, (m, 3))
    k = np.arange(256)
    s = rng.uniform(0.1, 0.9, 256)[:, None]
    through = s * ring[k % 8]  # points on the fan's spokes (twin edges), seen from the light
    through[:8] = 0.0  # ... and its centre, on the light's axis: every edge test there is exactly 0
    o[:256] = light + (through - light) * rng.uniform(1.05, 2.0, (256, 1))  # beyond the fan
    aim = tiny_c[rng.integers(0, 200, 1024), 0] + rng.normal(scale=0.006, size=(1024, 3))
    o[256:1280] = light + (aim - light) * 1.01  # just beyond the tiny triangles
    return v, f, light, o


def test_point_light_occlusion_agrees_with_float64_brute_force_and_the_bvh(soup):
    v, f, light, o = soup
    lt = build_light_tiles(padded(v[f]), light, GRID)
    assert int(lt.bins.status) == 0
    act = np.ones(o.shape[0], bool)
    act[::7] = False
    occ, cnt = light_occluded(lt, jnp.asarray(o, jnp.float32), jnp.full(o.shape[0], -1, jnp.int32), jnp.asarray(act))
    occ = np.asarray(occ)
    assert not occ[~act].any()  # inactive rays report not occluded
    t, margin, det = _segment_crossings(v.astype(np.float32).astype(np.float64), f, light, o.astype(np.float32))
    inside = (margin >= 0) & (det != 0)
    truth = np.any(inside & (t > EPS_LIGHT) & (t < 1 - EPS_SURFACE), axis=1) & act
    # ties: a crossing within rounding of an edge, or of either end of the segment
    near_edge = (np.abs(margin) < 1e-4) & (t > 0) & (t < 1)
    near_end = inside & ((np.abs(t - 1) < 1e-4) | (np.abs(t) < 1e-4))
    tie = np.any(near_edge | near_end, axis=1)
    wrong = (occ != truth) & ~tie
    assert not wrong.any(), np.nonzero(wrong)[0][:10]
    assert occ[:256][act[:256]].all()  # rays through the fan's spokes (twin edges): no light leaks through
    assert 0.05 < occ[256:1280].mean() < 0.95  # the tiny triangles block some of the rays aimed at them
    assert 0.1 < occ.mean() < 0.9  # the soup blocks some rays and not others
    assert int(cnt["pairs"]) > 0 and int(cnt["lanes"]) >= int(cnt["pairs"])
    # the BVH reference on the same segments (from the origin towards the light)
    geom, _ = build_geometry(v, f, np.zeros(f.shape[0], np.int32), np.arange(f.shape[0], dtype=np.int32))
    to_l = light - o
    dist = np.linalg.norm(to_l, axis=1)
    ref, st = any_hit(
        geom, jnp.asarray(o, jnp.float32), jnp.asarray(to_l / dist[:, None], jnp.float32),
        jnp.asarray(dist * (1 - EPS_LIGHT), jnp.float32), jnp.asarray(act),
    )  # fmt: skip
    assert not np.asarray(st).any()
    assert not ((np.asarray(ref) != occ) & ~tie).any()


def test_the_own_triangle_is_skipped_and_the_segment_ends_before_the_light(soup):
    v, f, light, _ = soup
    lt = build_light_tiles(padded(v[f]), light, GRID)
    # origins 1e-3 of the way *behind* their triangle's centroid: the own triangle crosses the segment at
    # t = 1 - 1e-3, and is skipped by index
    c = v[f[:300]].mean(1)
    o = c + (c - light) * 1e-3
    own = np.arange(300)
    om, own_m = (jnp.asarray(a) for a in repeated(o.astype(np.float32), own.astype(np.int32)))
    occ_own = np.asarray(light_occluded(lt, om, own_m, jnp.ones(M, bool))[0])[:300]
    occ_any = np.asarray(light_occluded(lt, om, jnp.full(M, -1, jnp.int32), jnp.ones(M, bool))[0])[:300]
    assert occ_any.all()  # without the index every ray is blocked by its own triangle
    t, margin, det = _segment_crossings(v, f, light, o)
    inside = (margin >= 0) & (det != 0)
    other = inside & (t > EPS_LIGHT) & (t < 1 - EPS_SURFACE)
    other[own, own] = False
    tie = ((np.abs(margin) < 1e-4) & (t > 0) & (t < 1)) | (inside & (np.abs(t - 1) < 1e-4))
    tie[own, own] = False
    clear = ~np.any(tie, axis=1)
    expect = np.any(other, axis=1)
    assert 0 < expect.sum() < 300
    assert np.array_equal(occ_own[clear], expect[clear])
    # a triangle around the light itself does not occlude (crossings at t <= EPS_LIGHT are the light's own)
    cap_v = np.concatenate([v, light + np.array([[-1e-7, -1e-7, 0], [1e-7, 0, 0], [0, 1e-7, 0]])])
    cap_f = np.concatenate([f, [[v.shape[0], v.shape[0] + 1, v.shape[0] + 2]]])
    lt2 = build_light_tiles(padded(cap_v[cap_f]), light, GRID)
    occ2 = np.asarray(light_occluded(lt2, om, own_m, jnp.ones(M, bool))[0])[:300]
    assert np.array_equal(occ2[clear], expect[clear])


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e5])
def test_hard_case_scales_agree_with_the_bvh(scale, soup):
    """A whole scene scaled by 1e-4 ... 1e5: the same occlusion as the BVH on every ray outside the ties."""
    v, f, light, o = soup
    v, light, o = v * scale, light * scale, o * scale
    lt = build_light_tiles(padded(v[f]), light, GRID)
    act = jnp.ones(o.shape[0], bool)
    occ, _ = light_occluded(lt, jnp.asarray(o, jnp.float32), jnp.full(o.shape[0], -1, jnp.int32), act)
    geom, _ = build_geometry(v, f, np.zeros(f.shape[0], np.int32), np.arange(f.shape[0], dtype=np.int32))
    to_l = light - o
    dist = np.linalg.norm(to_l, axis=1)
    ref, _ = any_hit(
        geom, jnp.asarray(o, jnp.float32), jnp.asarray(to_l / dist[:, None], jnp.float32),
        jnp.asarray(dist * (1 - EPS_LIGHT), jnp.float32), act,
    )  # fmt: skip
    t, margin, det = _segment_crossings(v, f, light, o)
    tie = np.any(((np.abs(margin) < 1e-4) & (t > 0) & (t < 1)) | ((margin >= 0) & (np.abs(t - 1) < 1e-4)), axis=1)
    assert not ((np.asarray(occ) != np.asarray(ref)) & ~tie).any()
    assert np.isfinite(np.asarray(lt.records)).all()


def test_bin_ranges_lists_each_triangle_in_exactly_its_cells_in_ascending_order():
    rng = np.random.default_rng(3)
    q, g = 200, 8
    x0 = rng.integers(0, g, q)
    y0 = rng.integers(0, g, q)
    x1 = np.minimum(x0 + rng.integers(0, 3, q), g - 1)
    y1 = np.minimum(y0 + rng.integers(0, 3, q), g - 1)
    keep = rng.random(q) < 0.9
    owner = np.arange(q) // 2  # two ranges per triangle (two grids)
    base = (np.arange(q) % 2) * g * g
    args = [jnp.asarray(a.astype(np.int32)) for a in (base, x0, x1, y0, y1, owner)] + [jnp.asarray(keep)]
    need = int(count_entries(args[1], args[2], args[3], args[4], args[6]))
    assert need == int(np.sum(keep * (x1 - x0 + 1) * (y1 - y0 + 1)))
    for order in ("rows", "morton"):
        bins = bin_ranges(*args, n_cells=2 * g * g, grid_w=g, n_tris=q // 2, capacity=need, order=order)
        assert int(bins.status) == 0 and int(bins.n_entries) == need
        cs, it = np.asarray(bins.cell_start), np.asarray(bins.item_tris)
        for cell in range(2 * g * g):
            listed = it[cs[cell] : cs[cell + 1]].ravel()
            listed = listed[listed < q // 2]
            gi, local = divmod(cell, g * g)
            xs, ys = np.meshgrid(np.arange(g), np.arange(g))
            idx = np.asarray(morton(jnp.asarray(xs), jnp.asarray(ys))) if order == "morton" else ys * g + xs
            cx, cy = xs.ravel()[idx.ravel() == local][0], ys.ravel()[idx.ravel() == local][0]
            sel = keep & (base == gi * g * g) & (x0 <= cx) & (cx <= x1) & (y0 <= cy) & (cy <= y1)
            assert listed.tolist() == sorted(owner[sel].tolist())
    short = bin_ranges(*args, n_cells=2 * g * g, grid_w=g, n_tris=q // 2, capacity=need // 2, order="rows")
    assert int(short.status) == int(Status.BIN_OVERFLOW)  # an incomplete list says so


def test_bin_rays_puts_every_active_ray_in_one_lane_of_a_block_of_its_cells():
    rng = np.random.default_rng(5)
    n, cells, r = 1000, 50, 16
    cell = rng.integers(0, cells, n).astype(np.int32)
    act = rng.random(n) < 0.8
    blk = bin_rays(jnp.asarray(cell), jnp.asarray(act), cells, r)
    ray = np.asarray(blk.ray)
    got = ray[ray >= 0]
    assert sorted(got.tolist()) == np.nonzero(act)[0].tolist()
    gc, gb = np.asarray(blk.group_cell), np.asarray(blk.group_block)
    used = gc < cells
    assert np.all(np.diff(gb[used]) >= 0)
    for b in range(ray.shape[0]):
        lanes = ray[b][ray[b] >= 0]
        assert set(cell[lanes].tolist()) == set(gc[used & (gb == b)].tolist())
