"""Hand-computed cases for the one-ray kernels: watertight triangle test, slab test, origin offset."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from jaxss import trace as ix

TRI = (np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))


def hit_one(o, d, tri=TRI, t_max=np.inf):
    pre = ix.precompute(jnp.asarray(o, jnp.float32), jnp.asarray(d, jnp.float32))
    v0, v1, v2 = (jnp.asarray(v, jnp.float32) for v in tri)
    h, t, b1, b2 = ix.triangle(pre, v0, v1, v2, jnp.float32(t_max))
    return bool(h), float(t), float(b1), float(b2)


def test_hit_known_t_and_barycentrics():
    h, t, b1, b2 = hit_one([0.25, 0.5, 2.0], [0.0, 0.0, -1.0])
    assert h
    assert t == pytest.approx(2.0, rel=1e-6)
    assert (b1, b2) == (pytest.approx(0.25, abs=1e-6), pytest.approx(0.5, abs=1e-6))


def test_hit_from_behind_is_two_sided_and_scaled_direction():
    h, t, _, _ = hit_one([0.25, 0.25, -3.0], [0.0, 0.0, 2.0])  # t in units of d
    assert h and t == pytest.approx(1.5, rel=1e-6)


@pytest.mark.parametrize(
    "o,d",
    [
        ([2.0, 2.0, 1.0], [0.0, 0.0, -1.0]),  # outside the triangle
        ([0.25, 0.25, 1.0], [0.0, 0.0, 1.0]),  # pointing away
        ([0.25, 0.25, 1.0], [1.0, 0.0, 0.0]),  # parallel to the plane
        ([0.25, 0.25, 0.0], [0.0, 0.0, -1.0]),  # starts on the triangle: t = 0 is not a hit
    ],
)
def test_misses(o, d):
    assert not hit_one(o, d)[0]


def test_t_max_is_inclusive_and_bounds_the_hit():
    assert hit_one([0.2, 0.2, 2.0], [0, 0, -1.0], t_max=2.0)[0]
    assert not hit_one([0.2, 0.2, 2.0], [0, 0, -1.0], t_max=1.999)[0]


def test_zero_direction_never_hits_and_is_finite():
    h, t, b1, b2 = hit_one([0.2, 0.2, 1.0], [0.0, 0.0, 0.0])
    assert not h and np.isinf(t) and b1 == 0 and b2 == 0


@pytest.mark.parametrize(
    "tri",
    [
        (np.zeros(3), np.zeros(3), np.zeros(3)),  # a point
        (np.zeros(3), np.zeros(3), np.array([1.0, 0.0, 0.0])),  # repeated vertex
    ],
)
def test_repeated_vertex_triangles_never_hit(tri):
    # Rays through the degenerate triangle's points, from many directions.
    rng = np.random.default_rng(0)
    for _ in range(50):
        d = rng.normal(size=3)
        p = tri[1] * rng.uniform()
        assert not hit_one(p - d, d, tri=tri)[0]


def test_edge_and_vertex_rays_hit_shared_edge_once_or_twice_never_zero():
    # Two triangles sharing the diagonal of the unit square; rays exactly through the diagonal and the corners.
    a, b, c, d_ = (np.array(p, float) for p in ([0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]))
    for x in np.linspace(0.0, 1.0, 33):
        o = [x, x, 1.0]
        h1 = hit_one(o, [0, 0, -1.0], tri=(a, b, c))[0]
        h2 = hit_one(o, [0, 0, -1.0], tri=(a, c, d_))[0]
        assert h1 or h2


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_slab_axis_parallel_and_signed_zero(sign):
    lo, hi = jnp.zeros(3), jnp.ones(3)
    # direction (+-0, 0, 1): parallel to the x and y slabs
    # Origins strictly inside or outside the parallel slabs. (On a slab plane itself the zero component counts
    # as a tiny step to one side; BVH boxes are rounded outward, so no geometry lies on their planes: the
    # tracer-level tests cover rays along geometry planes.)
    for ox, expect in [(0.5, True), (1e-7, True), (1.0 - 1e-7, True), (1.5, False), (-0.5, False)]:
        o = jnp.asarray([ox, 0.5, -1.0], jnp.float32)
        d = jnp.asarray([sign * 0.0, 0.0, 1.0], jnp.float32)
        pre = ix.precompute(o, d)
        hit, tnear = ix.slab(pre, lo, hi, jnp.float32(jnp.inf))
        assert bool(hit) == expect, (ox, sign)
        assert np.isfinite(float(tnear))
        if expect:
            assert float(tnear) == pytest.approx(1.0)


def test_slab_origin_inside_and_on_plane():
    lo, hi = jnp.zeros(3), jnp.ones(3)
    for o in ([0.5, 0.5, 0.5], [0.0, 0.5, 0.5], [1.0, 1.0, 1.0]):
        pre = ix.precompute(jnp.asarray(o, jnp.float32), jnp.asarray([1.0, 0.0, 0.0], jnp.float32))
        hit, tnear = ix.slab(pre, lo, hi, jnp.float32(jnp.inf))
        assert bool(hit) and float(tnear) == 0.0


def test_safe_inverse_is_finite_and_keeps_sign():
    inv = np.asarray(ix.safe_inverse(jnp.asarray([0.0, -0.0, 1e-38, -1e-38, 2.0], jnp.float32)))
    assert np.all(np.isfinite(inv))
    assert inv[0] > 0 and inv[1] < 0 and inv[2] > 0 and inv[3] < 0 and inv[4] == 0.5


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e5])
def test_offset_origin_leaves_the_surface_on_the_normal_side(scale):
    rng = np.random.default_rng(3)
    p = (rng.normal(size=(1000, 3)) * scale).astype(np.float32)
    n = rng.normal(size=(1000, 3))
    n = (n / np.linalg.norm(n, axis=1, keepdims=True)).astype(np.float32)
    q = np.asarray(ix.offset_origin(jnp.asarray(p), jnp.asarray(n), jnp.abs(jnp.asarray(p))), np.float64)
    side = np.einsum("ij,ij->i", q - p.astype(np.float64), n.astype(np.float64))
    assert np.all(side > 0)
    # and only a small step, relative to the scale
    assert np.max(np.linalg.norm(q - p, axis=1)) < 1e-3 * max(scale, 1.0)
