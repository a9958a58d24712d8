"""Named status bits: every bounded loop and fixed-capacity stage reports what it could not do as data.

A status word is an int32 OR of `Status` flags, per ray in a `Hit` and OR-ed over a frame in results and
records. Records show the names (`status_names`), never bare ints. This is the one table of them.
"""

from __future__ import annotations

import enum

import jax
import jax.numpy as jnp


class Status(enum.IntFlag):
    """Status bits of ray queries and the stages built on them (0 = every ray answered exactly).

    STACK_OVERFLOW: a BVH traversal pushed onto a full stack and skipped a subtree (the hit may be wrong).
    STEP_LIMIT: a BVH traversal stopped at `TraceConfig.max_steps` before it finished (the hit may be wrong).
    BIN_OVERFLOW: a device binning needed more (cell, triangle) entries than its capacity; its cell lists are
        incomplete (planned capacities never overflow; the bit says a list was built for other data).
    STREAM_LIMIT: the shader's ray tree had no stream left for both branches of a glass split
        (`jaxss.render.ShadeConfig.max_streams`) and followed only the heavier one: the lighter branch's light is
        missing from the sample (counted in ``dropped_branches`` and weighed in ``dropped_weight_per_ray``).
    """

    STACK_OVERFLOW = 1
    STEP_LIMIT = 2
    # 4 is unused (it was a camera-tile pair capacity, which the pair loop no longer has)
    BIN_OVERFLOW = 8
    STREAM_LIMIT = 16


def status_names(word) -> list[str]:
    """The names of the `Status` bits set in a status word, lower case, in bit order.

    Args:
        word: a status word (int, or a NumPy/JAX integer scalar).

    Returns:
        For example ``["stack_overflow", "bin_overflow"]``; ``[]`` for 0.

    Raises:
        ValueError: `word` has bits set that no `Status` names.
    """
    w = int(word)
    unknown = w & ~sum(s.value for s in Status)
    if w < 0 or unknown:
        raise ValueError(f"status: bits {unknown or w:#x} of status word {w} name no Status flag")
    return [s.name.lower() for s in Status if w & s.value]


def status_or(words, axis=None):
    """The OR of status words over `axis` (all axes when None): a bit is set when any ray set it.

    Use this, never a max, to combine statuses: the max of 1 (stack overflow) and 2 (step limit) is 2, which
    drops the stack overflow.

    Args:
        words: an int32 array of status words.
        axis: the axis (int) or axes (tuple) to combine.

    Returns:
        int32 array without those axes.
    """
    words = jnp.asarray(words, jnp.int32)
    axes = range(words.ndim) if axis is None else [axis] if isinstance(axis, int) else axis
    return jax.lax.reduce(words, jnp.int32(0), jax.lax.bitwise_or, tuple(a % words.ndim for a in axes))
