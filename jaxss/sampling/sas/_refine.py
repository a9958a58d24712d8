"""SAS stage 4, refinement: four rays per flagged quadrant, traced on the camera-tile path in one looped program."""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxss.render import Prepared, active, first, local, shade_camera_blocks
from jaxss.sampling._patterns import hash_uniform_device
from jaxss.sampling.sas._compact import Compacted
from jaxss.sampling.sas._config import QUADS_PER_BLOCK, QUADS_PER_TILE, SASConfig
from jaxss.trace import RAYS_PER_BLOCK, status_or


class Refined(NamedTuple):
    """What `refine` traced: the compacted quadrant ids and their mean colours, as one block list for `blend`."""

    blocks: list  # [(quads [Nq / 16, 16] int32, rgb [Nq / 16, 16, 3])]; -1 entries were not refined
    rays: jax.Array  # [5] rays traced: primary, shadow, reflection, refraction; and secondary rays dropped
    status: int  # OR of `jaxss.trace.Status` bits over the rays of the flagged quadrants
    iterations: int  # loop iterations (chunks of `SASConfig.refine_blocks` blocks) the program ran
    lanes: int  # camera-ray lanes computed: iterations x blocks per chunk x 64 (padding included)
    dropped_weight: float = 0.0  # throughput of the ray tree's dropped branches, summed over the rays
    work: tuple = (0, 0)  # shadow-bundle ray-triangle tests, BVH query slots computed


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
    pixel = qid // 4
    q = qid % 4
    px = (pixel % width).astype(jnp.float32)
    py = (pixel // width).astype(jnp.float32)
    k = jnp.arange(4)
    ci = 2 * (q % 2)[..., None] + k % 2
    cj = 2 * (q // 2)[..., None] + k // 2
    if jitter:
        idx = 4 * cj + ci
        u = hash_uniform_device(seed, pixel[..., None], idx, 0)
        v = hash_uniform_device(seed, pixel[..., None], idx, 1)
    else:
        u = v = jnp.float32(0.5)
    ox = (ci.astype(jnp.float32) + u) / 4.0
    oy = (cj.astype(jnp.float32) + v) / 4.0
    return jnp.stack([px[..., None] + ox, py[..., None] + oy], axis=-1)


# The seed is traced: one program per jitter setting serves every seed; the number of flagged quadrants is
# traced too (the loop's trip count), so one program serves every threshold and flag pattern.
@partial(jax.jit, static_argnames=("effects", "chunk_blocks", "config", "width", "jitter"))
def _refine(dev, tiles, frame, comp: Compacted, seed, *, effects, chunk_blocks, config, width, jitter):
    kc = chunk_blocks
    per = kc * QUADS_PER_BLOCK  # quadrants per iteration
    nq = comp.quads.shape[0]
    pad = (-nq) % per
    quads_all = jnp.concatenate([comp.quads, jnp.full((pad,), -1, jnp.int32)])
    tile_all = jnp.concatenate([comp.quad_tile, jnp.full((pad,), -1, jnp.int32)])
    n_iter = (comp.n_flagged + per - 1) // per

    def blocks(dev, tiles, frame, seed, q, t):
        """The quadrants `q` (in tiles `t`; -1: none) of whole blocks of 16: four rays each, shaded."""
        n = q.shape[0]
        j = jnp.arange(n, dtype=jnp.int32)
        ok = q >= 0
        xy = quadrant_ray_positions(jnp.maximum(q, 0), width, jitter, seed).reshape(-1, RAYS_PER_BLOCK, 2)
        # Work groups: each run of one tile within a block of 16 quadrants pairs the block with that tile's items.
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
        return res.rgb.reshape(n, 4, 3).mean(axis=1), rays, status, c.dropped_weight, work

    def body(i, carry):
        rgb_all, rays, status, w_drop, work = carry
        q = jax.lax.dynamic_slice_in_dim(quads_all, i * per, per)
        t = jax.lax.dynamic_slice_in_dim(tile_all, i * per, per)
        rgb, r, st, wd, wk = blocks(dev, tiles, frame, seed, q, t)
        rgb_all = jax.lax.dynamic_update_slice_in_dim(rgb_all, rgb.astype(rgb_all.dtype), i * per, axis=0)
        rays = rays + jnp.stack(r)
        return rgb_all, rays, status | status_or(st), w_drop + wd, work + jnp.stack(wk)

    zw = jnp.zeros((), dev.ambient.dtype)
    zwork = jnp.zeros((2,), jnp.float32)
    init = (jnp.zeros((nq + pad, 3), dev.ambient.dtype), jnp.zeros((5,), jnp.int32), jnp.int32(0), zw, zwork)
    rgb_all, rays, status, w_drop, work = jax.lax.fori_loop(0, n_iter, body, init)
    quads = comp.quads.reshape(-1, QUADS_PER_BLOCK)
    return quads, rgb_all[:nq].reshape(quads.shape + (3,)), rays, status, n_iter, w_drop, work


def refine_chunk(prep: Prepared, config: SASConfig) -> int:
    """Blocks of 16 quadrants per refinement iteration: `config.refine_blocks`, at most the image's worth of `prep`."""
    return max(1, min(int(config.refine_blocks), -(-prep.tile_stats.n_tiles * QUADS_PER_TILE // QUADS_PER_BLOCK)))


def refine(prep: Prepared, comp: Compacted, config: SASConfig = SASConfig()) -> Refined:
    """SAS stage 4: trace four rays in every flagged quadrant, in one program.

    The flagged quadrants are traced `refine_chunk` blocks of 64 rays at a time in a loop whose trip count is
    traced: one compiled program serves every flag count, none is dropped, and only the last chunk is padded.
    Over a device mesh (`prep.mesh`) the flagged blocks are split into equal shares, and each device runs that
    program on its share (the blend takes the shares' blocks in order).

    Args:
        prep: the prepared scene.
        comp: the compacted flags.
        config: static SAS settings (jitter, seed, blocks per iteration, shading).

    Returns:
        `Refined`: the quadrant ids and mean colours, the rays traced, the status bits and the work done.
    """
    kc = refine_chunk(prep, config)
    seed = jnp.uint32(config.seed & 0xFFFFFFFF)
    kw = dict(effects=prep.effects, chunk_blocks=kc, config=config.shade, width=prep.width, jitter=config.jitter)
    mesh = active(prep.mesh)
    if mesh is None:
        parts = [_refine(prep.dev, prep.tiles, prep.frame, comp, seed, **kw)]
    else:  # each device refines an equal share of the flagged blocks, with the one-device program
        shares = _split(comp, n=mesh.size)
        parts = [
            _refine(*local((prep.dev, prep.tiles, prep.frame, share, seed), i, mesh), **kw)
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
    return Refined(blocks, rays, status, n_iter, n_iter * kc * RAYS_PER_BLOCK, w_drop, work)


@partial(jax.jit, static_argnames=("n",))
def _split(comp: Compacted, n: int) -> list[Compacted]:
    """`comp` in `n` shares of equal whole blocks of 16 (the last ones may hold fewer or none), in order."""
    nq = comp.quads.shape[0]
    cap = -(-nq // (QUADS_PER_BLOCK * n)) * QUADS_PER_BLOCK  # quadrants a share can hold: all flagged / n
    share = -(-comp.n_blocks // n) * QUADS_PER_BLOCK  # quadrants per share (whole blocks of 16)
    pad = jnp.full((n * cap - nq,), -1, jnp.int32)
    quads, tiles = jnp.concatenate([comp.quads, pad]), jnp.concatenate([comp.quad_tile, pad])
    out = []
    for i in range(n):
        m = jnp.clip(comp.n_flagged - i * share, 0, share)
        keep = jnp.arange(cap) < m
        q = jnp.where(keep, jax.lax.dynamic_slice_in_dim(quads, i * share, cap), -1)
        t = jnp.where(keep, jax.lax.dynamic_slice_in_dim(tiles, i * share, cap), -1)
        out.append(Compacted(q, t, (m + QUADS_PER_BLOCK - 1) // QUADS_PER_BLOCK, m))
    return out
