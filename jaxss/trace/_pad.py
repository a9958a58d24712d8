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


FINE_FROM = 1 << 16  # below this many elements `fine_bucket` rounds as `bucket` does


def fine_bucket(n: int, steps: int = 8, minimum: int = MIN_BUCKET, fine_from: int = FINE_FROM) -> int:
    """A padded size in finer steps than `bucket`: the next multiple of 1/`steps` of the power of two below `n`.

    For arrays whose size only the program that fills them depends on (a sort's keys), where padding costs
    work and a new size costs only that small program's compile: at most 1/`steps` of padding (12.5% for 8)
    instead of up to 100%. Up to `fine_from` elements, where the padding costs little, it is `bucket`'s power
    of two, so small scenes share that program as before.

    Args:
        n: the number of elements (>= 0).
        steps: steps per doubling (a power of two).
        minimum: the smallest padded size.
        fine_from: the size up to which the power of two is kept.

    Returns:
        The padded size, >= max(n, minimum); a power of two `n` stays as it is.
    """
    if n <= max(minimum, fine_from):
        return bucket(n, minimum)
    step = 1 << max(0, int(n - 1).bit_length() - max(0, int(steps).bit_length() - 1))
    return -(-n // step) * step
