"""Whitted-style shading: direct light with shadow rays, mirror reflection, dielectric refraction.

This module owns what a hit looks like: materials, textures, lights, and the secondary rays a hit sends. It asks the
tracer for hits and knows nothing of cameras, pixels or sampling methods. Which effects are compiled is
decided by the static `Effects` derived from the scene (`jaxss.render.derive_effects`): with no reflecting or refracting
material there is no secondary-ray traversal in the program; with no shadow-casting light there is no
shadow-ray traversal.

The ray tree that these terms are summed over, level by level, is `jaxss.render._tree`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple

import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from jaxss.render._compile import DeviceScene
from jaxss.render._effects import Effects
from jaxss.render._surface import (
    _dot,
    _fresnel_refract,
    _light_at,
    _normalize,
    _Surface,
    _surface,
    reflect,
    shadow_t_max,
)
from jaxss.scene import MaterialKind
from jaxss.trace import (
    Hit,
    Status,
    TraceConfig,
    any_hit,
    light_occluded,
    offset_origin,
    status_or,
    sun_occluded,
)

# Device codes of the material and texture kinds (plain ints: jnp compares against them).
_UNLIT, _PHONG, _MIRROR, _GLASS = (int(MaterialKind[k]) for k in ("UNLIT", "PHONG", "MIRROR", "GLASS"))


@dataclass(frozen=True)
class ShadeConfig:
    """Static shading settings."""

    max_streams: int = 4
    trace: TraceConfig = TraceConfig()
    texture_footprint: float = 0.0  # camera rays' textures filtered over this many pixels (0: point lookups)
    # Ray-tree levels from 1 on run over their live slots, samples / level_chunk at a time; 0: over all their slots
    # at once (the reference the chunked levels are tested against).
    level_chunk: int = 4


def exact_config(effects: Effects, config: ShadeConfig = ShadeConfig()) -> ShadeConfig:
    """`config` with enough streams for the scene's whole ray tree: no branch is ever dropped.

    With glass, every level may split each stream in two, so a tree of depth D needs 2**D streams; without glass
    one stream holds every ray. References use this (they must answer every branch).

    Args:
        effects: the scene's static effects.
        config: the settings to keep otherwise.
    """
    need = 2**effects.depth if effects.refraction else 1
    return dataclasses.replace(config, max_streams=max(config.max_streams, need))


class Features(NamedTuple):
    """Per-sample record of the primary hit, for the feature tests of SAS (SPEC section 4.2)."""

    obj: Int[Array, " N"]  # ObjectID of the primary hit, -1 for background
    shadow_mask: Int[Array, " N"]  # bit i set when light i is blocked (or faces away) at the primary hit
    reflect_obj: Int[Array, " N"]  # ObjectID hit by the primary's reflection ray, -1 when none
    refract_obj: Int[Array, " N"]  # ObjectID hit by the primary's refraction ray, -1 when none
    textured: Array  # bool: the primary surface has a texture
    normal: Float[Array, "N 3"]  # shading normal of the primary hit (facing the camera), 0 on background
    st: Float[Array, "N 2"]  # texture coordinates of a textured hit (uv times the texture scale), else 0
    tex: Int[Array, " N"]  # the material of a textured hit (which texture), -1 where untextured
    tri: Int[Array, " N"]  # the triangle of the primary hit (triangle order), -1 for background


_BUNDLES = {"light_tiles": light_occluded, "sun_tiles": sun_occluded}  # `Effects.shadow_paths` -> any-hit query


class RayCounts(NamedTuple):
    """Rays actually traced, by kind (device scalars), and the secondary rays dropped at the stream limit."""

    primary: Array
    shadow: Array
    reflection: Array
    refraction: Array
    dropped: Array | int = 0  # glass splits beyond `ShadeConfig.max_streams`: the lighter branch, not traced
    dropped_weight: Array | float = 0.0  # the dropped branches' throughput (mean over RGB), summed over rays
    # work beside the rays (float32 sums): ray-triangle tests the shadow bundles computed (padding included), and
    # ray slots of the fixed-shape BVH queries (shadow rays on the BVH path, reflection and refraction rays)
    shadow_tests: Array | float = 0.0
    bvh_slots: Array | float = 0.0


def _direct(dev: DeviceScene, effects: Effects, s: _Surface, d, config: ShadeConfig):
    """Lambert + Blinn-Phong from every light, with shadow rays where the light casts shadows.

    Returns (rgb [N, 3], shadow_mask [N] int, shadow rays traced, status [N]: the OR of the shadow rays'
    `Status` bits of each ray).
    """
    n = d.shape[0]
    rgb = jnp.zeros((n, 3), d.dtype)
    mask = jnp.zeros((n,), jnp.int32)
    status = jnp.zeros((n,), jnp.int32)
    if not effects.lit or effects.n_lights == 0:
        return rgb, mask, (jnp.int32(0), jnp.zeros((2,), jnp.float32)), status
    per_light = [_light_at(dev, s, i) for i in range(effects.n_lights)]
    # Shadow rays go through the light's cells (one bundle per light: a cube around a point light, a grid across
    # a directional one); under `TraceConfig.shadow_bvh`, all of them in one batched BVH any-hit query.
    shadow_lights = [i for i in range(effects.n_lights) if effects.shadows[i]]
    tc = config.trace
    tiled = [i for i in shadow_lights if effects.shadow_paths[i] in _BUNDLES and not tc.shadow_bvh]
    bvh_lights = [i for i in shadow_lights if i not in tiled]
    blocked = {}
    n_shadow = jnp.int32(0)
    tests = jnp.zeros((), jnp.float32)
    slots = 0
    origin = offset_origin(s.point, s.n_geo, s.magnitude) if shadow_lights else None
    for i in tiled:
        facing = per_light[i][3]
        occluded = _BUNDLES[effects.shadow_paths[i]]
        occ, work = occluded(
            dev.light_tiles[i], origin, s.tri, facing, rays_per_block=tc.light_block, chunk=tc.pair_chunk
        )
        tests = tests + work["lanes"].astype(jnp.float32)
        blocked[i] = occ
        status = status | dev.light_tiles[i].bins.status
        n_shadow = n_shadow + jnp.sum(facing, dtype=jnp.int32)
    if bvh_lights:
        oo, dd, tt, aa = [], [], [], []
        for i in bvh_lights:
            l_dir, _, _, facing, dist, is_point = per_light[i]
            tt.append(shadow_t_max(dist, is_point))
            oo.append(origin)
            dd.append(l_dir)
            aa.append(facing)
        act = jnp.concatenate(aa)
        occ, occ_status = any_hit(
            dev.geom, jnp.concatenate(oo), jnp.concatenate(dd), jnp.concatenate(tt), act, config=tc
        )
        status = status | status_or(occ_status.reshape(len(bvh_lights), n), axis=0)
        n_shadow = n_shadow + jnp.sum(act, dtype=jnp.int32)
        slots += act.shape[0]
        for k, i in enumerate(bvh_lights):
            blocked[i] = occ[k * n : (k + 1) * n]
    for i in range(effects.n_lights):
        l_dir, atten, cos_l, facing, _, _ = per_light[i]
        vis = facing & ~blocked[i] if i in blocked else facing
        h = _normalize(l_dir - d)
        cos_h = jnp.maximum(_dot(s.n_sh, h), 0.0)
        shin = dev.mat_shininess[s.mat]
        spec = jnp.where(cos_h > 0, jnp.power(jnp.where(cos_h > 0, cos_h, 1.0), shin), 0.0)
        diff = jnp.where((s.kind == _PHONG)[..., None], s.diffuse * cos_l[..., None], 0.0)
        c = (diff + dev.mat_specular[s.mat] * spec[..., None]) * (dev.light_color[i] * atten[..., None])
        rgb = rgb + jnp.where(vis[..., None], c, 0.0)
        mask = mask | jnp.where(s.found & ~vis, 1 << i, 0)
    return rgb, mask, (n_shadow, jnp.stack([tests, jnp.float32(slots)])), status


class ShadeResult(NamedTuple):
    """What `shade` returns for N primary rays."""

    rgb: Float[Array, "N 3"]  # linear RGB radiance per sample
    features: Features
    counts: RayCounts
    status: Int[Array, " N"]  # OR of tracer status bits over all rays of the sample


def _next_streams(effects: Effects, config: ShadeConfig, k: int) -> int:
    """Streams of the level after one of `k` streams: glass splits each in two while that fits `max_streams`."""
    return 2 * k if effects.refraction and 2 * k <= config.max_streams else k


def _level_terms(dev: DeviceScene, effects: Effects, config: ShadeConfig, o, d, w, alive, hits: Hit, diff=None):
    """One level's local light at K ray slots: the hits shaded, lit and weighed by their throughput.

    Returns (contrib [K, 3] (0 where not alive), shadow status [K] (0 where not alive), shadow mask [K], shadow
    rays traced, work [2], the `_Surface`).
    """
    s = _surface(dev, effects, o, d, hits, diff)
    direct, smask, (ns, work), shadow_status = _direct(dev, effects, s, d, config)
    amb = jnp.where((s.kind == _PHONG)[..., None], dev.ambient * s.diffuse, 0.0)
    unlit = jnp.where((s.kind == _UNLIT)[..., None], s.diffuse, 0.0)
    local = jnp.where(s.found[..., None], direct + amb + unlit, dev.background)
    contrib = jnp.where(alive[..., None], w * local, 0.0)
    return contrib, jnp.where(alive, shadow_status, 0), smask, ns, work, s


def _child_rays(dev: DeviceScene, effects: Effects, config: ShadeConfig, k: int, s: _Surface, d, w, live):
    """The reflected and refracted rays that K ray slots of a level of `k` streams send from their hits `s`.

    Returns (origins, directions, weights, active: one [K, ...] array per child stream, kinds: one per child
    stream, "reflection", "refraction" or ("mixed", take_t), dropped branches, their weight, STREAM_LIMIT bits [K]).
    """
    refl_coef = jnp.where(
        (s.kind == _MIRROR)[..., None],
        dev.mat_reflectance[s.mat][..., None] * s.diffuse,
        jnp.where((s.kind == _PHONG)[..., None], dev.mat_reflectance[s.mat][..., None], 0.0),
    )
    r_dir = _normalize(reflect(d, s.n_sh))
    # Keep the reflected ray above the geometric surface when the shading normal tilts it under.
    r_dir = jnp.where((_dot(r_dir, s.n_geo) > 0)[..., None], r_dir, _normalize(reflect(d, s.n_geo)))
    live = live & s.found
    n_dropped, w_dropped = jnp.int32(0), jnp.zeros((), w.dtype)
    drop_bits = jnp.zeros(live.shape, jnp.int32)
    if effects.refraction:
        ior = dev.mat_ior[s.mat]
        eta = jnp.where(s.entering, 1.0 / ior, ior)
        f, t_dir, _ = _fresnel_refract(d, s.n_sh, eta)
        glass = s.kind == _GLASS
        refl_coef = jnp.where(glass[..., None], f[..., None], refl_coef)
        refr_w = w * jnp.where(glass[..., None], (1.0 - f)[..., None] * s.diffuse, 0.0)
        t_ok = glass & (_dot(t_dir, s.n_geo) < 0)
    refl_w = w * refl_coef
    refl_a = live & jnp.any(refl_w > 0, axis=-1)
    r_org = offset_origin(s.point, s.n_geo, s.magnitude)
    if not effects.refraction:
        return [r_org], [r_dir], [refl_w], [refl_a], ["reflection"], n_dropped, w_dropped, drop_bits
    refr_a = live & t_ok & jnp.any(refr_w > 0, axis=-1)
    t_org = offset_origin(s.point, -s.n_geo, s.magnitude)
    if _next_streams(effects, config, k) == 2 * k:
        kinds = ["reflection", "refraction"]
        return (
            [r_org, t_org],
            [r_dir, t_dir],
            [refl_w, refr_w],
            [refl_a, refr_a],
            kinds,
            n_dropped,
            w_dropped,
            drop_bits,
        )
    # Follow the heavier branch only (see the module docstring of `jaxss.render._tree`).
    take_t = refr_a & (~refl_a | (refr_w.sum(-1) > refl_w.sum(-1)))
    both = refl_a & refr_a
    n_dropped = jnp.sum(both, dtype=jnp.int32)  # counted, never silent, and weighed:
    lost = jnp.where(take_t[..., None], refl_w, refr_w).mean(-1)
    w_dropped = jnp.sum(jnp.where(both, lost, 0.0))
    drop_bits = jnp.where(both, int(Status.STREAM_LIMIT), 0)  # and flagged on the sample: its light is not all there
    return (
        [jnp.where(take_t[..., None], t_org, r_org)],
        [jnp.where(take_t[..., None], t_dir, r_dir)],
        [jnp.where(take_t[..., None], refr_w, refl_w)],
        [refl_a | refr_a],
        [("mixed", take_t)],
        n_dropped,
        w_dropped,
        drop_bits,
    )


def _count_kinds(n_refl, n_refr, kinds, active):
    """The reflection and refraction counts plus the active rays of each child stream of `kinds`."""
    for kd, a in zip(kinds, active, strict=True):
        if kd == "reflection":
            n_refl = n_refl + jnp.sum(a, dtype=jnp.int32)
        elif kd == "refraction":
            n_refr = n_refr + jnp.sum(a, dtype=jnp.int32)
        else:
            take_t = kd[1]
            n_refr = n_refr + jnp.sum(a & take_t, dtype=jnp.int32)
            n_refl = n_refl + jnp.sum(a & ~take_t, dtype=jnp.int32)
    return n_refl, n_refr
