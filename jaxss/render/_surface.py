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
from jaxss.render._textures import texture_filtered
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
    st: Array  # [N, 2] texture coordinates (uv times the texture's scale), 0 where untextured
    tex: Array  # the material of a textured hit, -1 where untextured


def _surface(dev: DeviceScene, effects: Effects, o, d, hit: Hit, diff=None) -> _Surface:
    """The surface record at the hits `hit` of rays (o, d); `diff`: the directions (dx, dy) [N, 3] of the rays
    one footprint step away in x and in y from the same origins, to filter textures over that footprint."""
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
        if diff is None:
            texel = _texture(dev, effects, mat, uv)
        else:
            texel = texture_filtered(dev, effects, mat, uv, _uv_steps(tv, uvs, p, ng, o, diff))
        textured = found & (dev.tex_kind[mat] != int(TextureKind.NONE))
        st = jnp.where(textured[..., None], uv * dev.tex_scale[mat][..., None], 0.0)
    else:
        texel = 1.0
        textured = jnp.zeros_like(found)
        st = jnp.zeros(found.shape + (2,), d.dtype)
    tex = jnp.where(textured, mat, -1)
    diffuse = dev.mat_color[mat] * texel
    # The offset must clear the interpolation error (ulps of each coordinate) and the intersection test's own
    # error for an origin near the plane (ulps of the triangle's extent seen from there).
    mag = offset_magnitude(tv)
    return _Surface(found, p, ng * sgn, ns * sgn, entering, mat, kind, diffuse, textured, mag, hit.tri, st, tex)


# A footprint that cannot be found (the neighbouring ray runs parallel to the plane or away from it: the pixel
# reaches the horizon) is this wide in uv: the filter then returns the texture's mean.
_FAR = 1e30


def _uv_steps(tv, uvs, p, n, o, diff):
    """The uv steps [N, 2, 2] of one footprint step in x and in y at hit points `p` (ray differentials).

    Each neighbouring ray (origin `o`, direction ``diff[a]``) meets the plane of the hit triangle (vertices
    `tv` [N, 3, 3], normal `n`); the step of its point from `p`, in the triangle's barycentrics, maps through
    the corners' uvs `uvs` [N, 3, 2]. Degenerate triangles give zero steps (the point lookup), a neighbour
    that misses the plane `_FAR`.
    """
    e1 = tv[..., 1, :] - tv[..., 0, :]
    e2 = tv[..., 2, :] - tv[..., 0, :]
    d11, d12, d22 = _dot(e1, e1), _dot(e1, e2), _dot(e2, e2)
    det = d11 * d22 - d12 * d12
    ok_tri = det > 0
    inv = jnp.where(ok_tri, 1.0 / jnp.where(ok_tri, det, 1.0), 0.0)
    du1 = uvs[..., 1, :] - uvs[..., 0, :]
    du2 = uvs[..., 2, :] - uvs[..., 0, :]
    dist = _dot(p - o, n)
    steps = []
    for dd in diff:
        den = _dot(dd, n)
        t = dist / jnp.where(den != 0, den, 1.0)
        ok = (den != 0) & (t > 0) & jnp.isfinite(t)
        q = o + dd * jnp.where(ok, t, 0.0)[..., None]
        dp = q - p
        a1, a2 = _dot(dp, e1), _dot(dp, e2)
        b1 = (d22 * a1 - d12 * a2) * inv
        b2 = (d11 * a2 - d12 * a1) * inv
        duv = b1[..., None] * du1 + b2[..., None] * du2
        ok = ok & jnp.all(jnp.isfinite(duv) & (jnp.abs(duv) < _FAR), axis=-1)  # no inf, no inf * 0
        steps.append(jnp.where(ok[..., None], duv, _FAR))
    return jnp.stack(steps, axis=-2)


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


def _fresnel_refract(d, n, eta):
    """Dielectric Fresnel reflectance (unpolarised) and refracted direction; n faces the incoming ray.

    eta = n1 / n2. Total internal reflection gives F = 1 and a zero direction. NaN-free (double where).
    """
    cos_i = jnp.clip(-_dot(d, n), 0.0, 1.0)
    sin2_t = eta * eta * (1.0 - cos_i * cos_i)
    tir = sin2_t >= 1.0
    cos_t = jnp.sqrt(jnp.where(tir, 0.0, 1.0 - sin2_t))
    n1, n2 = eta, 1.0  # ratios suffice
    rs_d = n1 * cos_i + n2 * cos_t
    rp_d = n2 * cos_i + n1 * cos_t
    rs = jnp.where(rs_d > 0, (n1 * cos_i - n2 * cos_t) / jnp.where(rs_d > 0, rs_d, 1.0), 1.0)
    rp = jnp.where(rp_d > 0, (n2 * cos_i - n1 * cos_t) / jnp.where(rp_d > 0, rp_d, 1.0), 1.0)
    f = jnp.where(tir, 1.0, 0.5 * (rs * rs + rp * rp))
    t_dir = eta[..., None] * d + (eta * cos_i - cos_t)[..., None] * n
    t_dir = jnp.where(tir[..., None], 0.0, _normalize(t_dir))
    return jnp.clip(f, 0.0, 1.0), t_dir, tir


def reflect(d: Float[Array, "... 3"], n: Float[Array, "... 3"]) -> Float[Array, "... 3"]:
    """The mirror direction of `d` about the unit normal `n`: d - 2 (d . n) n (same length as `d`)."""
    return d - 2.0 * _dot(d, n)[..., None] * n
