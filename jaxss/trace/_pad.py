"""Padding sizes: arrays are padded to buckets so that scenes and cameras of similar size share compiled programs."""

from __future__ import annotations

MIN_BUCKET = 64


def bucket(n: int, minimum: int = MIN_BUCKET) -> int:
    """The padded size for `n` elements: the next power of two, at least `minimum`.

    Args:
        n: the number of elements (>= 0).
        minimum: the smallest padded size.

    Returns:
        A power of two >= max(n, minimum) (for a power-of-two `minimum`).
    """
    return max(minimum, 1 << max(0, int(n - 1).bit_length()))
