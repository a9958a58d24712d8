"""The one result type of every render and sampling method: `RenderResult`.

`render_samples`, the uniform samplers, SAS and the SAS sample cache all return it, so studies, the command
line and notebooks read one set of fields. Times that were not measured are None, never a made-up number.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from jaxss.trace import status_names

RAY_KINDS = ("primary", "shadow", "reflection", "refraction")


@dataclass
class RenderResult:
    """A rendered image and its record.

    Attributes:
        method: the method's name and parameters (``{"name": "grid", "spp": 16}``); ``{}`` from a bare
            `render_samples` call.
        linear: [H, W, 3] linear RGB.
        image: [H, W, 3] display image (clipped, sRGB-encoded) in [0, 1].
        rays: rays traced by kind (`RAY_KINDS`) and their ``total``; for images blended from a sample cache
            only the camera rays the real run traces (``primary``).
        rays_per_pixel: camera rays per pixel.
        density: [H, W] camera rays per pixel.
        compile_seconds: time outside the timed frames: the compile of the program (uniform samplers), or the
            warm-up frame less a median frame (SAS, whose stages compile on first use; the whole warm-up frame
            when no frame is timed); None when not timed.
        run_seconds: median time per frame; None when not timed (NaN when no frame was timed: repeats = 0).
        run_seconds_all: every timed frame's seconds.
        stage_seconds: median seconds per stage (``frame`` at least, for timed results).
        status: OR of `jaxss.trace.Status` bits over every ray of the frame: camera, shadow and secondary rays,
            and for SAS pass 1 and the refinement (0 = all answered exactly).
        maps: per-pixel maps beside the image (SAS: ``flags`` [H, W, 4], ``tests`` [len(TESTS), H, W, 4], ``obj``, and
            ``level_density`` [levels + 1, H, W]: the camera rays each level traced per pixel; at level 2
            ``subcells`` [H, W, 4]: the flagged 1/4-pixel cells of each quadrant, 0..4).
        extra: method-specific numbers (flagged fraction, refinement iterations and lanes, ...).
    """

    method: dict
    linear: np.ndarray
    image: np.ndarray
    rays: dict
    rays_per_pixel: float
    density: np.ndarray
    compile_seconds: float | None
    run_seconds: float | None
    run_seconds_all: list = field(default_factory=list)
    stage_seconds: dict = field(default_factory=dict)
    status: int = 0
    maps: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

    @property
    def status_names(self) -> list[str]:
        """The names of the status bits set (``[]`` when every ray was answered exactly)."""
        return status_names(self.status)

    @property
    def flags(self) -> np.ndarray | None:
        """SAS: the flagged quadrants [H, W, 4] (None for other methods)."""
        return self.maps.get("flags")
