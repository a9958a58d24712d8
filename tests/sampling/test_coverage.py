"""The coverage tests in SAS: at two levels they make an unlit scene of flat colours the 64-spp grid (its error is
only what no sample saw); every quadrant whose dense points (float64 brute force) see another object is flagged
(recall 1); the sample cache gives the real runs' images bit for bit; settings without them compute nothing."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from oracle import closest_hit_f64
from wire import H, W, confetti_scene, wire_scene

from jaxss.render import prepare
from jaxss.sampling import render_method
from jaxss.sampling.sas import TESTS, SampleCache, SASConfig, SASSetting, pass1, quadrant_coverage
from jaxss.trace import ray_directions

CW = CH = 32


@pytest.fixture(scope="module")
def scenes():
    return {"wire": prepare(wire_scene(), W, H), "confetti": prepare(confetti_scene(), CW, CH)}


@pytest.mark.parametrize("name", ["wire", "confetti"])
def test_two_levels_with_the_coverage_tests_are_the_64_spp_grid_on_flat_colours(scenes, name):
    prep = scenes[name]
    g64 = render_method(prep, "grid", spp=64, repeats=0)
    cov = render_method(prep, "sas", variant="coverage", levels=2, repeats=0)
    paper = render_method(prep, "sas", variant="both", levels=2, repeats=0)
    # equal up to the order of the sums (the grid sums 64 rays, SAS its quadrants' cells)
    assert np.abs(cov.linear - g64.linear).max() <= 1e-6
    assert np.abs(paper.linear - g64.linear).max() > 0.05  # the paper's tests miss what no sample saw
    assert cov.rays_per_pixel < 0.5 * g64.rays_per_pixel  # and the coverage tests do not refine everything
    tests = cov.maps["tests"]
    assert tests.shape[0] == len(TESTS) and tests[TESTS.index("coverage")].any()
    # quadrants that only the coverage tests flag exist (the wire, the confetti between the pixel centres)
    only = tests[[TESTS.index("coverage"), TESTS.index("silhouette")]].any(0) & ~tests[:2].any(0)
    assert only.any()


def test_the_sample_cache_blends_the_coverage_runs_images_bit_for_bit(scenes):
    """At one and two levels, and jittered at two (the cells are tested at their centres, against the jittered
    level-1 rays' records, in the cache as in the run)."""
    prep = scenes["confetti"]
    for levels, jitter in ((1, False), (2, False), (2, True)):
        cache = SampleCache(prep, SASConfig(levels=levels, jitter=jitter, seed=3))
        for variant in ("coverage", "both"):
            params = {"variant": variant, "levels": levels, "jitter": jitter, "seed": 3}
            run = render_method(prep, "sas", repeats=0, **params)
            blended = cache.render(SASSetting(**params))
            np.testing.assert_array_equal(blended.image, run.image)
            assert blended.rays["primary"] == run.rays["primary"]


def test_settings_without_coverage_tests_compute_no_coverage(scenes):
    prep = scenes["confetti"]
    p1 = pass1(prep)
    none = quadrant_coverage(prep, p1, SASSetting(variant="both").enabled)
    some = quadrant_coverage(prep, p1, SASSetting(variant="coverage").enabled)
    assert not np.asarray(none).any() and np.asarray(some).any()


def test_every_quadrant_whose_dense_points_see_another_object_is_flagged(scenes):
    """Dense oracle: 6 x 6 points per quadrant, float64 brute force; a quadrant is mixed when a point clear of
    every edge hits another object than the pixel-centre sample (or misses where it hit). Level 1's coverage
    bits must flag every mixed quadrant (recall 1)."""
    prep = scenes["confetti"]
    scene = prep.scene
    p1 = pass1(prep)
    bits = np.asarray(quadrant_coverage(prep, p1, SASSetting(variant="coverage").enabled))
    m = 6
    u = (np.arange(m) + 0.5) / (2 * m)
    qx = np.array([0.0, 0.5, 0.0, 0.5])[:, None, None] + u[None, None, :]  # [4, 1, m]: quadrant q's columns
    qy = np.array([0.0, 0.0, 0.5, 0.5])[:, None, None] + u[None, :, None]
    ys, xs = np.mgrid[0:CH, 0:CW]
    px = xs[:, :, None, None, None] + np.broadcast_to(qx, (4, m, m))
    py = ys[:, :, None, None, None] + np.broadcast_to(qy, (4, m, m))
    xy = np.stack([px, py], -1).reshape(-1, 2)
    tris, objs = [], []
    for i, o in enumerate(scene.objects):
        t = np.asarray(o.vertices, np.float64)[np.asarray(o.faces)]
        tris.append(t), objs.append(np.full(len(t), i))
    t, obj_of = np.concatenate(tris), np.concatenate(objs)
    d = np.asarray(ray_directions(prep.frame, jnp.asarray(xy, jnp.float32)), np.float64)
    o = np.broadcast_to(np.asarray(prep.frame.origin, np.float64), d.shape)
    _, tri, _, _, margin = closest_hit_f64(t[:, 0], t[:, 1], t[:, 2], o, d)
    obj = np.where(tri >= 0, obj_of[np.maximum(tri, 0)], -1).reshape(CH, CW, 4, m * m)
    clear = ((tri < 0) | (margin > 1e-6)).reshape(obj.shape)
    centre = np.asarray(p1.obj)[:, :, None, None]
    mixed = ((obj != centre) & clear).any(-1)
    flagged = bits > 0
    assert mixed.sum() > 100
    assert not (mixed & ~flagged).any(), f"{int((mixed & ~flagged).sum())} mixed quadrants were not flagged"
    assert flagged.sum() < 3 * mixed.sum()  # precision: most flags mark quadrants the dense points find mixed
