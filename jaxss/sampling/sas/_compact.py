"""SAS stage 3, compaction: flagged quadrants, in tile order, into blocks of 16 quadrants within one screen tile."""

from __future__ import annotations

import functools
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Int

from jaxss.render import Prepared
from jaxss.sampling.sas._config import QUADS_PER_BLOCK, QUADS_PER_TILE
from jaxss.trace import image_blocks


class Compacted(NamedTuple):
    """Flagged quadrants packed into tile blocks (fixed shapes: Kmax = every quadrant's worth of blocks)."""

    block_quads: Int[Array, "Kmax 16"]  # global quadrant ids (pixel * 4 + q), -1 for empty slots
    block_tile: Int[Array, " Kmax"]  # the screen tile of each block
    n_blocks: Int[Array, ""]  # blocks in use (the first n_blocks rows)
    n_flagged: Int[Array, ""]  # flagged quadrants
    pair_prefix: Int[Array, " Kmax"]  # inclusive prefix sum of the blocks' work items (pair-capacity planning)


@functools.lru_cache(maxsize=16)
def _tile_order(width: int, height: int):
    """Global quadrant ids in tile-major order [NT * 256] (-1 for pixels outside the image), on the device."""
    _, _, pix = image_blocks(width, height, np.array([[0.5, 0.5]]))  # [NT, 64] in tile order
    q = pix[:, :, None] * 4 + np.arange(4)[None, None, :]
    return jnp.asarray(np.where(pix[:, :, None] >= 0, q, -1).reshape(-1).astype(np.int32))


@partial(jax.jit, static_argnames=("n_tiles",))
def _compact(flags, order, tile_start, *, n_tiles):
    flat = flags.reshape(-1)
    f = jnp.where(order >= 0, flat[jnp.maximum(order, 0)], False).reshape(n_tiles, QUADS_PER_TILE)
    fi = f.astype(jnp.int32)
    per_tile = jnp.sum(fi, axis=1, dtype=jnp.int32)
    blocks_per_tile = (per_tile + QUADS_PER_BLOCK - 1) // QUADS_PER_BLOCK
    block_start = jnp.cumsum(blocks_per_tile, dtype=jnp.int32) - blocks_per_tile
    rank = jnp.cumsum(fi, axis=1, dtype=jnp.int32) - 1
    k_max = n_tiles * (QUADS_PER_TILE // QUADS_PER_BLOCK)
    dest = block_start[:, None] + rank // QUADS_PER_BLOCK
    slot = rank % QUADS_PER_BLOCK
    flat_dest = jnp.where(f, dest * QUADS_PER_BLOCK + slot, k_max * QUADS_PER_BLOCK).reshape(-1)
    block_quads = (jnp.full((k_max * QUADS_PER_BLOCK,), -1, jnp.int32).at[flat_dest].set(order, mode="drop")).reshape(
        k_max, QUADS_PER_BLOCK
    )
    tiles = jnp.broadcast_to(jnp.arange(n_tiles, dtype=jnp.int32)[:, None], f.shape)
    block_tile = (
        jnp.zeros((k_max,), jnp.int32).at[jnp.where(f, dest, k_max).reshape(-1)].set(tiles.reshape(-1), mode="drop")
    )
    n_blocks = jnp.sum(blocks_per_tile, dtype=jnp.int32)
    valid = jnp.arange(k_max) < n_blocks
    items = jnp.where(valid, tile_start[block_tile + 1] - tile_start[block_tile], 0)
    return Compacted(
        block_quads, block_tile, n_blocks, jnp.sum(fi, dtype=jnp.int32), jnp.cumsum(items, dtype=jnp.int32)
    )


def compact(prep: Prepared, flags: Bool[Array, "H W 4"]) -> Compacted:
    """SAS stage 3: the flagged quadrants, in screen-tile order, packed into blocks of 16 within one tile.

    Args:
        prep: the prepared scene.
        flags: [H, W, 4] the flagged quadrants.

    Returns:
        The `Compacted` blocks (device arrays); every flagged quadrant is in exactly one block.
    """
    order = _tile_order(prep.width, prep.height)
    nt = prep.tile_stats.n_tiles
    return _compact(flags, order, prep.tiles.tile_start, n_tiles=nt)
