"""SAS stage 3, compaction: flagged quadrants, in screen-tile order, packed densely into blocks of 16 quadrants."""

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
    """Flagged quadrants packed densely in screen-tile order (fixed shapes: Nq = every quadrant slot of the tiles).

    Consecutive runs of 16 make the refinement's blocks of 64 rays; a block may straddle tiles (its rays are then
    paired with the items of each of its tiles), so only the last block of a frame is part-filled.
    """

    quads: Int[Array, " Nq"]  # global quadrant ids (pixel * 4 + q): the flagged ones first, in tile order; -1 after
    quad_tile: Int[Array, " Nq"]  # the screen tile of each, -1 after
    n_blocks: Int[Array, ""]  # blocks of 16 in use: ceil(n_flagged / 16)
    n_flagged: Int[Array, ""]  # flagged quadrants


@functools.lru_cache(maxsize=16)
def _tile_order(width: int, height: int):
    """Global quadrant ids in tile-major order [NT * 256] (-1 for pixels outside the image), on the device."""
    _, _, pix = image_blocks(width, height, np.array([[0.5, 0.5]]))  # [NT, 64] in tile order
    q = pix[:, :, None] * 4 + np.arange(4)[None, None, :]
    return jnp.asarray(np.where(pix[:, :, None] >= 0, q, -1).reshape(-1).astype(np.int32))


@jax.jit
def _compact(flags, order):
    flat = flags.reshape(-1)
    f = jnp.where(order >= 0, flat[jnp.maximum(order, 0)], False)
    fi = f.astype(jnp.int32)
    nq = order.shape[0]
    dest = jnp.where(f, jnp.cumsum(fi, dtype=jnp.int32) - 1, nq)
    quads = jnp.full((nq,), -1, jnp.int32).at[dest].set(order, mode="drop")
    tile = jnp.arange(nq, dtype=jnp.int32) // QUADS_PER_TILE
    quad_tile = jnp.full((nq,), -1, jnp.int32).at[dest].set(tile, mode="drop")
    n = jnp.sum(fi, dtype=jnp.int32)
    return Compacted(quads, quad_tile, (n + QUADS_PER_BLOCK - 1) // QUADS_PER_BLOCK, n)


def compact(prep: Prepared, flags: Bool[Array, "H W 4"]) -> Compacted:
    """SAS stage 3: the flagged quadrants, in screen-tile order, packed densely (blocks of 16 may straddle tiles).

    Args:
        prep: the prepared scene.
        flags: [H, W, 4] the flagged quadrants.

    Returns:
        The `Compacted` quadrants (device arrays); every flagged quadrant is listed exactly once.
    """
    return _compact(flags, _tile_order(prep.width, prep.height))


def pad_compacted(comp: Compacted, slots) -> Compacted:
    """`comp`'s quadrants and tiles padded with -1 to the length of `slots` (the loop's padded list)."""
    pad = jnp.full((slots.shape[0] - comp.quads.shape[0],), -1, jnp.int32)
    return Compacted(slots, jnp.concatenate([comp.quad_tile, pad]), comp.n_blocks, comp.n_flagged)


@partial(jax.jit, static_argnames=("n",))
def split_compacted(comp: Compacted, n: int) -> list[Compacted]:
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
