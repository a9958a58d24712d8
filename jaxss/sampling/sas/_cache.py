"""Cheap threshold sweeps: pass 1 and the sixteen sub-pixel samples traced once, any threshold blended.

An SAS image is determined by pass 1 and the set of flagged quadrants: a flagged quadrant takes the mean of
its four refinement rays, whose positions depend only on the quadrant (and the jitter seed), not on which
other quadrants are flagged. So for one scene, `SampleCache` runs pass 1 once and refines *every* quadrant
once (the 16-spp grid's worth of rays, through the same `refine` stage); the image of any variant and
threshold is then the flag test plus a blend of cached colours, with no ray traced. `tests/sampling/test_sas.py` checks
that this equals what a real adaptive run gives, bit for bit.

This is for quality numbers only. The time of a threshold has to come from a real adaptive run
(`render_sas`), because the refinement cost follows the flagged blocks, which the cache hides.
"""

from __future__ import annotations

import time

import jax.numpy as jnp
import numpy as np

from jaxss.render import Prepared, RenderResult
from jaxss.sampling._params import parse_params
from jaxss.sampling.sas._blend import blend_quadrants
from jaxss.sampling.sas._compact import compact
from jaxss.sampling.sas._config import DEFAULT_NORMAL_ANGLE_DEG, SASConfig, enabled_mask
from jaxss.sampling.sas._frame import SAS_PARAMS, method_record
from jaxss.sampling.sas._measures import COLOR_MEASURES
from jaxss.sampling.sas._pass1 import pass1
from jaxss.sampling.sas._quadrants import flag_quadrants
from jaxss.sampling.sas._refine import refine


class SampleCache:
    """Pass 1 and all sixteen sub-pixel samples of `prep`, traced once; any setting's image blended from them.

    Attributes:
        prep: the prepared scene.
        config: static SAS settings (jitter and seed fix the samples; the measure is the default one).
        p1: the pass-1 record.
        quads, rgb: every quadrant's id [K, 16] and mean colour [K, 16, 3].
        status: `jaxss.trace.Status` bits over every ray traced.
        build_seconds: wall time of the build.
    """

    def __init__(self, prep: Prepared, config: SASConfig = SASConfig()):
        """Trace pass 1 and refine every quadrant once.

        Raises:
            RuntimeError: the refinement did not return every quadrant exactly once.
        """
        t = time.perf_counter()
        self.prep = prep
        self.config = config
        self.p1 = pass1(prep, config)
        h, w = prep.height, prep.width
        comp = compact(prep, jnp.ones((h, w, 4), bool))
        refined = refine(prep, comp, config)
        self.status = int(self.p1.status) | refined.status
        self.quads = jnp.concatenate([q for q, _ in refined.blocks])  # [K, 16] every quadrant once
        self.rgb = jnp.concatenate([c for _, c in refined.blocks])  # [K, 16, 3]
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
        """The flagged quadrants [H, W, 4] of one setting (the same jitted test as the real run).

        Args:
            variant, tau, measure, normal_angle_deg, tests: as for `render_sas` (`measure` None: the cache's).

        Returns:
            bool [H, W, 4] (device array).

        Raises:
            ParamError: a bad parameter.
        """
        return self._flags(self._params(variant, tau, measure, normal_angle_deg, tests))

    def _flags(self, p: dict):
        flags, _ = flag_quadrants(
            self.p1,
            jnp.float32(p["tau"]),
            jnp.float32(np.cos(np.radians(p["normal_angle_deg"]))),
            jnp.asarray(p["enabled"]),
            measure=p["measure"],
        )
        return flags

    def _params(self, variant, tau, measure, normal_angle_deg, tests) -> dict:
        given = dict(variant=variant, tau=tau, measure=measure or self.config.measure)
        given.update(normal_angle_deg=normal_angle_deg, tests=tests)
        p = parse_params("sas", SAS_PARAMS, given)
        if p["tau"] is None:
            p["tau"] = COLOR_MEASURES[p["measure"]].default_tau
        p["enabled"] = enabled_mask(p["variant"], p["tests"])
        return p

    def render(
        self,
        variant: str = "both",
        tau: float | None = None,
        measure: str | None = None,
        normal_angle_deg: float = DEFAULT_NORMAL_ANGLE_DEG,
        tests: tuple[str, ...] | None = None,
    ) -> RenderResult:
        """The image a real SAS run of this setting gives, blended from the cache (no time: not a real run).

        Args:
            variant, tau, measure, normal_angle_deg, tests: as for `render_sas`.

        Returns:
            `RenderResult` with ``compile_seconds`` and ``run_seconds`` None, camera rays only in ``rays``.
        """
        p = self._params(variant, tau, measure, normal_angle_deg, tests)
        res = self.blend(self._flags(p))
        cfg = self.config
        res.method = method_record(
            p["variant"], p["tau"], p["measure"], p["normal_angle_deg"], p["enabled"], cfg.jitter, cfg.seed
        )
        return res

    def blend(self, flags) -> RenderResult:
        """Blend pass 1 with the cached samples of the quadrants in `flags`.

        Args:
            flags: bool [H, W, 4].

        Returns:
            `RenderResult` of the blend (``method`` names the cache's jitter and seed; no times).
        """
        flags = jnp.asarray(flags, bool)
        q = self.quads
        chosen = (q >= 0) & flags.reshape(-1)[jnp.maximum(q, 0)]
        lin, disp = blend_quadrants(self.p1.linear, jnp.where(chosen, q, -1), self.rgb)
        f = np.asarray(flags)
        h, w = f.shape[:2]
        n = int(f.sum())
        primary = h * w + 4 * n
        return RenderResult(
            method={"name": "sas", "jitter": self.config.jitter, "seed": self.config.seed},
            linear=np.asarray(lin),
            image=np.asarray(disp),
            rays={"primary": primary},
            rays_per_pixel=primary / (h * w),
            density=1 + 4 * f.sum(axis=-1).astype(np.int32),
            compile_seconds=None,
            run_seconds=None,
            status=self.status,
            maps={"flags": f},
            extra={"quality_from": "sample_cache", "flagged_quadrants": n, "flagged_fraction": n / (4 * h * w)},
        )
