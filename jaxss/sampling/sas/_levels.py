"""SAS level 2: the sub-cells of refined quadrants that fail the tests among their four samples.

A quadrant refined at level 1 has four samples, one per 1/4-pixel cell (its 2 x 2 grid). At level 2 those
samples are compared with each other by the enabled tests (`subcell_flags`); each cell that fails gets four
more rays on its own 2 x 2 grid, i.e. on the pixel's 8 x 8 grid, and its colour becomes their mean. A quadrant
is then the mean of its four cells, so a pixel whose every quadrant and cell is refined is the 64-spp grid, and
one with no cell refined is exactly level 1.

Items of level 2 are sub-cells, named by their slot in the level-1 list: ``slot * 4 + k`` (k = 2 j + i), so
they come in the level-1 list's screen-tile order and the refinement's camera-tile path serves them as it does
quadrants (`_refine` with ``level=2``).
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
from jaxtyping import Array, Int

from jaxss.sampling._patterns import hash_uniform_device
from jaxss.sampling.sas._compact import Compacted
from jaxss.sampling.sas._config import QUADS_PER_BLOCK


@jax.jit
def compact_subcells(flags2, comp: Compacted) -> Compacted:
    """The flagged sub-cells of the level-1 list `comp`, packed densely (items ``slot * 4 + k``).

    Args:
        flags2: [Nq, 4] bool, the sub-cells that failed, by slot of `comp`.
        comp: the level-1 `Compacted` quadrants.

    Returns:
        `Compacted` over 4 Nq item slots: the flagged items first, in the level-1 (screen-tile) order; -1 after.
    """
    nq = comp.quads.shape[0]
    flat = (flags2 & (comp.quads >= 0)[:, None]).reshape(-1)
    fi = flat.astype(jnp.int32)
    dest = jnp.where(flat, jnp.cumsum(fi, dtype=jnp.int32) - 1, 4 * nq)
    items = jnp.full((4 * nq,), -1, jnp.int32).at[dest].set(jnp.arange(4 * nq, dtype=jnp.int32), mode="drop")
    tile = jnp.full((4 * nq,), -1, jnp.int32).at[dest].set(jnp.repeat(comp.quad_tile, 4), mode="drop")
    n = jnp.sum(fi, dtype=jnp.int32)
    return Compacted(items, tile, (n + QUADS_PER_BLOCK - 1) // QUADS_PER_BLOCK, n)


@jax.jit
def quadrant_means(cells):
    """Quadrant colours after level 2: the mean of each quadrant's four cells.

    Args:
        cells: [4 P, 3] each cell's colour by item id ``slot * 4 + k``: its level-1 sample, or where it was
            refined the mean of its four level-2 rays.

    Returns:
        [P / 16, 16, 3] the blocks `blend` takes.
    """
    return cells.reshape(-1, 4, 3).mean(axis=1).reshape(-1, QUADS_PER_BLOCK, 3)


@partial(jax.jit, static_argnames=("n",))
def subcell_counts(quads, flags2, *, n: int):
    """Flagged sub-cells per quadrant [n] (n = 4 H W quadrants) from a level-1 list and its sub-cell flags.

    Args:
        quads: [Nq] quadrant ids (-1: none).
        flags2: [Nq, 4] bool.
        n: the image's quadrant count (static).

    Returns:
        [n] int32 counts, 0..4.
    """
    c = jnp.sum(flags2 & (quads >= 0)[:, None], axis=1, dtype=jnp.int32)
    return jnp.zeros((n,), jnp.int32).at[jnp.where(quads >= 0, quads, n)].add(c, mode="drop")


def subcell_ray_positions(qid, k, width: int, jitter: bool, seed):
    """The image-plane positions of the four level-2 rays of sub-cells: on the pixel's 8 x 8 grid.

    Sub-cell k (= 2 j + i) of quadrant (sx, sy) is cell (ci, cj) = (2 (sx > 0) + i, 2 (sy > 0) + j) of the
    pixel's 4 x 4 grid; its ray m sits in cell (2 ci + m % 2, 2 cj + m // 2) of the 8 x 8 grid, at the cell
    centre or jittered there with the key (seed, pixel, 8 row + column), the 64-spp jittered sampler's key.

    Args:
        qid: [...] global quadrant ids pixel * 4 + q (>= 0).
        k: [...] the sub-cell in the quadrant, 0..3.
        width: the image width (static).
        jitter: jitter inside the cells (static).
        seed: the jitter seed (an int, or a traced uint32 scalar).

    Returns:
        [..., 4, 2] positions in pixels, float32.
    """
    q = qid % 4
    m = jnp.arange(4)
    ci = 2 * (2 * (q % 2) + k % 2)[..., None] + m % 2
    cj = 2 * (2 * (q // 2) + k // 2)[..., None] + m // 2
    return cell_positions((qid // 4)[..., None], ci, cj, 8, width, jitter, seed)


def cell_positions(pixel, ci, cj, n: int, width: int, jitter: bool, seed):
    """Positions in pixels [..., 2] of cells (ci, cj) of each pixel's n x n grid: the cell centres, or jittered
    in the cells with the key (seed, pixel, n cj + ci) of the n^2-spp jittered sampler.

    Args:
        pixel: [..., 1] pixel numbers y W + x; ci, cj: [..., R] cell columns and rows.
        n: the grid's side (static); width: the image width (static); jitter: jitter (static).
        seed: the jitter seed (an int, or a traced uint32 scalar).
    """
    px = (pixel % width).astype(jnp.float32)
    py = (pixel // width).astype(jnp.float32)
    if jitter:
        idx = n * cj + ci
        u = hash_uniform_device(seed, pixel, idx, 0)
        v = hash_uniform_device(seed, pixel, idx, 1)
    else:
        u = v = jnp.float32(0.5)
    ox = (ci.astype(jnp.float32) + u) / n
    oy = (cj.astype(jnp.float32) + v) / n
    return jnp.stack([px + ox, py + oy], axis=-1)


def append_cells(acc, out, q, t, start: int | Int[Array, ""]):
    """One chunk of level 1 at two levels: its samples and cell flags stored by slot, its flagged cells appended.

    Args:
        acc: (samples [P, 4, 3], cell flags [P, 4], level-2 item ids [4 P], their tiles [4 P], items so far).
        out: the chunk's (samples [n, 4, 3], cell flags [n, 4]).
        q: [n] the chunk's quadrant ids (-1: none); t: [n] their tiles.
        start: the chunk's first slot (traced in the refinement loop).

    Returns:
        `acc` updated: the flagged cells ``slot * 4 + k`` follow the items so far in slot order (tile order).
    """
    rgb_all, flags_all, items, item_tile, n2 = acc
    rgb4, flags2 = out
    rgb_all = jax.lax.dynamic_update_slice_in_dim(rgb_all, rgb4.astype(rgb_all.dtype), start, axis=0)
    flags_all = jax.lax.dynamic_update_slice_in_dim(flags_all, flags2, start, axis=0)
    flat = flags2.reshape(-1)
    dest = jnp.where(flat, n2 + jnp.cumsum(flat, dtype=jnp.int32) - 1, items.shape[0])
    ids = (start + jnp.arange(q.shape[0], dtype=jnp.int32))[:, None] * 4 + jnp.arange(4, dtype=jnp.int32)
    items = items.at[dest].set(ids.reshape(-1), mode="drop")
    item_tile = item_tile.at[dest].set(jnp.repeat(t, 4), mode="drop")
    return rgb_all, flags_all, items, item_tile, n2 + jnp.sum(flat, dtype=jnp.int32)
