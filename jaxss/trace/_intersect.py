"""Robust one-ray geometric kernels: watertight ray-triangle test, NaN-free slab test, origin offsetting.

This module owns the numerics of a single intersection (SPEC section 3). It knows nothing of BVHs, scenes or
images. Every function works on scalars or broadcasts over leading axes, and is written component by component
(3-vector `jnp.dot`/`jnp.cross` cost up to 20x more inside vmapped kernels on the CPU).

References: S. Woop, C. Benthin, I. Wald, "Watertight Ray/Triangle Intersection", JCGT 2(1), 2013;
T. Ize, "Robust BVH Ray Traversal", JCGT 2(2), 2013; C. Waechter, N. Binder, "A Fast and Robust Method for
Avoiding Self-Intersection", Ray Tracing Gems, 2019.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

# Directions smaller than this in magnitude are replaced by +-TINY (keeping the sign of -0.0), so 1/d is
# finite and (plane - origin) * (1/d) is never 0 * inf. TINY**-1 * 1e7 stays below float32 max.
_TINY = 1e-30
# Ize 2013: scale the far slab distance by 1 + 2 * gamma(3) so float rounding never culls a box the ray hits.
_GAMMA3 = 3 * 2.0**-24 / (1 - 3 * 2.0**-24)
_FAR_SCALE = 1.0 + 2.0 * _GAMMA3


def _sel(k, a0, a1, a2):
    return jnp.where(k == 0, a0, jnp.where(k == 1, a1, a2))


def _min(a, b):
    # Plain comparison: inputs are NaN-free by construction, and jnp.minimum's NaN handling costs ~2x here.
    return jnp.where(a < b, a, b)


def _max(a, b):
    return jnp.where(a > b, a, b)


def _antisym_diff(a, b, c, d):
    """2 (a b - c d), computed so that swapping (a, b) with (c, d) negates the result bit for bit.

    XLA on the CPU contracts `a * b - c * d` into a fused multiply-add, which rounds the two products
    differently; the edge function of an edge shared by two triangles would then no longer be the exact
    negative of its twin, and rays through the edge could leak. The difference of the two mirrored forms is
    antisymmetric whatever the compiler fuses, and it is exactly 0 when the operand pairs are equal, so a
    triangle with repeated vertices has a zero determinant.
    """
    return (a * b - c * d) - (c * d - a * b)


class RayPre(NamedTuple):
    """Per-ray constants of the watertight test and the slab test (all arrays broadcast like the ray)."""

    ox: jax.Array
    oy: jax.Array
    oz: jax.Array
    kx: jax.Array
    ky: jax.Array
    kz: jax.Array
    sx: jax.Array
    sy: jax.Array
    sz: jax.Array
    ix: jax.Array
    iy: jax.Array
    iz: jax.Array


def safe_inverse(d: jax.Array) -> jax.Array:
    """1/d per component, always finite: zero (and tiny) components are replaced by a signed tiny value.

    Args:
        d: [..., 3] ray directions (any shape works: the inverse is taken per element).

    Returns:
        1/d, shaped and typed like `d`; components with |d| < 1e-30 become +-1e30, with the sign of d (so -0.0
        gives -1e30).
    """
    tiny = jnp.asarray(_TINY, d.dtype)
    safe = jnp.where(jnp.abs(d) < tiny, jnp.where(jnp.signbit(d), -tiny, tiny), d)
    return 1.0 / safe


def precompute(o: jax.Array, d: jax.Array) -> RayPre:
    """Per-ray constants for `triangle` and `slab`.

    Args:
        o: [..., 3] ray origins.
        d: [..., 3] ray directions; d need not be normalised (t is in units of d). A zero direction hits
            nothing.

    Returns:
        The `RayPre` of the rays, each field [...]: the origin, the permuted axes of the watertight test (kz the
        dominant axis of d, kx and ky swapped to keep the winding when d_kz < 0), its shear constants and the
        finite per-component inverse of d (`safe_inverse`).
    """
    ax, ay, az = jnp.abs(d[..., 0]), jnp.abs(d[..., 1]), jnp.abs(d[..., 2])
    kz = jnp.where((ax >= ay) & (ax >= az), 0, jnp.where(ay >= az, 1, 2)).astype(jnp.int32)
    kx = (kz + 1) % 3
    ky = (kx + 1) % 3
    dz = _sel(kz, d[..., 0], d[..., 1], d[..., 2])
    # Keep the winding: swap kx and ky when the dominant component is negative.
    kx, ky = jnp.where(dz < 0, ky, kx), jnp.where(dz < 0, kx, ky)
    dx = _sel(kx, d[..., 0], d[..., 1], d[..., 2])
    dy = _sel(ky, d[..., 0], d[..., 1], d[..., 2])
    # |dz| is the largest component; it is zero only for a zero direction, which then hits nothing.
    dz_safe = jnp.where(dz == 0, 1.0, dz)
    sz = jnp.where(dz == 0, 0.0, 1.0 / dz_safe)
    inv = safe_inverse(d)
    return RayPre(
        o[..., 0], o[..., 1], o[..., 2], kx, ky, kz, dx * sz, dy * sz, sz, inv[..., 0], inv[..., 1], inv[..., 2]
    )


def _edges(pre: RayPre, v0, v1, v2):
    """The watertight test's edge functions (u, v, w) and the sheared vertex depths (not yet scaled by sz)."""
    ax_ = v0[..., 0] - pre.ox
    ay_ = v0[..., 1] - pre.oy
    az_ = v0[..., 2] - pre.oz
    bx_ = v1[..., 0] - pre.ox
    by_ = v1[..., 1] - pre.oy
    bz_ = v1[..., 2] - pre.oz
    cx_ = v2[..., 0] - pre.ox
    cy_ = v2[..., 1] - pre.oy
    cz_ = v2[..., 2] - pre.oz
    a_z = _sel(pre.kz, ax_, ay_, az_)
    b_z = _sel(pre.kz, bx_, by_, bz_)
    c_z = _sel(pre.kz, cx_, cy_, cz_)
    a_x = _sel(pre.kx, ax_, ay_, az_) - pre.sx * a_z
    a_y = _sel(pre.ky, ax_, ay_, az_) - pre.sy * a_z
    b_x = _sel(pre.kx, bx_, by_, bz_) - pre.sx * b_z
    b_y = _sel(pre.ky, bx_, by_, bz_) - pre.sy * b_z
    c_x = _sel(pre.kx, cx_, cy_, cz_) - pre.sx * c_z
    c_y = _sel(pre.ky, cx_, cy_, cz_) - pre.sy * c_z
    u = _antisym_diff(c_x, b_y, c_y, b_x)
    v = _antisym_diff(a_x, c_y, a_y, c_x)
    w = _antisym_diff(b_x, a_y, b_y, a_x)
    return u, v, w, a_z, b_z, c_z


def triangle(pre: RayPre, v0, v1, v2, t_max):
    """Watertight ray-triangle test (Woop et al. 2013).

    Edges shared by two triangles are evaluated with the same operands in both, so a ray through an edge or
    vertex hits at least one of them. Triangles with a repeated vertex never hit; `jaxss.trace.build_geometry`
    collapses every other zero-area triangle onto one vertex.

    Args:
        pre: the rays' constants, from `precompute`.
        v0, v1, v2: [..., 3] triangle vertices (broadcast against the rays).
        t_max: the largest accepted t, in units of the ray direction (may be inf).

    Returns:
        (hit, t, b1, b2), each [...]: `hit` bool; `t` in (0, t_max] where hit, `inf` elsewhere; (b1, b2) the
        barycentric weights of v1 and v2 (0 where missed).
    """
    u, v, w, a_z, b_z, c_z = _edges(pre, v0, v1, v2)
    inside = ~(((u < 0) | (v < 0) | (w < 0)) & ((u > 0) | (v > 0) | (w > 0)))
    det = u + v + w
    tt = u * (pre.sz * a_z) + v * (pre.sz * b_z) + w * (pre.sz * c_z)
    # Sign-consistent depth test without dividing first: t = tt / det must lie in (0, t_max].
    sdet = jnp.where(det < 0, -det, det)
    stt = jnp.where(det < 0, -tt, tt)
    sdet = jnp.where(det == 0, 1.0, sdet)  # keeps t_max * sdet free of inf * 0
    hit = inside & (det != 0) & (stt > 0) & (stt <= t_max * sdet) & (pre.sz != 0)
    det_safe = jnp.where(hit, det, 1.0)
    inv_det = 1.0 / det_safe
    t = jnp.where(hit, tt * inv_det, jnp.inf)
    b1 = jnp.where(hit, v * inv_det, 0.0)
    b2 = jnp.where(hit, w * inv_det, 0.0)
    return hit, t, b1, b2


def triangle_weights(pre: RayPre, v0, v1, v2):
    """The barycentric weights (b1, b2) of v1 and v2 where each ray meets its triangle's plane.

    The same arithmetic as `triangle` without the inside and depth tests, so on a triangle that `triangle`
    reported hit it gives the same weights; 0 where the determinant is 0.

    Args:
        pre: the rays' constants, from `precompute`.
        v0, v1, v2: [..., 3] triangle vertices (broadcast against the rays).

    Returns:
        (b1, b2), each [...].
    """
    u, v, w, _, _, _ = _edges(pre, v0, v1, v2)
    det = u + v + w
    inv_det = 1.0 / jnp.where(det != 0, det, 1.0)
    return jnp.where(det != 0, v * inv_det, 0.0), jnp.where(det != 0, w * inv_det, 0.0)


def slab(pre: RayPre, lo, hi, t_max):
    """Ray-box test with NaN-free arithmetic (Ize 2013).

    Axis-parallel rays and -0.0 components are handled by `safe_inverse`: a zero component acts as a tiny step
    in its sign's direction, so a parallel ray lying exactly on a slab plane counts as inside on one side only.
    BVH bounds are rounded outward from the geometry, so no surface lies on a box plane and no hit is lost. The
    far distance is scaled by 1 + 2 gamma(3), so float rounding never culls a box the ray hits.

    Args:
        pre: the rays' constants, from `precompute`.
        lo, hi: [..., 3] the box's lower and upper corners (broadcast against the rays).
        t_max: the end of the ray's span, in units of the ray direction (may be inf).

    Returns:
        (hit, t_near), each [...]: hit (bool) when the ray's span [0, t_max] overlaps the box; t_near the entry
        distance, never below 0 (an origin inside the box or on its boundary hits with t_near = 0).
    """
    tx0 = (lo[..., 0] - pre.ox) * pre.ix
    tx1 = (hi[..., 0] - pre.ox) * pre.ix
    ty0 = (lo[..., 1] - pre.oy) * pre.iy
    ty1 = (hi[..., 1] - pre.oy) * pre.iy
    tz0 = (lo[..., 2] - pre.oz) * pre.iz
    tz1 = (hi[..., 2] - pre.oz) * pre.iz
    tnear = _max(_max(_min(tx0, tx1), _min(ty0, ty1)), _max(_min(tz0, tz1), 0.0))
    tfar = _min(_min(_max(tx0, tx1), _max(ty0, ty1)), _min(_max(tz0, tz1), t_max)) * _FAR_SCALE
    return tnear <= tfar, tnear


OFFSET_ULPS = 8.0


def offset_magnitude(tri_verts: jax.Array) -> jax.Array:
    """The per-coordinate magnitude that `offset_origin` scales by, for points on triangles `tri_verts`.

    Args:
        tri_verts: [..., 3, 3] the corners of each point's triangle.

    Returns:
        [..., 3]: max over the corners of |coordinate|, and at least the triangle's extent (its largest side of
        the bounding box), so the offset clears both the interpolation error of a hit point and the watertight
        test's own error for an origin that close to the plane.
    """
    extent = jnp.max(jnp.max(tri_verts, axis=-2) - jnp.min(tri_verts, axis=-2), axis=-1, keepdims=True)
    return jnp.maximum(jnp.max(jnp.abs(tri_verts), axis=-2), extent)


def offset_origin(p: jax.Array, n: jax.Array, magnitude: jax.Array) -> jax.Array:
    """Move a hit point off its surface, to the side the normal n points to.

    A hit point interpolated from the vertices has an error of a few ulps of the coordinates in each, so its
    distance to the plane is off by about 3 sum_k |n_k| ulp(magnitude_k); the watertight test of a ray starting
    that close to the plane errs by ulps of the extent. Each coordinate moves by OFFSET_ULPS (8) ulps of its
    magnitude with the sign of n_k, which moves the point 8 sum_k |n_k| ulp(magnitude_k) off the plane: clear
    of that error at any scale and any distance from the origin. (Waechter and Binder offset 256 ulps of the
    point's own coordinates and a fixed 1/65536 near the origin: 1e5 from the origin that is a unit long, and
    light came through small objects.)

    Args:
        p: [..., 3] hit points, float32 or float64.
        n: [..., 3] normals facing the side the new ray leaves from (flip it for transmission); only the signs
            of its components are used.
        magnitude: [..., 3] the largest absolute value of each coordinate over the hit triangle's vertices, at
            least the triangle's extent: `offset_magnitude` of the hit triangle. Required: |p| alone leaves a
            point near a coordinate plane (or one far from its triangle's other corners) on its own surface.

    Returns:
        [..., 3] the offset points, dtype of `p`; a coordinate whose offset is not finite keeps its value in `p`.
    """
    fi = jnp.finfo(p.dtype)
    step = OFFSET_ULPS * fi.eps * jnp.maximum(magnitude, fi.tiny)  # >= 8 ulps of any |p_k| <= magnitude_k
    q = p + jnp.sign(n) * step
    return jnp.where(jnp.isfinite(q), q, p)
