"""SAS stage 4, refinement: four rays per flagged quadrant (and sub-cell, at level 2), on the camera-tile path."""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxss.render import Features, Prepared, active, first, local, shade_camera_blocks, texture_tables
from jaxss.sampling.sas._compact import Compacted, pad_compacted, split_compacted
from jaxss.sampling.sas._config import QUADS_PER_BLOCK, QUADS_PER_TILE, TESTS, SASConfig
from jaxss.sampling.sas._coverage import (
    beam_lights,
    cell_coverage,
    coverage_enabled,
    quadrant_beam_lanes,
    quadrant_coverage_lanes,
    scene_lights,
)
from jaxss.sampling.sas._levels import (
    append_cells,
    cell_positions,
    compact_subcells,
    quadrant_means,
    subcell_counts,
    subcell_ray_positions,
)
from jaxss.sampling.sas._quadrants import subcell_flags
from jaxss.trace import RAYS_PER_BLOCK, CoverageTable, coverage_table, status_or


class Refined(NamedTuple):
    """What `refine` traced: the compacted quadrant ids and their mean colours, as one block list for `blend`."""

    blocks: list  # [(quads [Nq / 16, 16] int32, rgb [Nq / 16, 16, 3])]; -1 entries were not refined
    rays: jax.Array  # [5] rays traced: primary, shadow, reflection, refraction; and secondary rays dropped
    status: int  # OR of `jaxss.trace.Status` bits over the rays of the flagged quadrants
    iterations: int  # loop iterations (chunks of `SASConfig.refine_blocks` blocks) the program ran
    lanes: int  # camera-ray lanes computed: iterations x blocks per chunk x 64 (padding included)
    dropped_weight: float = 0.0  # throughput of the ray tree's dropped branches, summed over the rays
    work: tuple = (0, 0)  # shadow-bundle ray-triangle tests, BVH query slots computed
    subcells: jax.Array | None = None  # level 2: [H, W, 4] flagged sub-cells of each quadrant (0..4); None at level 1
    coverage_lanes: int = 0  # level 2 with a camera coverage test: the cell lanes whose squares were tested
    beam_lanes: int = 0  # level 2 with a thin-shadow test: the cell lanes' beams, over the shadow-casting lights


def quadrant_ray_positions(qid, width: int, jitter: bool, seed):
    """The image-plane positions of the four refinement rays of quadrants.

    Ray k of quadrant (sx, sy) sits in cell (i, j) = (2 (sx > 0) + k % 2, 2 (sy > 0) + k // 2) of the pixel's
    4 x 4 grid: at the cell centre, or jittered in the cell with the key (seed, pixel, 4 j + i), the same
    key as sample 4 j + i of the 16-spp jittered sampler.

    Args:
        qid: [...] global quadrant ids pixel * 4 + q (>= 0).
        width: the image width (static).
        jitter: jitter inside the cells (static).
        seed: the jitter seed (an int, or a traced uint32 scalar).

    Returns:
        [..., 4, 2] positions in pixels, float32.
    """
    q = qid % 4
    k = jnp.arange(4)
    ci = 2 * (q % 2)[..., None] + k % 2
    cj = 2 * (q // 2)[..., None] + k // 2
    return cell_positions((qid // 4)[..., None], ci, cj, 4, width, jitter, seed)


# The seed is traced: one program per jitter setting serves every seed; the number of flagged items is traced
# too (the loop's trip count), so one program serves every threshold and flag pattern. An item is a quadrant
# (level 1: ids pixel * 4 + q) or a sub-cell (level 2: ids slot * 4 + k, slot indexing `parent`, the level-1
# list of quadrant ids). `output` says what the loop keeps per item: "mean" its rays' mean colour; "records"
# each ray's colour and features (the sample cache's level-2 tests); "subflags" (level 1 of two) each ray's
# colour, the level-2 tests' flag of its cell (`tests`: tau, normal_cos, enabled, footprint, and optionally the
# thin-shadow tests' gate, `cell_coverage`'s) and the flagged
# cells appended to a level-2 list, chunk by chunk; "cells" (level 2) each item's mean written over its cell
# in `base` (the level-1 samples [P, 4, 3]). So the cost of both levels follows the flagged items, not the
# image. Outputs keep the padded length P (a whole number of chunks).
@partial(
    jax.jit, static_argnames=("effects", "chunk_blocks", "config", "width", "jitter", "level", "output", "measure")
)
def _refine(
    dev,
    tiles,
    frame,
    comp: Compacted,
    seed,
    parent=None,
    tests=None,
    base=None,
    *,
    effects,
    chunk_blocks,
    config,
    width,
    jitter,
    level=1,
    output="mean",
    measure="max_channel",
):
    kc = chunk_blocks
    per = kc * QUADS_PER_BLOCK  # items per iteration
    nq = comp.quads.shape[0]
    pad = (-nq) % per
    quads_all, tile_all = comp.quads, comp.quad_tile
    if pad:
        quads_all = jnp.concatenate([quads_all, jnp.full((pad,), -1, jnp.int32)])
        tile_all = jnp.concatenate([tile_all, jnp.full((pad,), -1, jnp.int32)])
    n_iter = (comp.n_flagged + per - 1) // per

    def positions(q):
        if level == 1:
            return quadrant_ray_positions(q, width, jitter, seed)
        return subcell_ray_positions(parent[q // 4], q % 4, width, jitter, seed)

    # Level 1 of two levels: the cells' coverage bits too, where a coverage test is enabled (tests[2]; the
    # records of the sample cache enable every test). Both outputs take the same branches, so the shading before
    # them is the same program and the cache's records are the real run's bit for bit.
    two = output in ("records", "subflags")
    covering = coverage_enabled(tests[2]) if two else None
    if two:
        n_rows = tiles.planes.shape[0]
        none_table = CoverageTable(jnp.zeros((n_rows, 8), tiles.planes.dtype), jnp.zeros((n_rows,), jnp.int32))
        make = lambda: coverage_table(dev.geom, dev.tri_adj, tiles, frame, scene_lights(dev))  # noqa: E731
        table = jax.lax.cond(covering, make, lambda: none_table)

    def blocks(dev, tiles, frame, q, t):
        """The items `q` (in tiles `t`; -1: none) of whole blocks of 16: four rays each, shaded."""
        n = q.shape[0]
        j = jnp.arange(n, dtype=jnp.int32)
        ok = q >= 0
        xy = positions(jnp.maximum(q, 0)).reshape(-1, RAYS_PER_BLOCK, 2)
        # Work groups: each run of one tile within a block of 16 items pairs the block with that tile's items.
        prev = jnp.concatenate([jnp.full((1,), -2, jnp.int32), t[:-1]])
        start = ok & ((t != prev) | (j % QUADS_PER_BLOCK == 0))
        slot = jnp.where(start, jnp.cumsum(start, dtype=jnp.int32) - 1, n)
        g_tile = jnp.full((n,), -1, jnp.int32).at[slot].set(t, mode="drop")
        g_block = jnp.full((n,), xy.shape[0] - 1, jnp.int32).at[slot].set(j // QUADS_PER_BLOCK, mode="drop")
        # Empty slots (the last chunk's tail) are computed (fixed shapes) but not shaded further.
        keep = jnp.repeat(ok, 4).reshape(-1, RAYS_PER_BLOCK)
        ray_tile = jnp.repeat(t, 4).reshape(-1, RAYS_PER_BLOCK)
        groups = (g_tile, g_block, ray_tile)
        res = shade_camera_blocks(dev, tiles, frame, xy, None, keep, effects, config, groups=groups)
        c = res.counts
        rays = (4 * jnp.sum(ok, dtype=jnp.int32), c.shadow, c.reflection, c.refraction, c.dropped)
        work = (c.shadow_tests, c.bvh_slots)
        status = jnp.where(jnp.repeat(ok, 4), res.status, 0)
        if output in ("mean", "cells"):
            out = res.rgb.reshape(n, 4, 3).mean(axis=1)
        else:
            out = jax.tree.map(lambda x: x.reshape((n, 4) + x.shape[1:]), (res.rgb, res.features))
            f = res.features

            def cover():  # each cell's square against its level-1 ray (the cell centre, never jittered)
                centres = quadrant_ray_positions(jnp.maximum(q, 0), width, False, seed).reshape(xy.shape)
                obj, tri, mask = (x.reshape(keep.shape) for x in (f.obj, f.tri, f.shadow_mask))
                args = (dev, tiles, frame, table, centres, obj, tri, mask, keep, groups, tests[2])
                gate = tests[4] if len(tests) > 4 else None
                return cell_coverage(*args, gate=gate, quads=q).reshape(n, 4)

            cov = jax.lax.cond(covering, cover, lambda: jnp.zeros((n, 4), jnp.int32))
            if output == "records":
                out = out + (cov,)
            else:
                textures = texture_tables(dev) if effects.textures else None
                flags2 = subcell_flags(*out, textures, *tests[:4], cov, measure=measure)[0] & ok[:, None]
                out = (out[0], flags2)
        return out, rays, status, c.dropped_weight, work

    def body(i, carry):
        out_all, rays, status, w_drop, work = carry
        q = jax.lax.dynamic_slice_in_dim(quads_all, i * per, per)
        t = jax.lax.dynamic_slice_in_dim(tile_all, i * per, per)
        out, r, st, wd, wk = blocks(dev, tiles, frame, q, t)
        if output == "cells":  # each item's mean over its cell of the level-1 samples
            out_all = out_all.at[jnp.where(q >= 0, q, out_all.shape[0])].set(out.astype(out_all.dtype), mode="drop")
        elif output == "subflags":
            out_all = append_cells(out_all, out, q, t, i * per)
        else:
            out_all = jax.tree.map(
                lambda a, b: jax.lax.dynamic_update_slice_in_dim(a, b.astype(a.dtype), i * per, axis=0), out_all, out
            )
        rays = rays + jnp.stack(r)
        return out_all, rays, status | status_or(st), w_drop + wd, work + jnp.stack(wk)

    zw = jnp.zeros((), dev.ambient.dtype)
    zwork = jnp.zeros((2,), jnp.float32)
    out0 = base.reshape(-1, 3) if output == "cells" else _zeros(nq + pad, dev.ambient.dtype, output)
    init = (out0, jnp.zeros((5,), jnp.int32), jnp.int32(0), zw, zwork)
    out_all, rays, status, w_drop, work = jax.lax.fori_loop(0, n_iter, body, init)
    quads = quads_all.reshape(-1, QUADS_PER_BLOCK)
    if output == "mean":
        out_all = out_all.reshape(quads.shape + (3,))
    elif output == "subflags":
        rgb4, flags2, items, item_tile, n2 = out_all
        out_all = (rgb4, flags2, Compacted(items, item_tile, (n2 + QUADS_PER_BLOCK - 1) // QUADS_PER_BLOCK, n2))
    return quads, out_all, rays, status, n_iter, w_drop, work


def _zeros(n: int, dt, output: str):
    """The loop's output buffers for `n` items: mean colours [n, 3], or per-ray colours and `Features` or flags."""
    if output == "mean":
        return jnp.zeros((n, 3), dt)
    if output == "subflags":  # samples, cell flags by slot; the level-2 list (item ids, tiles, count)
        none = jnp.full((4 * n,), -1, jnp.int32)
        return jnp.zeros((n, 4, 3), dt), jnp.zeros((n, 4), bool), none, none, jnp.int32(0)
    i = jnp.zeros((n, 4), jnp.int32)
    feat = Features(i, i, i, i, jnp.zeros((n, 4), bool), jnp.zeros((n, 4, 3), dt), jnp.zeros((n, 4, 2), dt), i, i)
    return jnp.zeros((n, 4, 3), dt), feat, i  # colours, records, the cells' coverage bits


def refine_chunk(prep: Prepared, config: SASConfig) -> int:
    """Blocks of 16 quadrants per refinement iteration: `config.refine_blocks`, at most the image's worth of `prep`."""
    return max(1, min(int(config.refine_blocks), -(-prep.tile_stats.n_tiles * QUADS_PER_TILE // QUADS_PER_BLOCK)))


def refine(
    prep: Prepared, comp: Compacted, config: SASConfig = SASConfig(), thresholds=None, sub_override=None, gate=None
) -> Refined:
    """SAS stage 4: trace four rays in every flagged quadrant (and, at level 2, in every flagged sub-cell).

    The flagged quadrants are traced `refine_chunk` blocks of 64 rays at a time in a loop whose trip count is
    traced: one compiled program serves every flag count, none is dropped, and only the last chunk is padded.
    With ``config.levels == 2`` the four samples of each quadrant are then compared (`subcell_flags`, with
    `thresholds`), and the flagged sub-cells go through the same loop on the pixel's 8 x 8 grid
    (`jaxss.sampling.sas._levels`). Over a device mesh (`prep.mesh`) the flagged blocks are split into equal
    shares, and each device runs both levels on its share (the blend takes the shares' blocks in order).

    Args:
        prep: the prepared scene.
        comp: the compacted flags.
        config: static SAS settings (levels, jitter, seed, blocks per iteration, shading).
        thresholds: (tau, normal_cos, enabled [len(TESTS)], footprint) of the level-2 tests; needed when
            ``config.levels == 2``.
        sub_override: level 2: True refines every sub-cell of the flagged quadrants, False none (tests and
            benchmarks); None: the tests decide.
        gate: level 2: (level-1 coverage bits [H, W, 4], pass 1's `tri` and `shadow_mask` [H, W]), which spares
            the thin-shadow tests the cells whose answer their quadrant's already gives (`cell_coverage`); None:
            every cell is tested.

    Returns:
        `Refined`: the quadrant ids and mean colours, the rays traced, the status bits and the work done.

    Raises:
        ValueError: level 2 without `thresholds`.
    """
    if config.levels == 2 and thresholds is None:
        raise ValueError(
            "thresholds: level 2 compares the level-1 samples and needs (tau, normal_cos, enabled, footprint)"
        )
    kc = refine_chunk(prep, config)
    seed = jnp.uint32(config.seed & 0xFFFFFFFF)
    kw = dict(effects=prep.effects, chunk_blocks=kc, config=config.shade, width=prep.width, jitter=config.jitter)
    mesh = active(prep.mesh)
    if config.levels == 2:
        tau, ncos, enabled, footprint = thresholds
        tests = (jnp.float32(tau), jnp.float32(ncos), jnp.asarray(enabled), jnp.float32(footprint))
        tests = tests + _gate(gate)
    else:
        tests = None

    def run(dev, tiles, frame, comp, seed, tests):
        if tests is None:
            return _refine(dev, tiles, frame, comp, seed, **kw)
        return _two_levels(dev, tiles, frame, comp, seed, tests, kw, config.measure, sub_override)

    if mesh is None:
        parts = [run(prep.dev, prep.tiles, prep.frame, comp, seed, tests)]
    else:  # each device refines an equal share of the flagged blocks, with the one-device program
        shares = split_compacted(comp, n=mesh.size)
        parts = [
            run(*local((prep.dev, prep.tiles, prep.frame, share, seed, tests), i, mesh))
            for i, share in enumerate(shares)
        ]
        parts = [first(p, mesh) for p in parts]
    blocks = [(quads, rgb) for quads, rgb, *_ in parts]
    rays, status = parts[0][2], 0
    for p in parts:
        rays = rays if p is parts[0] else rays + p[2]
        status |= int(p[3])
    n_iter = sum(int(p[4]) for p in parts)
    w_drop = float(sum(float(p[5]) for p in parts))
    work = tuple(int(round(sum(float(p[6][k]) for p in parts))) for k in range(2))
    sub, cover, beams = None, 0, 0
    if config.levels == 2:
        n = 4 * prep.width * prep.height
        sub = sum(subcell_counts(q.reshape(-1), p[7], n=n) for (q, _), p in zip(blocks, parts, strict=True))
        sub = sub.reshape(prep.height, prep.width, 4)
        lanes1 = sum(int(p[8]) for p in parts) * kc * RAYS_PER_BLOCK  # every level-1 lane's cell is tested
        cover = lanes1 if quadrant_coverage_lanes(prep, enabled) else 0
        beams = lanes1 * beam_lights(prep.dev) if quadrant_beam_lanes(prep, enabled) else 0
    return Refined(blocks, rays, status, n_iter, n_iter * kc * RAYS_PER_BLOCK, w_drop, work, sub, cover, beams)


def _two_levels(dev, tiles, frame, comp, seed, tests, kw, measure, override=None):
    """Both levels on one device: level 1 keeping each ray's record, the sub-cell tests, level 2, the combine.

    Returns `_refine`'s tuple (quads, quadrant colours, rays, status, iterations, dropped weight, work) over
    both levels, and the sub-cell flags [Nq, 4].
    """
    quads, (rgb4, flags2, comp2), rays, status, n1, wd, work = _refine(
        dev, tiles, frame, comp, seed, None, tests, output="subflags", measure=measure, **kw
    )
    slots = quads.reshape(-1)  # the level-1 list, padded to whole chunks
    if override is not None:  # every or no cell of the refined quadrants, listed as the loop would have
        flags2 = jnp.full(flags2.shape, bool(override)) & (slots >= 0)[:, None]
        comp2 = compact_subcells(flags2, pad_compacted(comp, slots))
    _, cells, rays2, status2, n2, wd2, work2 = _refine(
        dev, tiles, frame, comp2, seed, slots, None, rgb4, level=2, output="cells", **kw
    )
    rgb = quadrant_means(cells)
    return quads, rgb, rays + rays2, status | status2, n1 + n2, wd + wd2, work + work2, flags2, n1


def _first_device(prep: Prepared, comp: Compacted, config: SASConfig):
    """(dev, tiles, frame, comp, seed) on the first device of `prep`'s mesh (or as they are), and `_refine`'s kw."""
    seed = jnp.uint32(config.seed & 0xFFFFFFFF)
    kw = dict(
        effects=prep.effects,
        chunk_blocks=refine_chunk(prep, config),
        config=config.shade,
        width=prep.width,
        jitter=config.jitter,
    )
    args = (prep.dev, prep.tiles, prep.frame, comp, seed)
    mesh = active(prep.mesh)
    return (args if mesh is None else local(args, 0, mesh)), kw


def _level1(prep: Prepared, comp: Compacted, config: SASConfig, gate=None):
    """The level-1 rays of `comp`'s quadrants with each ray's record, on one device (see `level1_samples`)."""
    args, kw = _first_device(prep, comp, config)
    every = (None, None, jnp.ones(len(TESTS), bool), None) + _gate(gate)  # the records keep every test's inputs
    mesh = active(prep.mesh)
    if mesh is not None:
        every = local(every, 0, mesh)
    quads, rec, _, status, *_ = _refine(*args, None, every, output="records", **kw)
    return quads, rec, status, args, kw


def level1_samples(prep: Prepared, comp: Compacted, config: SASConfig, gate=None):
    """The level-1 rays of `comp`'s quadrants, each with its record for the sub-cell tests, on one device.

    Args:
        prep: the prepared scene.
        comp: the quadrants.
        config: static SAS settings.
        gate: as for `refine` (the run's, so the cells' thin-shadow bits are the run's).

    Returns:
        (quads [K, 16], (colours [Nq, 4, 3], `Features` [Nq, 4], the cells' coverage bits [Nq, 4]) by slot of
        `quads`, the rays' status bits).
    """
    quads, rec, status, _, _ = _level1(prep, comp, config, gate)
    return first(quads, prep.mesh), first(rec, prep.mesh), int(status)


def all_samples(prep: Prepared, comp: Compacted, config: SASConfig, gate=None):
    """Every ray of both levels for the quadrants of `comp` (all of them, for the sample cache), on one device.

    Args:
        prep: the prepared scene.
        comp: the quadrants (every one, for `SampleCache`).
        config: static SAS settings.
        gate: as for `refine` (the run's, so the cells' thin-shadow bits are the run's).

    Returns:
        (quads [K, 16] (padded with -1 to whole chunks), (level-1 colours [P, 4, 3], their `Features`
        [P, 4], the cells' coverage bits [P, 4]), the mean colour of each sub-cell's four level-2 rays
        [P, 4, 3], the OR of the rays' status bits), by slot of `quads`.
    """
    quads, rec, status, args, kw = _level1(prep, comp, config, gate)
    rgb4 = rec[0]
    slots = quads.reshape(-1)
    comp2 = compact_subcells((slots >= 0)[:, None] & jnp.ones((1, 4), bool), pad_compacted(args[3], slots))
    _, cells, _, status2, *_ = _refine(*args[:3], comp2, args[4], slots, None, rgb4, level=2, output="cells", **kw)
    return (
        first(quads, prep.mesh),
        first(rec, prep.mesh),
        first(cells.reshape(rgb4.shape), prep.mesh),
        int(status | status2),
    )


def _gate(gate) -> tuple:
    """The refinement's `tests` tail for a gate (level-1 bits, centre triangles, centre masks), flattened."""
    return () if gate is None else (tuple(jnp.asarray(g).reshape(-1) for g in gate),)
