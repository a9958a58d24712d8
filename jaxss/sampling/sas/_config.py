"""SAS settings: the quadrant tests, the variants, the static `SASConfig`, and the block layout constants."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jaxss.render import ShadeConfig
from jaxss.sampling.sas._measures import COLOR_MEASURES
from jaxss.trace import RAYS_PER_BLOCK, TILE

# The paper's seven tests, then beyond the paper: the footprint test (a texture step larger than the texture
# can be sampled at, where the texture varies at that scale) and the coverage tests, which ask the camera tiles'
# triangles what no sample hit, and the thin-shadow tests, which ask the lights' cells which casters can shadow a
# quadrant's footprint (`jaxss.sampling.sas._coverage`).
TESTS = (
    "geometry",
    "color",
    "shadow",
    "reflection",
    "refraction",
    "texture",
    "normal",
    "footprint",
    "coverage",
    "silhouette",
    "shadow_beam",
    "light_silhouette",
)
PAPER_TESTS = TESTS[:7]
VARIANTS = {
    "geometry": ("geometry",),
    "color": ("color",),
    "both": ("geometry", "color"),
    "features": PAPER_TESTS,
    "footprint": ("geometry", "color", "footprint"),
    "coverage": ("geometry", "color", "coverage", "silhouette"),
    "features_coverage": PAPER_TESTS + ("coverage", "silhouette"),
    "coverage_shadows": ("geometry", "color", "coverage", "silhouette", "shadow_beam", "light_silhouette"),
}
DEFAULT_FOOTPRINT = 1.0  # footprint test: texture steps (checker squares or texels) between neighbours
QUADS_PER_BLOCK = RAYS_PER_BLOCK // 4
QUADS_PER_TILE = TILE * TILE * 4
DEFAULT_NORMAL_ANGLE_DEG = 30.0
# Blocks of 16 quadrants (64 rays) that one iteration of the refinement loop traces and shades: 8192 rays, so
# the per-iteration costs (sorts of the shadow rays, loop round trips) stay small beside the work, and the
# padded tail of the last iteration stays a small share of a frame's refinement at 256 x 256 and above.
REFINE_BLOCKS = 128
LEVELS = (1, 2)  # adaptive levels: the paper's one, and sub-cells refined again on the 8 x 8 grid


@dataclass(frozen=True)
class SASConfig:
    """Static SAS settings (part of the compiled programs)."""

    measure: str = "max_channel"
    jitter: bool = False  # jitter the four rays inside their 1/4-pixel cells
    seed: int = 0
    refine_blocks: int = REFINE_BLOCKS  # blocks per refinement iteration (the last one is padded)
    shade: ShadeConfig = ShadeConfig()
    levels: int = 1  # 1: the paper (4 rays per flagged quadrant); 2: flagged sub-cells get 4 more (`_levels`)

    def __post_init__(self):
        if self.levels not in LEVELS:
            raise ValueError(f"levels: expected one of {LEVELS}, got {self.levels!r}")
        if self.measure not in COLOR_MEASURES:
            raise ValueError(f"measure: unknown colour measure {self.measure!r} (known: {', '.join(COLOR_MEASURES)})")


def enabled_mask(variant: str, tests: tuple[str, ...] | None = None) -> np.ndarray:
    """The enabled tests as a bool [len(TESTS)] array over `TESTS` (the traced input of `flag_quadrants`).

    Args:
        variant: a name from `VARIANTS`.
        tests: names from `TESTS` that replace the variant's tests (None: the variant's).

    Returns:
        bool [len(TESTS)].

    Raises:
        ValueError: an unknown variant or test (the message starts with ``variant`` or ``tests``).
    """
    if variant not in VARIANTS:
        raise ValueError(f"variant: unknown variant {variant!r} (known: {', '.join(VARIANTS)})")
    names = VARIANTS[variant] if tests is None else tests
    for t in names:
        if t not in TESTS:
            raise ValueError(f"tests: unknown test {t!r} (known: {', '.join(TESTS)})")
    return np.array([t in names for t in TESTS])
