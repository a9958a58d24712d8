"""The uniform samplers: the n x n grid and the jittered (stratified) pattern, box-filtered.

Each is a method of the registry (`jaxss.sampling.METHODS`) with its parameter schema here, and returns the one
result type, `jaxss.render.RenderResult`.
"""

from __future__ import annotations

import dataclasses

import jax

from jaxss.render import Prepared, RenderResult, render_samples, sample_frames
from jaxss.sampling._params import Param
from jaxss.sampling._patterns import check_grid_spp, check_jittered_spp, grid_offsets, jittered_offsets

GRID_PARAMS = (
    Param("spp", int, 1, "samples per pixel, n x n at the stratum centres", low=1, high=64, check=check_grid_spp),
)
JITTERED_PARAMS = (
    Param(
        "spp",
        int,
        16,
        "samples per pixel, one per stratum of the n x n grid",
        low=1,
        high=256,
        check=check_jittered_spp,
    ),
    Param("seed", int, 0, "jitter seed: positions are keyed by (seed, pixel, sample index)"),
)


def render_grid(prep: Prepared, spp: int = 1, repeats: int = 5, **render_kw) -> RenderResult:
    """The uniform n x n grid with a box filter (SPEC section 4.1).

    Args:
        prep: the prepared scene.
        spp: samples per pixel, a perfect square from 1 to 64.
        repeats: timed frames after the warm-up (median reported).
        **render_kw: further options of `jaxss.render.render_samples` (`config`, `samples_per_call`).

    Returns:
        `RenderResult` with ``method={"name": "grid", "spp": spp}``.

    Raises:
        ParamError: a bad `spp`.
    """
    r = render_samples(prep, grid_offsets(spp), repeats=repeats, **render_kw)
    return dataclasses.replace(r, method={"name": "grid", "spp": spp})


def render_jittered(prep: Prepared, spp: int = 16, seed: int = 0, repeats: int = 5, progress=None) -> RenderResult:
    """The jittered sampler: one keyed uniform sample per stratum of the n x n grid, box filter.

    Args:
        prep: the prepared scene.
        spp: samples per pixel, a perfect square from 1 to 256.
        seed: the jitter seed.
        repeats: timed frames after the warm-up (median reported).
        progress: ``progress(samples_done, spp)`` during the warm-up pass (see `render_samples`).

    Returns:
        `RenderResult` with ``method={"name": "jittered", "spp": spp, "seed": seed}``.

    Raises:
        ParamError: a bad `spp`.
    """
    fn = jittered_offsets(prep.width, prep.height, spp, seed)
    r = render_samples(prep, fn, n_samples=spp, repeats=repeats, samples_per_call=4, progress=progress)
    return dataclasses.replace(r, method={"name": "jittered", "spp": spp, "seed": seed})


def _warm(frames):
    def frame():
        return jax.block_until_ready(frames.frame())

    frame()
    return frame


def grid_frames(prep: Prepared, spp: int = 1):
    """A warm function that renders one frame of the `spp` grid (binning included) and waits for it.

    Args:
        prep: the prepared scene.
        spp: samples per pixel, a perfect square from 1 to 64.
    """
    return _warm(sample_frames(prep, grid_offsets(spp)))


def jittered_frames(prep: Prepared, spp: int = 16, seed: int = 0):
    """A warm function that renders one frame of the jittered sampler (binning included) and waits for it.

    Args:
        prep: the prepared scene.
        spp: samples per pixel, a perfect square from 1 to 256.
        seed: the jitter seed.
    """
    fn = jittered_offsets(prep.width, prep.height, spp, seed)
    return _warm(sample_frames(prep, fn, n_samples=spp, samples_per_call=4))
