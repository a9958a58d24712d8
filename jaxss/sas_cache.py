"""Cheap threshold sweeps: pass 1 and the sixteen sub-pixel samples traced once, any threshold blended.

An SAS image is determined by pass 1 and the set of flagged quadrants: a flagged quadrant takes the mean of
its four refinement rays, whose positions depend only on the quadrant (and the jitter seed), not on which
other quadrants are flagged. So for one scene, `SampleCache` runs pass 1 once and refines *every* quadrant
once (the 16-spp grid's worth of rays, through the same `refine` stage); the image of any variant and
threshold is then the flag test plus a blend of cached colours, with no ray traced. `tests/test_sas.py` checks
that this equals what a real adaptive run gives, bit for bit.

This is for quality numbers only. The time of a threshold has to come from a real adaptive run
(`jaxss.sas.render_sas`), because the refinement cost follows the flagged blocks, which the cache hides.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jaxss.color_measures import COLOR_MEASURES
from jaxss.render import Prepared
from jaxss.sas import (
    DEFAULT_NORMAL_ANGLE_DEG,
    SASConfig,
    _blend,
    compact,
    enabled_mask,
    flag_quadrants,
    pass1,
    refine,
)


class CachedSAS(NamedTuple):
    """The SAS image of one setting, blended from cached samples (no times: see the module docstring)."""

    linear: np.ndarray  # [H, W, 3]
    image: np.ndarray  # [H, W, 3] display
    flags: np.ndarray  # [H, W, 4]
    rays_per_pixel: float  # camera rays per pixel the real run traces
    flagged_fraction: float
    density: np.ndarray  # [H, W] camera rays per pixel


class SampleCache:
    """Pass 1 and all sixteen sub-pixel samples of `prep`, traced once (`config` sets jitter and seed)."""

    def __init__(self, prep: Prepared, config: SASConfig = SASConfig()):
        t = time.perf_counter()
        self.prep = prep
        self.config = config
        self.p1 = pass1(prep, config)
        h, w = prep.height, prep.width
        comp = compact(prep, jnp.ones((h, w, 4), bool))
        refined, _, self.status = refine(prep, comp, config)
        self.quads = jnp.concatenate([q for q, _ in refined])  # [K, 16] every quadrant once
        self.rgb = jnp.concatenate([c for _, c in refined])  # [K, 16, 3]
        n = int(np.sum(np.asarray(self.quads) >= 0))
        if n != 4 * h * w:
            raise RuntimeError(f"the sample cache holds {n} of {4 * h * w} quadrants")
        self.build_seconds = time.perf_counter() - t

    def flags(
        self,
        variant: str = "both",
        tau: float | None = None,
        measure: str | None = None,
        normal_angle_deg: float = DEFAULT_NORMAL_ANGLE_DEG,
        tests: tuple[str, ...] | None = None,
    ):
        """The flagged quadrants [H, W, 4] of one setting (the same jitted test as the real run)."""
        measure = measure or self.config.measure
        if tau is None:
            tau = COLOR_MEASURES[measure][1]
        flags, _ = flag_quadrants(
            self.p1,
            jnp.float32(tau),
            jnp.float32(np.cos(np.radians(normal_angle_deg))),
            jnp.asarray(enabled_mask(variant, tests)),
            measure=measure,
        )
        return flags

    def render(
        self,
        variant: str = "both",
        tau: float | None = None,
        measure: str | None = None,
        normal_angle_deg: float = DEFAULT_NORMAL_ANGLE_DEG,
        tests: tuple[str, ...] | None = None,
    ) -> CachedSAS:
        """The image a real SAS run of this setting gives, blended from the cache."""
        flags = self.flags(variant, tau, measure, normal_angle_deg, tests)
        return self.blend(flags)

    def blend(self, flags) -> CachedSAS:
        """Blend pass 1 with the cached samples of the quadrants in `flags` [H, W, 4]."""
        flags = jnp.asarray(flags, bool)
        q = self.quads
        chosen = (q >= 0) & flags.reshape(-1)[jnp.maximum(q, 0)]
        lin, disp = _blend(self.p1.linear, jnp.where(chosen, q, -1), self.rgb)
        f = np.asarray(flags)
        h, w = f.shape[:2]
        n = int(f.sum())
        return CachedSAS(
            linear=np.asarray(lin),
            image=np.asarray(disp),
            flags=f,
            rays_per_pixel=(h * w + 4 * n) / (h * w),
            flagged_fraction=n / (4 * h * w),
            density=1 + 4 * f.sum(axis=-1).astype(np.int32),
        )
