"""The Whitted ray tree of a batch of samples, level by level, over the shading terms of `jaxss.render._shading`.

The ray tree runs level by level with fixed shapes: the first levels unrolled while the number of streams grows,
the rest (all with the same number of streams) as one loop. Level k holds up to `max_streams` ray streams per
sample (a stream is one ray per sample with an RGB throughput weight); a glass hit splits a stream into a
reflected and a refracted one. Where splitting would exceed `max_streams`, each stream follows only its
heavier branch (our choice, documented: the lighter branch's contribution is dropped beyond that level; each
dropped branch is counted in `RayCounts.dropped`, weighed in `RayCounts.dropped_weight`, and sets
`Status.STREAM_LIMIT` on its sample, so a result that lost light says so by name).

Level 0 (the primary hits, nearly all alive) is shaded and traced over every sample at once. From level 1 on,
where most slots are dead (on `whitted`, 16% of level 1's slots are alive, under 3% from level 3), the live slots
are compacted and a level runs over them in chunks of `ShadeConfig.level_chunk` samples' worth (a loop whose trip
count is the live count over the chunk): surfaces, shadow rays and the children's BVH query cost what the live rays
cost, not what the slots do. Each slot's terms land in its own place of the level's [streams, samples] arrays, so
the sums over streams are the same as over the whole level. Rays that exhaust the depth contribute nothing
(black), as in pbrt. It knows nothing of cameras, pixels or sampling methods.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from jaxss.render._compile import DeviceScene
from jaxss.render._effects import Effects
from jaxss.render._shading import (
    Features,
    RayCounts,
    ShadeConfig,
    ShadeResult,
    _child_rays,
    _count_kinds,
    _level_terms,
    _next_streams,
)
from jaxss.render._surface import _Surface
from jaxss.trace import Hit, closest_hit, mask_hits, status_or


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


def _stream_sum(x):
    """x [k, n, ...] summed over its streams, written out: as a reduction over the (short) stream axis, XLA on the
    CPU emits a library reduction that runs on one thread; stream 0 first, as the reduction would."""
    out = x[0]
    for j in range(1, x.shape[0]):
        out = out + x[j]
    return out


def _local(dev, effects, config, tr: _Tree, diff=None):
    """Shade the hits of the level's streams into `tr.rgb`; `diff`: level 0's ray differentials (see `shade`)."""
    k, n = tr.alive.shape
    flat = lambda x: x.reshape((k * n,) + x.shape[2:])  # noqa: E731
    of, df, wf, af = flat(tr.o), flat(tr.d), flat(tr.w), flat(tr.alive)
    contrib, shadow_status, smask, ns, work, s = _level_terms(
        dev, effects, config, of, df, wf, af, jax.tree.map(flat, tr.hits), diff
    )
    status = tr.status | status_or(shadow_status.reshape(k, n), axis=0)
    rgb = tr.rgb + _stream_sum(contrib.reshape(k, n, 3))
    tr = tr._replace(rgb=rgb, status=status, n_shadow=tr.n_shadow + ns, work=tr.work + work)
    return tr, s, smask, (of, df, wf, af)


def _children(dev, effects, config, tr: _Tree, s: _Surface, flat):
    """Trace the level's children (reflection, refraction), the next level's streams; also the children's kinds."""
    of, df, wf, af = flat
    k, n = tr.alive.shape
    co_l, cd_l, cw_l, ca_l, kinds, nd, wd, drop_bits = _child_rays(dev, effects, config, k, s, df, wf, af)
    co, cd, ca = jnp.concatenate(co_l), jnp.concatenate(cd_l), jnp.concatenate(ca_l)
    h = closest_hit(dev.geom, co, cd, None, ca, config=config.trace)
    status = tr.status | status_or(h.status.reshape(-1, n), axis=0) | status_or(drop_bits.reshape(k, n), axis=0)
    n_refl, n_refr = _count_kinds(tr.n_refl, tr.n_refr, kinds, ca_l)
    m = co.shape[0] // n  # streams of the next level
    nxt = tr._replace(
        o=co.reshape(m, n, 3),
        d=cd.reshape(m, n, 3),
        w=jnp.concatenate(cw_l).reshape(m, n, 3),
        alive=ca.reshape(m, n),
        hits=jax.tree.map(lambda x: x.reshape((m, n) + x.shape[1:]), h),
        status=status,
        n_refl=n_refl,
        n_refr=n_refr,
        n_dropped=tr.n_dropped + nd,
        w_dropped=tr.w_dropped + wd,
        work=tr.work + jnp.asarray([0.0, co.shape[0]], jnp.float32),
    )
    return nxt, kinds


def _level_chunked(dev, effects, config, tr: _Tree, children: bool) -> _Tree:
    """One level from level 1 on: shade its live slots, and with `children` trace the next level, in chunks.

    The same terms and the same next level as `_local` then `_children` (see the module docstring); returns the
    next level's tree, or this level's with its light added when `children` is False.
    """
    k, n = tr.alive.shape
    big = k * n
    flat = lambda x: x.reshape((big,) + x.shape[2:])  # noqa: E731
    of, df, wf, af = flat(tr.o), flat(tr.d), flat(tr.w), flat(tr.alive)
    hf = jax.tree.map(flat, tr.hits)
    c = min(big, max(256, -(-n // config.level_chunk)))
    spots = -(-big // c) * c
    n_live = jnp.sum(af, dtype=jnp.int32)
    rank = jnp.cumsum(af, dtype=jnp.int32) - 1
    order = (
        jnp.zeros((spots,), jnp.int32).at[jnp.where(af, rank, spots)].set(jnp.arange(big, dtype=jnp.int32), mode="drop")
    )
    m = _next_streams(effects, config, k) if children else 0
    nxt_hits = jax.tree.map(lambda x: jnp.zeros((m * n,) + x.shape[1:], x.dtype), hf)
    nxt_hits = mask_hits(nxt_hits, jnp.zeros((m * n,), bool))
    zero, dt = jnp.int32(0), tr.w.dtype
    acc0 = (
        jnp.zeros((big, 3), dt),  # each slot's light
        jnp.zeros((big,), jnp.int32),  # each slot's status bits (shadow rays, dropped branches)
        jnp.zeros((m * n, 3), dt),  # the next level: origins, directions, weights, alive, hits, status
        jnp.zeros((m * n, 3), dt),
        jnp.zeros((m * n, 3), dt),
        jnp.zeros((m * n,), bool),
        nxt_hits,
        (zero, zero, zero, zero, jnp.zeros((), dt)),  # shadow rays, reflections, refractions, dropped, their weight
        jnp.zeros((2,), jnp.float32),
    )

    def chunk(i, acc):
        light, bits, no, nd_, nw, na, nh, (ns, nrl, nrr, ndr, wdr), work = acc
        at = i * c
        sel = jax.lax.dynamic_slice_in_dim(order, at, c)
        valid = at + jnp.arange(c) < n_live
        put = jnp.where(valid, sel, big)  # out of range for the unused places: dropped
        o, d, w = of[sel], df[sel], wf[sel]
        h = mask_hits(jax.tree.map(lambda x: x[sel], hf), valid)
        contrib, sbits, _, ns_c, work_c, s = _level_terms(dev, effects, config, o, d, w, valid, h)
        light = light.at[put].set(contrib, mode="drop")
        bits = bits.at[put].set(sbits, mode="drop")
        ns, work = ns + ns_c, work + work_c
        if children:
            co_l, cd_l, cw_l, ca_l, kinds, nd_c, wd_c, drop_bits = _child_rays(dev, effects, config, k, s, d, w, valid)
            bits = bits.at[put].set(sbits | drop_bits, mode="drop")
            co, cd, ca = jnp.concatenate(co_l), jnp.concatenate(cd_l), jnp.concatenate(ca_l)
            ch = closest_hit(dev.geom, co, cd, None, ca, config=config.trace)
            # Child j of slot f sits at f + j * big in the next level (the streams order of `_children`).
            where_to = jnp.concatenate([jnp.where(valid, sel + j * big, m * n) for j in range(len(co_l))])
            no = no.at[where_to].set(co, mode="drop")
            nd_ = nd_.at[where_to].set(cd, mode="drop")
            nw = nw.at[where_to].set(jnp.concatenate(cw_l), mode="drop")
            na = na.at[where_to].set(ca, mode="drop")
            nh = jax.tree.map(lambda a, b: a.at[where_to].set(b, mode="drop"), nh, ch)
            nrl, nrr = _count_kinds(nrl, nrr, kinds, ca_l)
            ndr, wdr = ndr + nd_c, wdr + wd_c
            work = work + jnp.asarray([0.0, co.shape[0]], jnp.float32)
        return light, bits, no, nd_, nw, na, nh, (ns, nrl, nrr, ndr, wdr), work

    acc = jax.lax.fori_loop(0, (n_live + c - 1) // c, chunk, acc0)
    light, bits, no, nd_, nw, na, nh, (ns, nrl, nrr, ndr, wdr), work = acc
    status = tr.status | status_or(bits.reshape(k, n), axis=0)
    tr = tr._replace(rgb=tr.rgb + _stream_sum(light.reshape(k, n, 3)), n_shadow=tr.n_shadow + ns, work=tr.work + work)
    if not children:
        return tr._replace(status=status)
    return tr._replace(
        o=no.reshape(m, n, 3),
        d=nd_.reshape(m, n, 3),
        w=nw.reshape(m, n, 3),
        alive=na.reshape(m, n),
        hits=jax.tree.map(lambda x: x.reshape((m, n) + x.shape[1:]), nh),
        status=status | status_or(nh.status.reshape(m, n), axis=0),
        n_refl=tr.n_refl + nrl,
        n_refr=tr.n_refr + nrr,
        n_dropped=tr.n_dropped + ndr,
        w_dropped=tr.w_dropped + wdr,
    )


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
        tri=primary.tri,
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
        if config.level_chunk == 0:  # whole levels: the reference the chunked levels are tested against
            tr, s, _, flat = _local(dev, effects, config, tr)
            return _children(dev, effects, config, tr, s, flat)[0]
        return _level_chunked(dev, effects, config, tr, children=True)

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
        if config.level_chunk == 0:
            tr = _local(dev, effects, config, tr)[0]
        else:
            tr = _level_chunked(dev, effects, config, tr, children=False)
    rgb = tr.rgb  # no clamp: every term is non-negative, and the tests check that on the unclamped sums
    counts = RayCounts(
        jnp.int32(n), tr.n_shadow, tr.n_refl, tr.n_refr, tr.n_dropped, tr.w_dropped, tr.work[0], tr.work[1]
    )
    return ShadeResult(rgb, feat, counts, tr.status)
