"""The uniform samplers: the n x n grid and the jittered (stratified) pattern, box-filtered; and the grid with
filtered textures (each sample's texture lookup averaged over its footprint: the "filter the texture" baseline).

Each is a method of the registry (`jaxss.sampling.METHODS`) with its parameter schema here, and returns the one
result type, `jaxss.render.RenderResult`.
"""

from __future__ import annotations

import dataclasses

from jaxss.render import Prepared, RenderResult, ShadeConfig, render_samples, sample_frames
from jaxss.sampling._frames import warm_frames
from jaxss.sampling._params import Param
from jaxss.sampling._patterns import check_grid_spp, check_jittered_spp, grid_offsets, jittered_offsets

GRID_PARAMS = (
    Param("spp", int, 1, "samples per pixel, n x n at the stratum centres", low=1, high=64, check=check_grid_spp),
)
FILTERED_PARAMS = (
    Param(
        "spp",
        int,
        1,
        "samples per pixel, n x n at the stratum centres, each filtering textures over its 1/n-pixel footprint",
        low=1,
        high=64,
        check=check_grid_spp,
    ),
)
JITTERED_PARAMS = (
    Param(
        "spp",
        int,
        16,
        "samples per pixel, one per stratum of the n x n grid",
        low=1,
        high=1024,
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


def _filtered_config(prep: Prepared, spp: int) -> ShadeConfig:
    """Each sample's footprint is its stratum, 1/n pixel; a scene without textures renders as the grid does
    (the same image, so the same compiled programs)."""
    if not prep.effects.textures:
        return ShadeConfig()
    return ShadeConfig(texture_footprint=1.0 / round(spp**0.5))


def render_filtered(prep: Prepared, spp: int = 1, repeats: int = 5) -> RenderResult:
    """The n x n grid with textures filtered over each sample's footprint (1 spp: the pixel's).

    Each camera ray's texture lookup averages the texture over the footprint of its stratum (1/n pixel wide),
    found by ray differentials: checkers box-filtered exactly, image textures trilinearly from their mip
    pyramid. Geometry, shadows and secondary rays are sampled as by the grid; only textures are filtered.

    Args:
        prep: the prepared scene.
        spp: samples per pixel, a perfect square from 1 to 64.
        repeats: timed frames after the warm-up (median reported).

    Returns:
        `RenderResult` with ``method={"name": "filtered", "spp": spp}``; ``extra["textures_filtered"]`` says
        whether the scene has textures to filter (without, the image is the grid's).
    """
    r = render_samples(prep, grid_offsets(spp), repeats=repeats, config=_filtered_config(prep, spp))
    extra = {**r.extra, "textures_filtered": bool(prep.effects.textures)}
    return dataclasses.replace(r, method={"name": "filtered", "spp": spp}, extra=extra)


def render_jittered(
    prep: Prepared,
    spp: int = 16,
    seed: int = 0,
    repeats: int = 5,
    progress=None,
    config: ShadeConfig = ShadeConfig(),
    samples_per_call: int = 4,
) -> RenderResult:
    """The jittered sampler: one keyed uniform sample per stratum of the n x n grid, box filter.

    Args:
        prep: the prepared scene.
        spp: samples per pixel, a perfect square from 1 to 1024.
        seed: the jitter seed.
        repeats: timed frames after the warm-up (median reported).
        progress: ``progress(samples_done, spp)`` during the warm-up pass (see `render_samples`).
        config: static shading settings.
        samples_per_call: samples per pixel traced by one call of the compiled program (bounds memory).

    Returns:
        `RenderResult` with ``method={"name": "jittered", "spp": spp, "seed": seed}``.

    Raises:
        ParamError: a bad `spp`.
    """
    fn = jittered_offsets(prep.width, prep.height, spp, seed)
    r = render_samples(
        prep, fn, n_samples=spp, repeats=repeats, config=config, samples_per_call=samples_per_call, progress=progress
    )
    return dataclasses.replace(r, method={"name": "jittered", "spp": spp, "seed": seed})


def grid_frames(prep: Prepared, spp: int = 1):
    """A warm function that renders one frame of the `spp` grid (binning included) and waits for it.

    Args:
        prep: the prepared scene.
        spp: samples per pixel, a perfect square from 1 to 64.
    """
    return warm_frames(sample_frames(prep, grid_offsets(spp)))


def jittered_frames(prep: Prepared, spp: int = 16, seed: int = 0):
    """A warm function that renders one frame of the jittered sampler (binning included) and waits for it.

    Args:
        prep: the prepared scene.
        spp: samples per pixel, a perfect square from 1 to 1024.
        seed: the jitter seed.
    """
    fn = jittered_offsets(prep.width, prep.height, spp, seed)
    return warm_frames(sample_frames(prep, fn, n_samples=spp, samples_per_call=4))


def filtered_frames(prep: Prepared, spp: int = 1):
    """A warm function that renders one frame of the filtered-texture grid (binning included) and waits for it.

    Args:
        prep: the prepared scene.
        spp: samples per pixel, a perfect square from 1 to 64.
    """
    return warm_frames(sample_frames(prep, grid_offsets(spp), config=_filtered_config(prep, spp)))
