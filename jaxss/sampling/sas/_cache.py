"""Cheap threshold sweeps: pass 1 and the sixteen sub-pixel samples traced once, any threshold blended.

An SAS image is determined by pass 1 and the set of flagged quadrants: a flagged quadrant takes the mean of
its four refinement rays, whose positions depend only on the quadrant (and the jitter seed), not on which
other quadrants are flagged. So for one scene, `SampleCache` runs pass 1 once and refines *every* quadrant
once (the 16-spp grid's worth of rays, through the same `refine` stage); the image of any variant and
threshold is then the flag test plus a blend of cached colours, with no ray traced. `tests/sampling/test_sas.py` checks
that this equals what a real adaptive run gives, bit for bit.

At level 2 (``config.levels == 2``) the cache also keeps each level-1 ray's record and traces all 64 rays of
the 8 x 8 grid once: the sub-cell tests then run on the cached records, and any threshold's level-2 image is
again a blend.

This is for quality numbers only. The time of a threshold has to come from a real adaptive run
(`render_sas`), because the refinement cost follows the flagged blocks, which the cache hides.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxss.render import Prepared, RenderResult
from jaxss.sampling._params import ParamError
from jaxss.sampling.sas._blend import blend_quadrants
from jaxss.sampling.sas._compact import compact
from jaxss.sampling.sas._config import SASConfig
from jaxss.sampling.sas._levels import subcell_counts
from jaxss.sampling.sas._pass1 import pass1
from jaxss.sampling.sas._quadrants import flag_quadrants, subcell_flags
from jaxss.sampling.sas._refine import all_samples, refine
from jaxss.sampling.sas._setting import SASSetting


@jax.jit
def _cells(flags2, sub_rgb, rgb4):
    """Quadrant colours [Nq / 16, 16, 3]: each cell its level-1 sample, or its level-2 mean where flagged."""
    return jnp.where(flags2[..., None], sub_rgb, rgb4).mean(axis=1).reshape(-1, 16, 3)


class SampleCache:
    """Pass 1 and all sixteen sub-pixel samples of `prep`, traced once; any setting's image blended from them.

    Attributes:
        prep: the prepared scene.
        config: static SAS settings (jitter, seed and levels fix the samples; a setting brings its own measure).
        p1: the pass-1 record.
        levels: the adaptive levels of its images (``config.levels``).
        quads, rgb: every quadrant's id [K, 16] and (level 1 only) mean colour [K, 16, 3].
        samples, sub_rgb: level 2: every level-1 ray's colour and `Features` ([Nq, 4, ...], by slot of
            `quads`) and the mean of each sub-cell's four level-2 rays [Nq, 4, 3]: the 64-spp grid's rays.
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
        self.levels = config.levels
        if config.levels == 1:
            refined = refine(prep, comp, config)
            self.status = int(self.p1.status) | refined.status
            self.quads = jnp.concatenate([q for q, _ in refined.blocks])  # [K, 16] every quadrant once
            self.rgb = jnp.concatenate([c for _, c in refined.blocks])  # [K, 16, 3]
        else:  # every ray of both levels, and the level-1 records the sub-cell tests compare
            self.quads, self.samples, self.sub_rgb, status = all_samples(prep, comp, config)
            self.status = int(self.p1.status) | status
        n = int(np.sum(np.asarray(self.quads) >= 0))
        if n != 4 * h * w:
            raise RuntimeError(f"the sample cache holds {n} of {4 * h * w} quadrants")
        self.build_seconds = time.perf_counter() - t

    def check(self, setting: SASSetting) -> None:
        """Check that `setting`'s samples are the cache's: its jitter and levels, and with jitter its seed.

        Args:
            setting: an SAS setting (its tests, thresholds and measure may be any).

        Raises:
            ParamError: the setting's jitter, levels or (jittered) seed differs from the cache's config.
        """
        cfg = self.config
        for k in ("jitter", "levels") + (("seed",) if setting.jitter else ()):
            v, c = getattr(setting, k), getattr(cfg, k)
            if v != c:
                raise ParamError(k, f"{v!r} differs from the sample cache's config.{k} = {c!r} (its samples)")

    def flags(self, setting: SASSetting = SASSetting()):
        """The flagged quadrants [H, W, 4] of one setting (the same jitted test as the real run).

        Args:
            setting: the SAS setting (its samples the cache's, see `check`).

        Returns:
            bool [H, W, 4] (device array).

        Raises:
            ParamError: the setting's samples are not the cache's.
        """
        self.check(setting)
        return flag_quadrants(self.p1, *setting.thresholds, measure=setting.measure)[0]

    def render(self, setting: SASSetting = SASSetting()) -> RenderResult:
        """The image a real SAS run of this setting gives, blended from the cache (no time: not a real run).

        Args:
            setting: the SAS setting (its samples the cache's, see `check`).

        Returns:
            `RenderResult` with ``compile_seconds`` and ``run_seconds`` None, camera rays only in ``rays``; its
            ``method`` is `SASSetting.method_record`, as a real run's.

        Raises:
            ParamError: the setting's samples are not the cache's.
        """
        res = self.blend(self.flags(setting), setting.thresholds, setting.measure)
        res.method = setting.method_record()
        return res

    def _sub_flags(self, flags, thresholds, measure):
        q = self.quads.reshape(-1)
        chosen = (q >= 0) & flags.reshape(-1)[jnp.maximum(q, 0)]
        rgb4, feat = self.samples
        m = measure or self.config.measure
        f2 = subcell_flags(rgb4, feat, self.p1.textures, *thresholds, measure=m)[0]
        return f2 & chosen[:, None]

    def blend(self, flags, thresholds=None, measure: str | None = None) -> RenderResult:
        """Blend pass 1 with the cached samples of the quadrants in `flags` (and, at level 2, their sub-cells).

        Args:
            flags: bool [H, W, 4].
            thresholds: level 2: (tau, normal_cos, enabled [8], footprint) of the sub-cell tests (required there).
            measure: level 2: the colour measure of tau (None: the cache's).

        Returns:
            `RenderResult` of the blend (``method`` names the cache's jitter and seed; no times).

        Raises:
            ValueError: a level-2 cache without `thresholds`.
        """
        flags = jnp.asarray(flags, bool)
        q = self.quads
        chosen = (q >= 0) & flags.reshape(-1)[jnp.maximum(q, 0)]
        h, w = flags.shape[:2]
        sub = np.zeros((h, w, 4), np.int32)
        if self.levels == 1:
            rgb = self.rgb
        else:
            if thresholds is None:
                raise ValueError("thresholds: a level-2 cache blends sub-cells by the tests' thresholds")
            f2 = self._sub_flags(flags, thresholds, measure)
            rgb = _cells(f2, self.sub_rgb, self.samples[0])
            sub = np.asarray(subcell_counts(q.reshape(-1), f2, n=4 * h * w)).reshape(h, w, 4)
        lin, disp = blend_quadrants(self.p1.linear, jnp.where(chosen, q, -1), rgb)
        f = np.asarray(flags)
        n = int(f.sum())
        n_sub = int(sub.sum())
        primary = h * w + 4 * n + 4 * n_sub
        per_level = np.stack([np.ones((h, w), np.int32), 4 * f.sum(axis=-1), 4 * sub.sum(axis=-1)])
        return RenderResult(
            method={"name": "sas", "jitter": self.config.jitter, "seed": self.config.seed},
            linear=np.asarray(lin),
            image=np.asarray(disp),
            rays={"primary": primary},
            rays_per_pixel=primary / (h * w),
            density=per_level.sum(axis=0).astype(np.int32),
            compile_seconds=None,
            run_seconds=None,
            status=self.status,
            maps={"flags": f, "level_density": per_level[: self.levels + 1]},
            extra={
                "quality_from": "sample_cache",
                "flagged_quadrants": n,
                "flagged_subcells": n_sub,
                "levels": self.levels,
                "flagged_fraction": n / (4 * h * w),
            },
        )
