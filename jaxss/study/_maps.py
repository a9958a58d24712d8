"""Flag and density maps of a sampling result, written as PNGs beside its image."""

from __future__ import annotations

from pathlib import Path


def write_maps(out: Path, result) -> list[Path]:
    """Flag and density maps of a result, as PNGs beside its image.

    Args:
        out: the image's path; maps go to ``<stem>_flags.png`` (SAS only: one sub-pixel per quadrant, white
            where flagged) and ``<stem>_density.png`` (camera rays per pixel, viridis over 1 to 17).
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
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import colormaps

    dens = np.asarray(result.density, np.float64)
    rgb = colormaps["viridis"]((dens - 1.0) / 16.0)[..., :3]
    p = out.with_name(out.stem + "_density.png")
    atomic.write_png(p, (rgb * 255 + 0.5).astype(np.uint8))
    written.append(p)
    return written
