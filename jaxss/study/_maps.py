"""Flag and density maps of a sampling result, written as PNGs beside its image."""

from __future__ import annotations

from pathlib import Path


def write_maps(out: Path, result) -> list[Path]:
    """Flag and density maps of a result, as PNGs beside its image.

    Args:
        out: the image's path; maps go to ``<stem>_flags.png`` (SAS only: one sub-pixel per quadrant, white
            where flagged) and ``<stem>_density.png`` (camera rays per pixel, viridis over 1 to 17, or 1 to 81
            for two adaptive levels); with two levels also ``<stem>_density_level1.png`` and
            ``_level2.png`` (the rays each level added per pixel, viridis over 0 to 16 and 0 to 64).
        result: a `jaxss.render.RenderResult`.

    Returns:
        The paths written.
    """
    import numpy as np

    from jaxss.io import atomic

    written = []
    flags = result.flags
    if flags is not None:
        h, w = flags.shape[:2]
        quad = np.zeros((2 * h, 2 * w), np.uint8)  # one sub-pixel per quadrant, white where flagged
        quad[0::2, 0::2] = flags[..., 0]
        quad[0::2, 1::2] = flags[..., 1]
        quad[1::2, 0::2] = flags[..., 2]
        quad[1::2, 1::2] = flags[..., 3]
        p = out.with_name(out.stem + "_flags.png")
        atomic.write_png(p, quad * 255)
        written.append(p)
    from matplotlib import colormaps  # a colour map only: no figure, and the backend is left alone

    def viridis(name, a, top):
        rgb = colormaps["viridis"](np.asarray(a, np.float64) / top)[..., :3]
        p = out.with_name(out.stem + name)
        atomic.write_png(p, (rgb * 255 + 0.5).astype(np.uint8))
        written.append(p)

    levels = (result.maps or {}).get("level_density")
    two = levels is not None and len(levels) == 3
    viridis("_density.png", np.asarray(result.density) - 1.0, 80.0 if two else 16.0)
    if two:
        viridis("_density_level1.png", levels[1], 16.0)
        viridis("_density_level2.png", levels[2], 64.0)
    return written
