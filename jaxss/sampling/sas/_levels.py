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
def combine(rgb4, comp2: Compacted, rgb2):
    """Quadrant colours after level 2: each cell its level-1 sample, or the mean of its four level-2 rays.

    Args:
        rgb4: [Nq, 4, 3] the level-1 samples, by slot.
        comp2: the level-2 items (``slot * 4 + k``; -1: none).
        rgb2: [4 Nq / 16, 16, 3] the mean colour of each item of `comp2`.

    Returns:
        [Nq / 16, 16, 3] the mean of each quadrant's four cells.
    """
    nq = rgb4.shape[0]
    items = comp2.quads
    cells = rgb4.reshape(nq * 4, 3).at[jnp.where(items >= 0, items, nq * 4)].set(rgb2.reshape(-1, 3), mode="drop")
    return cells.reshape(nq, 4, 3).mean(axis=1).reshape(-1, QUADS_PER_BLOCK, 3)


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
