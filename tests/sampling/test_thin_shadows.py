"""The thin-shadow tests in SAS: at two levels with the coverage tests they make a Lambert floor under a
directional light the 64-spp grid (its error is only the shadows no sample saw); every quadrant whose dense
points (BVH closest hits and any-hit shadow rays, a path independent of the light cells) change shadow on the
centre's surface is flagged (recall 1), for a directional and a point light; the cache gives the real run."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from wire import H, W, sun_floor_scene

from jaxss.render import prepare
from jaxss.sampling import render_method
from jaxss.sampling.sas import TESTS, SampleCache, SASConfig, SASSetting, pass1, quadrant_coverage
from jaxss.trace import any_hit, closest_hit, offset_magnitude, offset_origin, ray_directions

SHADOW_TESTS = [TESTS.index("shadow_beam"), TESTS.index("light_silhouette")]


@pytest.fixture(scope="module")
def floors():
    return {kind: prepare(sun_floor_scene(point=kind == "point"), W, H) for kind in ("sun", "point")}


def test_two_levels_with_the_thin_shadow_tests_are_the_64_spp_grid_under_a_sun(floors):
    prep = floors["sun"]
    g64 = render_method(prep, "grid", spp=64, repeats=0)
    both = render_method(prep, "sas", variant="coverage_shadows", levels=2, repeats=0)
    camera_only = render_method(prep, "sas", variant="coverage", levels=2, repeats=0)
    # equal up to the order of the sums (the grid sums 64 rays, SAS its quadrants' cells)
    assert np.abs(both.linear - g64.linear).max() <= 1e-6
    assert np.abs(camera_only.linear - g64.linear).max() > 0.05  # the slivers no sample saw
    assert both.rays_per_pixel < 0.5 * g64.rays_per_pixel
    tests = both.maps["tests"]
    only = tests[SHADOW_TESTS].any(0) & ~tests[: SHADOW_TESTS[0]].any(0)
    assert tests[SHADOW_TESTS[0]].any() and tests[SHADOW_TESTS[1]].any() and only.any()
    assert both.extra["lanes"]["beams"] > 0 and camera_only.extra["lanes"]["beams"] == 0
    assert both.extra["beams_untested"] == 0


def _dense_shadows(prep, m: int):
    """Per quadrant, m x m stratified points through the BVH: their objects, whether each is clear of every
    edge, and whether the light reaches it (facing it and unblocked by an any-hit shadow ray)."""
    u = (np.arange(m) + 0.5) / (2 * m)
    qx = np.array([0.0, 0.5, 0.0, 0.5])[:, None, None] + u[None, None, :]
    qy = np.array([0.0, 0.0, 0.5, 0.5])[:, None, None] + u[None, :, None]
    ys, xs = np.mgrid[0:H, 0:W]
    px = xs[:, :, None, None, None] + np.broadcast_to(qx, (4, m, m))
    py = ys[:, :, None, None, None] + np.broadcast_to(qy, (4, m, m))
    xy = jnp.asarray(np.stack([px, py], -1).reshape(-1, 2), jnp.float32)
    geom = prep.dev.geom
    d = ray_directions(prep.frame, xy)
    o = jnp.broadcast_to(prep.frame.origin, d.shape)
    hit = closest_hit(geom, o, d)
    point = o + hit.t[:, None] * d
    tv = geom.tri_verts[jnp.maximum(hit.tri, 0)]
    n = jnp.cross(tv[:, 1] - tv[:, 0], tv[:, 2] - tv[:, 0])
    n = jnp.where(jnp.sum(n * d, -1, keepdims=True) > 0, -n, n)  # towards the camera
    origin = offset_origin(point, n, offset_magnitude(tv))
    light = prep.scene.lights[0]
    if light.position is not None:
        to = jnp.asarray(light.position, jnp.float32) - origin
        t_max = 1.0 - 1e-5
    else:
        to = jnp.broadcast_to(-jnp.asarray(light.direction, jnp.float32), origin.shape)
        t_max = jnp.inf
    blocked, _ = any_hit(geom, origin, to, jnp.full(origin.shape[:1], t_max, jnp.float32), hit.tri >= 0)
    lit = (hit.tri >= 0) & (jnp.sum(n * to, -1) > 0) & ~blocked
    b0 = 1.0 - hit.b1 - hit.b2
    clear = jnp.minimum(jnp.minimum(hit.b1, hit.b2), b0) > 1e-5
    shape = (H, W, 4, m * m)
    return (np.asarray(x).reshape(shape) for x in (hit.obj, clear, lit))


@pytest.mark.parametrize("kind", ["sun", "point"])
def test_every_quadrant_whose_dense_points_change_shadow_is_flagged(floors, kind):
    """A quadrant is mixed when a point clear of every edge lies on the floor, where its pixel-centre sample
    lies, and the light reaches it where it does not reach the centre (or the other way). Level 1's
    thin-shadow bits must flag every mixed quadrant (recall 1); their precision is printed."""
    prep = floors[kind]
    p1 = pass1(prep)
    bits = np.asarray(quadrant_coverage(prep, p1, SASSetting(variant="coverage_shadows").enabled))
    flagged = (bits & 0b1100) > 0
    obj, clear, lit = _dense_shadows(prep, 8)
    floor = 0
    centre_obj = np.asarray(p1.obj)[:, :, None, None]
    centre_lit = (np.asarray(p1.shadow_mask) & 1)[:, :, None, None] == 0
    on = (obj == floor) & (centre_obj == floor) & clear
    mixed = (on & (lit != centre_lit)).any(-1)
    assert mixed.sum() > 50  # shadow edges, wires' slivers and the slit's light cross many quadrants
    missed = mixed & ~flagged
    assert not missed.any(), f"{int(missed.sum())} of {int(mixed.sum())} mixed quadrants not flagged"
    precision = (mixed & flagged).sum() / flagged.sum()
    print(f"{kind}: {int(mixed.sum())} mixed quadrants, {int(flagged.sum())} flagged, precision {precision:.3f}")
    assert precision > 0.3


def test_the_sample_cache_blends_the_thin_shadow_runs_images_bit_for_bit(floors):
    prep = floors["point"]
    cache = SampleCache(prep, SASConfig(levels=2))
    for variant in ("coverage_shadows", "both"):
        run = render_method(prep, "sas", repeats=0, variant=variant, levels=2)
        blended = cache.render(SASSetting(variant=variant, levels=2))
        np.testing.assert_array_equal(blended.image, run.image, err_msg=variant)
        assert blended.rays["primary"] == run.rays["primary"]
