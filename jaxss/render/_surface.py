"""What a hit looks like to the shader: the surface record at a hit, the light geometry there, its shadow rays.

This module owns the hit-point conventions every ray of the ray tree shares: the point from barycentrics, the
normals facing the incoming ray, the offset magnitude, the material and texel, and the shadow rays towards a
light (origin offset, direction, bound, activity) that `jaxss.render.shade` traces and benchmarks rebuild.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from jaxss.render._compile import DeviceScene
from jaxss.render._effects import Effects
from jaxss.render._textures import texture as _texture
from jaxss.scene import MaterialKind, TextureKind
from jaxss.trace import EPS_LIGHT, Hit, offset_magnitude, offset_origin

_PHONG, _MIRROR, _GLASS = (int(MaterialKind[k]) for k in ("PHONG", "MIRROR", "GLASS"))


def _dot(a, b):
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _normalize(v):
    n2 = _dot(v, v)
    ok = n2 > 0
    inv = jnp.where(ok, jax.lax.rsqrt(jnp.where(ok, n2, 1.0)), 0.0)
    return v * inv[..., None]


class _Surface(NamedTuple):
    found: Array
    point: Array
    n_geo: Array  # geometric normal facing the incoming ray
    n_sh: Array  # shading normal facing the incoming ray
    entering: Array  # the ray arrives on the front (outward) side
    mat: Array
    kind: Array
    diffuse: Array
    textured: Array
    magnitude: Array  # [N, 3] per coordinate: max(|vertex coordinate|, triangle extent); scales the offset
    tri: Array  # the hit triangle, -1 for none


def _surface(dev: DeviceScene, effects: Effects, o, d, hit: Hit) -> _Surface:
    found = hit.tri >= 0
    tri = jnp.maximum(hit.tri, 0)
    b0 = (1.0 - hit.b1 - hit.b2)[..., None]
    # The hit point from barycentrics, not o + t d: its error is then a few ulps of the vertex coordinates,
    # which is what the origin offset of secondary rays is scaled by (`jaxss.trace.offset_origin`).
    tv = dev.geom.tri_verts[tri]
    p = tv[..., 0, :] * b0 + tv[..., 1, :] * hit.b1[..., None] + tv[..., 2, :] * hit.b2[..., None]
    p = jnp.where(found[..., None], p, o)
    ng = hit.normal
    entering = _dot(ng, d) < 0
    sgn = jnp.where(entering, 1.0, -1.0)[..., None]
    vn = dev.vnormal[tri]
    ns = _normalize(vn[..., 0, :] * b0 + vn[..., 1, :] * hit.b1[..., None] + vn[..., 2, :] * hit.b2[..., None])
    ns = jnp.where((_dot(ns, ns) > 0)[..., None], ns, ng)
    obj = jnp.maximum(hit.obj, 0)
    mat = dev.obj_material[obj]
    kind = jnp.where(found, dev.mat_kind[mat], -1)
    if effects.textures:
        uvs = dev.uv[tri]
        uv = uvs[..., 0, :] * b0 + uvs[..., 1, :] * hit.b1[..., None] + uvs[..., 2, :] * hit.b2[..., None]
        texel = _texture(dev, effects, mat, uv)
        textured = found & (dev.tex_kind[mat] != int(TextureKind.NONE))
    else:
        texel = 1.0
        textured = jnp.zeros_like(found)
    diffuse = dev.mat_color[mat] * texel
    # The offset must clear the interpolation error (ulps of each coordinate) and the intersection test's own
    # error for an origin near the plane (ulps of the triangle's extent seen from there).
    mag = offset_magnitude(tv)
    return _Surface(found, p, ng * sgn, ns * sgn, entering, mat, kind, diffuse, textured, mag, hit.tri)


def _light_at(dev: DeviceScene, s: _Surface, i: int):
    """(direction to light i, attenuation, cos at the shading normal, facing, distance, is_point) per sample."""
    lit_here = s.found & ((s.kind == _PHONG) | (s.kind == _MIRROR) | (s.kind == _GLASS))
    is_point = dev.light_is_point[i]
    to_light = jnp.where(is_point, dev.light_pos[i] - s.point, -dev.light_dir[i][None, :])
    dist2 = _dot(to_light, to_light)
    l_dir = _normalize(to_light)
    atten = jnp.where(is_point, 1.0 / jnp.where(dist2 > 0, dist2, 1.0), 1.0)
    cos_l = _dot(s.n_sh, l_dir)
    cos_g = _dot(s.n_geo, l_dir)
    facing = lit_here & (cos_l > 0) & (cos_g > 0)
    return l_dir, atten, cos_l, facing, jnp.sqrt(dist2), is_point


def shadow_t_max(dist, is_point):
    """The shadow ray's bound: point lights, the distance shortened by EPS_LIGHT (relative); directional, inf."""
    return jnp.where(is_point, dist * (1.0 - EPS_LIGHT), jnp.inf)


class ShadowRays(NamedTuple):
    """The shadow rays the shader traces towards one light, for N hits."""

    origin: Float[Array, "N 3"]  # the hit point, offset off its surface (`jaxss.trace.offset_origin`)
    direction: Float[Array, "N 3"]  # unit, towards the light
    t_max: Float[Array, " N"]  # point light: the distance shortened by EPS_LIGHT; directional: inf
    active: Array  # bool [N]: the surface is lit and faces the light
    own_tri: Int[Array, " N"]  # the triangle the origin lies on


def shadow_rays(
    dev: DeviceScene,
    effects: Effects,
    origins: Float[Array, "N 3"],
    directions: Float[Array, "N 3"],
    hit: Hit,
    light: int,
) -> ShadowRays:
    """The shadow rays towards light `light` that `shade` traces at the closest hits `hit` of rays.

    For benchmarks and cross-checks: the same origins, offsets, directions, bounds and activity as the shader.

    Args:
        dev: the scene's device arrays.
        effects: the static effects.
        origins, directions: [N, 3] the rays that found `hit`.
        hit: their closest hits ([N] leaves).
        light: the light's index (static).

    Returns:
        `ShadowRays`.
    """
    s = _surface(dev, effects, origins, directions, hit)
    l_dir, _, _, facing, dist, is_point = _light_at(dev, s, light)
    return ShadowRays(offset_origin(s.point, s.n_geo, s.magnitude), l_dir, shadow_t_max(dist, is_point), facing, s.tri)
