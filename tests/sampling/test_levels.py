"""SAS level 2: both levels refined everywhere is the 64-spp grid, no sub-cell refined is level 1 bit for bit, the
sub-cell flags follow an independent NumPy rule, and the sample cache and the ray budget agree with real runs."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from oracle import closest_hit_f64
from test_sas import two_objects

from jaxss.render import prepare
from jaxss.sampling import ParamError, jittered_offsets, render_grid
from jaxss.sampling.sas import SampleCache, SASConfig, SASSetting, budget_threshold, render_sas
from jaxss.sampling.sas._levels import subcell_ray_positions
from jaxss.sampling.sas._refine import _refine
from jaxss.scene import get_scene
from jaxss.trace import ray_directions

W = H = 32  # the paper smoke study's size and scene: shared programs


@pytest.fixture(scope="module")
def fence():
    return prepare(get_scene("fence"), W, H)


def test_both_levels_everywhere_is_the_64_spp_grid_and_no_subcell_the_16_spp_grid(fence):
    ones = np.ones((H, W, 4), bool)
    full = render_sas(fence, SASSetting(levels=2), flags_override=ones, sub_override=True, repeats=0)
    g64 = render_grid(fence, 64, repeats=0)
    np.testing.assert_allclose(full.linear, g64.linear, atol=1e-6)
    # every ray counted: the centre, 16 level-1 and 64 level-2 rays per pixel
    assert full.rays_per_pixel == 81.0 and full.rays["primary"] == (1 + 16) * W * H + g64.rays["primary"]
    assert np.all(full.density == 81) and full.extra["flagged_subcells"] == 16 * W * H
    np.testing.assert_array_equal(full.maps["level_density"], np.stack([np.full((H, W), n) for n in (1, 16, 64)]))
    none2 = render_sas(fence, SASSetting(levels=2), flags_override=ones, sub_override=False, repeats=0)
    np.testing.assert_allclose(none2.linear, render_grid(fence, 16, repeats=0).linear, atol=1e-6)
    assert none2.rays_per_pixel == 17.0


def test_no_subcell_refined_is_level_1_bit_for_bit_and_thresholds_do_not_recompile(fence):
    one = render_sas(fence, SASSetting("features", levels=1), repeats=0)
    two = render_sas(fence, SASSetting("features", levels=2), sub_override=False, repeats=0)
    assert np.array_equal(one.linear, two.linear) and np.array_equal(one.image, two.image)
    assert one.rays == two.rays and np.array_equal(one.density, two.density)
    programs = _refine._cache_size()
    a = render_sas(fence, SASSetting("features", 0.05, levels=2), repeats=0)
    b = render_sas(fence, SASSetting("features", 0.2, levels=2), repeats=0)
    assert _refine._cache_size() == programs  # thresholds are traced at level 2 too
    assert a.extra["flagged_subcells"] > b.extra["flagged_subcells"] > 0
    for r in (a, b):
        lv = r.maps["level_density"]
        np.testing.assert_array_equal(lv[2], 4 * r.maps["subcells"].sum(-1))
        assert np.all(r.maps["subcells"][~r.maps["flags"]] == 0)  # only refined quadrants are refined again
        assert r.rays["primary"] == W * H + 4 * r.extra["flagged_quadrants"] + 4 * r.extra["flagged_subcells"]
    # the sample cache's level-2 image of a threshold is the real run's, bit for bit
    cache = SampleCache(fence, SASConfig(levels=2))
    c = cache.render(SASSetting("features", 0.05, levels=2))
    assert np.array_equal(c.linear, a.linear) and np.array_equal(c.density, a.density)
    assert c.rays_per_pixel == a.rays_per_pixel and c.method == a.method
    with pytest.raises(ParamError, match="levels: 1 differs from the sample cache's config.levels = 2"):
        cache.render(SASSetting("features", 0.05))  # a setting whose samples the cache does not hold
    # the ray budget counts both levels' rays without tracing a candidate threshold's
    rb = budget_threshold(fence, a.rays_per_pixel, SASSetting("features", levels=2))
    assert rb.reachable and rb.rays_per_pixel <= a.rays_per_pixel
    real = render_sas(fence, SASSetting("features", rb.tau, levels=2), repeats=0)
    assert real.rays_per_pixel == pytest.approx(rb.rays_per_pixel)


def test_level_2_jittered_rays_are_the_64_spp_jittered_samplers():
    w, h, seed = 5, 3, 11
    qid = np.arange(4 * w * h)
    k = np.arange(4)
    xy = np.asarray(subcell_ray_positions(jnp.asarray(qid[:, None]), jnp.asarray(k[None, :]), w, True, seed))
    xy = xy.reshape(w * h, 4, 4, 4, 2)  # pixel, quadrant, cell, ray
    pix = np.arange(w * h)
    offsets = np.asarray(jittered_offsets(w, h, 64, seed)(np.arange(64)))  # [H * W, 64, 2]: stratum s = 8 j + i
    base = np.stack([pix % w, pix // w], -1)[:, None, :]
    got = np.zeros((w * h, 64, 2))
    for q in range(4):
        for c in range(4):
            for m in range(4):
                i = 2 * (2 * (q % 2) + c % 2) + m % 2
                j = 2 * (2 * (q // 2) + c // 2) + m // 2
                got[:, 8 * j + i] = xy[:, q, c, m]
    np.testing.assert_allclose(got, base + offsets.reshape(w * h, 64, 2), atol=1e-6)


def test_level_2_geometry_flags_follow_the_numpy_rule_on_two_objects():
    scene = two_objects()
    w, h = 40, 30
    prep = prepare(scene, w, h)
    r = render_sas(prep, SASSetting("geometry", levels=2), repeats=0)
    flags, sub = r.maps["flags"], r.maps["subcells"]
    assert flags.any() and 0 < sub.sum() < 4 * flags.sum()
    # ObjectIDs at the 16 level-1 positions of every pixel, from the float64 brute-force oracle
    v0, v1, v2, tri_obj = [], [], [], []
    for i, o in enumerate(scene.objects):
        t = np.asarray(o.vertices, np.float64)[np.asarray(o.faces)]
        v0.append(t[:, 0]), v1.append(t[:, 1]), v2.append(t[:, 2]), tri_obj.append(np.full(len(t), i))
    v0, v1, v2, tri_obj = (np.concatenate(a) for a in (v0, v1, v2, tri_obj))
    ys, xs, qs, ks = np.meshgrid(np.arange(h), np.arange(w), np.arange(4), np.arange(4), indexing="ij")
    ci = 2 * (qs % 2) + ks % 2
    cj = 2 * (qs // 2) + ks // 2
    xy = np.stack([xs + (ci + 0.5) / 4, ys + (cj + 0.5) / 4], -1).reshape(-1, 2)
    d = np.asarray(ray_directions(prep.frame, jnp.asarray(xy, jnp.float32)), np.float64)
    o = np.broadcast_to(np.asarray(prep.frame.origin, np.float64), d.shape)
    _, tri, *_ = closest_hit_f64(v0, v1, v2, o, d)
    obj = np.where(tri >= 0, tri_obj[np.maximum(tri, 0)], -1).reshape(h, w, 4, 4)
    # a cell fails when another of its quadrant's four samples has another ObjectID; only flagged quadrants count
    differs = np.stack([(obj != np.roll(obj, s, axis=-1)) for s in (1, 2, 3)]).any(axis=0)
    expected = np.where(flags, differs.sum(-1), 0)
    np.testing.assert_array_equal(sub, expected)
