"""Whitted-style shading: direct light with shadow rays, mirror reflection, dielectric refraction.

This module owns what a hit looks like: materials, textures, lights and the secondary-ray tree. It asks the
tracer for hits and knows nothing of cameras, pixels or sampling methods. Which effects are compiled is
decided by the static `Effects` derived from the scene (`jaxss.render.derive_effects`): with no reflecting or refracting
material there is no secondary-ray traversal in the program; with no shadow-casting light there is no
shadow-ray traversal.

The ray tree runs level by level with fixed shapes: the first levels unrolled while the number of streams grows,
the rest (all with the same number of streams) as one loop. Level k holds up to `max_streams` ray streams per
sample (a stream is one ray per sample with an RGB throughput weight); a glass hit splits a stream into a
reflected and a refracted one. Where splitting would exceed `max_streams`, each stream follows only its
heavier branch (our choice, documented: the lighter branch's contribution is dropped beyond that level; each
dropped branch is counted in `RayCounts.dropped`, weighed in `RayCounts.dropped_weight`, and sets
`Status.STREAM_LIMIT` on its sample, so a result that lost light says so by name).
All streams of a level are traced in one batched query; inactive rays are compacted away by the tracer, so
only live rays cost traversal. Rays that exhaust the depth contribute nothing (black), as in pbrt.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple

import jax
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
    closest_hit,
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


class _Tree(NamedTuple):
    """The ray tree's state between levels: the streams of the level ([S, N] leading axes) and the sums so far."""

    o: Array  # [S, N, 3]
    d: Array
    w: Array  # [S, N, 3] throughput
    alive: Array  # [S, N] bool
    hits: Hit  # [S, N] leaves
    rgb: Array  # [N, 3]
    status: Array  # [N]
    n_shadow: Array
    n_refl: Array
    n_refr: Array
    n_dropped: Array
    w_dropped: Array  # the dropped branches' throughput (mean over RGB), summed: radiance not traced
    work: Array  # [2] float32: shadow-bundle ray-triangle tests, BVH query slots


def _next_streams(effects: Effects, config: ShadeConfig, k: int) -> int:
    """Streams of the level after one of `k` streams: glass splits each in two while that fits `max_streams`."""
    return 2 * k if effects.refraction and 2 * k <= config.max_streams else k


def _local(dev, effects, config, tr: _Tree, diff=None):
    """Shade the hits of the level's streams into `tr.rgb`; `diff`: level 0's ray differentials (see `shade`)."""
    k, n = tr.alive.shape
    flat = lambda x: x.reshape((k * n,) + x.shape[2:])  # noqa: E731
    of, df, wf, af = flat(tr.o), flat(tr.d), flat(tr.w), flat(tr.alive)
    s = _surface(dev, effects, of, df, jax.tree.map(flat, tr.hits), diff)
    direct, smask, (ns, work), shadow_status = _direct(dev, effects, s, df, config)
    status = tr.status | status_or(jnp.where(af, shadow_status, 0).reshape(k, n), axis=0)
    amb = jnp.where((s.kind == _PHONG)[..., None], dev.ambient * s.diffuse, 0.0)
    unlit = jnp.where((s.kind == _UNLIT)[..., None], s.diffuse, 0.0)
    local = jnp.where(s.found[..., None], direct + amb + unlit, dev.background)
    contrib = jnp.where(af[..., None], wf * local, 0.0)
    rgb = tr.rgb + contrib.reshape(k, n, 3).sum(0)
    tr = tr._replace(rgb=rgb, status=status, n_shadow=tr.n_shadow + ns, work=tr.work + work)
    return tr, s, smask, (of, df, wf, af)


def _children(dev, effects, config, tr: _Tree, s: _Surface, flat):
    """Trace the level's children (reflection, refraction), the next level's streams; also the children's hits."""
    of, df, wf, af = flat
    k, n = tr.alive.shape
    live = af & s.found
    refl_coef = jnp.where(
        (s.kind == _MIRROR)[..., None],
        dev.mat_reflectance[s.mat][..., None] * s.diffuse,
        jnp.where((s.kind == _PHONG)[..., None], dev.mat_reflectance[s.mat][..., None], 0.0),
    )
    r_dir = _normalize(reflect(df, s.n_sh))
    # Keep the reflected ray above the geometric surface when the shading normal tilts it under.
    r_dir = jnp.where((_dot(r_dir, s.n_geo) > 0)[..., None], r_dir, _normalize(reflect(df, s.n_geo)))
    children_o, children_d, children_w, children_a, kinds = [], [], [], [], []
    n_dropped, w_dropped = tr.n_dropped, tr.w_dropped
    drop_status = 0
    if effects.refraction:
        ior = dev.mat_ior[s.mat]
        eta = jnp.where(s.entering, 1.0 / ior, ior)
        f, t_dir, _ = _fresnel_refract(df, s.n_sh, eta)
        glass = s.kind == _GLASS
        refl_coef = jnp.where(glass[..., None], f[..., None], refl_coef)
        refr_w = wf * jnp.where(glass[..., None], (1.0 - f)[..., None] * s.diffuse, 0.0)
        t_ok = glass & (_dot(t_dir, s.n_geo) < 0)
    refl_w = wf * refl_coef
    refl_a = live & jnp.any(refl_w > 0, axis=-1)
    r_org = offset_origin(s.point, s.n_geo, s.magnitude)
    if effects.refraction:
        refr_a = live & t_ok & jnp.any(refr_w > 0, axis=-1)
        t_org = offset_origin(s.point, -s.n_geo, s.magnitude)
        if _next_streams(effects, config, k) == 2 * k:
            children_o += [r_org, t_org]
            children_d += [r_dir, t_dir]
            children_w += [refl_w, refr_w]
            children_a += [refl_a, refr_a]
            kinds += ["reflection", "refraction"]
        else:
            # Follow the heavier branch only (see the module docstring).
            take_t = refr_a & (~refl_a | (refr_w.sum(-1) > refl_w.sum(-1)))
            both = refl_a & refr_a
            n_dropped = n_dropped + jnp.sum(both, dtype=jnp.int32)  # counted, never silent, and weighed:
            lost = jnp.where(take_t[..., None], refl_w, refr_w).mean(-1)
            w_dropped = w_dropped + jnp.sum(jnp.where(both, lost, 0.0))
            # and flagged on the sample: its light is not all there
            drop_status = status_or(jnp.where(both, int(Status.STREAM_LIMIT), 0).reshape(k, n), axis=0)
            children_o.append(jnp.where(take_t[..., None], t_org, r_org))
            children_d.append(jnp.where(take_t[..., None], t_dir, r_dir))
            children_w.append(jnp.where(take_t[..., None], refr_w, refl_w))
            children_a.append(refl_a | refr_a)
            kinds.append(("mixed", take_t))
    else:
        children_o.append(r_org)
        children_d.append(r_dir)
        children_w.append(refl_w)
        children_a.append(refl_a)
        kinds.append("reflection")
    co = jnp.concatenate(children_o)
    cd = jnp.concatenate(children_d)
    ca = jnp.concatenate(children_a)
    h = closest_hit(dev.geom, co, cd, None, ca, config=config.trace)
    status = tr.status | status_or(h.status.reshape(-1, n), axis=0) | drop_status
    n_refl, n_refr = tr.n_refl, tr.n_refr
    for j, kd in enumerate(kinds):
        a_j = children_a[j]
        if kd == "reflection":
            n_refl = n_refl + jnp.sum(a_j, dtype=jnp.int32)
        elif kd == "refraction":
            n_refr = n_refr + jnp.sum(a_j, dtype=jnp.int32)
        else:
            take_t = kd[1]
            n_refr = n_refr + jnp.sum(a_j & take_t, dtype=jnp.int32)
            n_refl = n_refl + jnp.sum(a_j & ~take_t, dtype=jnp.int32)
    m = co.shape[0] // n  # streams of the next level
    nxt = tr._replace(
        o=co.reshape(m, n, 3),
        d=cd.reshape(m, n, 3),
        w=jnp.concatenate(children_w).reshape(m, n, 3),
        alive=ca.reshape(m, n),
        hits=jax.tree.map(lambda x: x.reshape((m, n) + x.shape[1:]), h),
        status=status,
        n_refl=n_refl,
        n_refr=n_refr,
        n_dropped=n_dropped,
        w_dropped=w_dropped,
        work=tr.work + jnp.asarray([0.0, co.shape[0]], jnp.float32),
    )
    return nxt, kinds


def shade(
    dev: DeviceScene,
    effects: Effects,
    origins: Float[Array, "N 3"],
    directions: Float[Array, "N 3"],
    primary: Hit,
    config: ShadeConfig = ShadeConfig(),
    diff=None,
) -> ShadeResult:
    """Radiance along N primary rays whose closest hits are `primary`: the Whitted ray tree of the module docstring.

    Args:
        dev: the scene's device arrays.
        effects: the static effects (which shadow, reflection and refraction queries the program holds).
        origins: [N, 3] ray origins.
        directions: [N, 3] unit ray directions.
        primary: the closest hits of those rays ([N] leaves), from any closest-hit query.
        config: static shading settings (streams per sample, traversal settings).
        diff: optional (dx, dy) [N, 3]: the directions of the rays a footprint away in x and in y from the same
            origins (ray differentials); the primary hits' textures are then filtered over that footprint.

    Returns:
        `ShadeResult`: linear RGB [N, 3], the primary hits' `Features`, `RayCounts` of the rays traced, and the
        OR of `Status` bits over every ray of each sample [N].
    """
    n = origins.shape[0]
    dt = origins.dtype
    zero = jnp.int32(0)
    tr = _Tree(
        origins[None],
        directions[None],
        jnp.ones((1, n, 3), dt),
        jnp.ones((1, n), bool),
        jax.tree.map(lambda x: x[None], primary),
        jnp.zeros((n, 3), dt),
        primary.status,
        zero,
        zero,
        zero,
        zero,
        jnp.zeros((), dt),
        jnp.zeros((2,), jnp.float32),
    )
    # Level 0: the primary hits, and their features.
    tr, s, smask, flat = _local(dev, effects, config, tr, diff)
    feat = Features(
        obj=primary.obj,
        shadow_mask=smask,
        reflect_obj=jnp.full((n,), -1, jnp.int32),
        refract_obj=jnp.full((n,), -1, jnp.int32),
        textured=s.textured,
        normal=jnp.where(s.found[..., None], s.n_sh, 0.0),
        st=s.st,
        tex=s.tex,
    )
    if effects.depth > 0:
        tr, kinds = _children(dev, effects, config, tr, s, flat)
        for j, kd in enumerate(kinds):
            seen = jnp.where(tr.alive[j], tr.hits.obj[j], -1)
            if kd == "reflection":
                feat = feat._replace(reflect_obj=seen)
            elif kd == "refraction":
                feat = feat._replace(refract_obj=seen)

    def level(tr):
        tr, s, _, flat = _local(dev, effects, config, tr)
        return _children(dev, effects, config, tr, s, flat)[0]

    # Levels 1 .. depth - 1; once a level has as many streams as the next, the remaining levels are the same
    # program, run as one loop (one compiled body instead of one per level).
    lv = 1
    while lv < effects.depth and _next_streams(effects, config, tr.alive.shape[0]) != tr.alive.shape[0]:
        tr = level(tr)
        lv += 1
    if effects.depth - lv >= 2:
        tr = jax.lax.fori_loop(0, effects.depth - lv, lambda _, t: level(t), tr)
    elif effects.depth - lv == 1:
        tr = level(tr)
    if effects.depth > 0:  # the last level: its hits are shaded, no children
        tr = _local(dev, effects, config, tr)[0]
    rgb = tr.rgb  # no clamp: every term is non-negative, and the tests check that on the unclamped sums
    counts = RayCounts(
        jnp.int32(n), tr.n_shadow, tr.n_refl, tr.n_refr, tr.n_dropped, tr.w_dropped, tr.work[0], tr.work[1]
    )
    return ShadeResult(rgb, feat, counts, tr.status)
