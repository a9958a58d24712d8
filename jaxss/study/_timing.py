"""Noise-aware times: the frames a ratio compares, timed interleaved in one process, with their spread.

On a shared, noisy machine two settings timed minutes apart see different loads, and the fastest of many
noisy times is biased low. `interleaved` times warm frame functions round-robin (A B A B ...), the same number
of frames each, so slow spells fall on every setting alike; `Timing` keeps every frame and reports the median
with its spread (min, max and the quartiles).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

FRAMES = 5  # frames per setting when a ratio's settings are timed again, interleaved


class Timing(NamedTuple):
    """The timed frames of one setting.

    Attributes:
        seconds: every frame's seconds, in the order they ran.
        median, low, high: the median, minimum and maximum frame.
        q25, q75: the quartiles (linear interpolation).
        how: how it was timed, e.g. ``"interleaved x5 with grid 9 spp"`` or ``"sweep: median of 3, alone"``.
    """

    seconds: list
    median: float
    low: float
    high: float
    q25: float
    q75: float
    how: str

    def record(self) -> dict:
        """As a JSON-ready dict."""
        return self._asdict()


def timing(seconds, how: str) -> Timing:
    """A `Timing` of frame times `seconds` (at least one), timed as `how` says."""
    s = np.asarray(seconds, float)
    if s.size == 0:
        raise ValueError("timing: no frame times")
    q25, med, q75 = np.percentile(s, [25, 50, 75])
    return Timing([float(x) for x in s], float(med), float(s.min()), float(s.max()), float(q25), float(q75), how)


def interleaved(
    frames: dict[str, Callable[[], object]],
    n: int = FRAMES,
    clock: Callable[[], float] = time.perf_counter,
) -> dict[str, Timing]:
    """Time warm frame functions round-robin: `n` rounds, each runs every function once, in the given order.

    Args:
        frames: name -> a function that renders one frame and waits for it (already compiled and warm, e.g.
            `jaxss.sampling.method_frames`).
        n: frames per function (at least 1).
        clock: the clock read before and after each frame (seconds).

    Returns:
        name -> its `Timing`, whose ``how`` names the others it was interleaved with.

    Raises:
        ValueError: `n` below 1 or no functions.
    """
    if n < 1 or not frames:
        raise ValueError(f"interleaved: need at least one frame function and n >= 1, got {len(frames)} and {n}")
    times: dict[str, list] = {k: [] for k in frames}
    for _ in range(n):
        for name, fn in frames.items():
            t = clock()
            fn()
            times[name].append(clock() - t)
    out = {}
    for name in frames:
        others = [k for k in frames if k != name]
        how = f"interleaved x{n}" + (f" with {', '.join(others)}" if others else " (alone)")
        out[name] = timing(times[name], how)
    return out
