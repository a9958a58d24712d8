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
from jaxss.sampling.sas._config import TESTS, SASConfig
from jaxss.sampling.sas._coverage import quadrant_coverage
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
        coverage: every quadrant's coverage bits [H, W, 4] (`jaxss.sampling.sas._coverage`).
        samples, sub_rgb: level 2: every level-1 ray's colour, `Features` and its cell's coverage bits
            ([Nq, 4, ...], by slot of `quads`) and the mean of each sub-cell's four level-2 rays [Nq, 4, 3]: the
            64-spp grid's rays.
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
        # the coverage bits of every quadrant (no threshold moves them), which any setting's tests read
        self.coverage = quadrant_coverage(prep, self.p1, np.ones(len(TESTS), bool))
        h, w = prep.height, prep.width
        comp = compact(prep, jnp.ones((h, w, 4), bool))
        self.levels = config.levels
        if config.levels == 1:
            refined = refine(prep, comp, config)
            self.status = int(self.p1.status) | refined.status
            self.quads = jnp.concatenate([q for q, _ in refined.blocks])  # [K, 16] every quadrant once
            self.rgb = jnp.concatenate([c for _, c in refined.blocks])  # [K, 16, 3]
        else:  # every ray of both levels, and the level-1 records the sub-cell tests compare
            gate = (self.coverage, self.p1.tri, self.p1.shadow_mask)
            self.quads, self.samples, self.sub_rgb, status = all_samples(prep, comp, config, gate)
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
        return flag_quadrants(self.p1, *setting.thresholds, self.coverage, measure=setting.measure)[0]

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
        rgb4, feat, cov = self.samples
        m = measure or self.config.measure
        f2 = subcell_flags(rgb4, feat, self.p1.textures, *thresholds, cov, measure=m)[0]
        return f2 & chosen[:, None]

    def blend(self, flags, thresholds=None, measure: str | None = None) -> RenderResult:
        """Blend pass 1 with the cached samples of the quadrants in `flags` (and, at level 2, their sub-cells).

        Args:
            flags: bool [H, W, 4].
            thresholds: level 2: (tau, normal_cos, enabled [len(TESTS)], footprint) of the sub-cell tests
                (required there).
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

    def quadrants(self, setting: SASSetting) -> dict:
        """Per quadrant of the image, what `setting`'s blend gives it and what the cache's grid rays give it.

        A two-level cache only: it keeps every quadrant's four level-1 records and its sixteen level-2 rays
        (so the 64-spp grid's rays of the pixel are those of its four quadrants).

        Args:
            setting: an SAS setting whose samples are the cache's (see `check`).

        Returns:
            numpy arrays by name: ``flags`` bool [H, W, 4] (level 1) and ``subflags`` bool [H, W, 4, 4] (the
            level-2 flags of each quadrant's sub-cells k = 2 j + i, False where the quadrant is not flagged);
            ``sas`` [H, W, 4, 3], the linear colour the blend gives each quadrant (the centre colour where
            unflagged: their mean over a pixel is `render`'s image); ``grid`` [H, W, 4, 3], the mean of the
            quadrant's 16 level-2 rays; ``level1`` [H, W, 4, 4, 3] and ``level2`` [H, W, 4, 4, 3], each
            sub-cell's level-1 ray and the mean of its four level-2 rays; ``obj`` and ``shadow_mask`` int
            [H, W, 4, 4], the level-1 rays' records.

        Raises:
            ValueError: a one-level cache.
            ParamError: the setting's samples are not the cache's.
        """
        if self.levels != 2:
            raise ValueError(f"quadrants: a two-level sample cache holds the records, this one has {self.levels}")
        flags = self.flags(setting)
        f2 = self._sub_flags(flags, setting.thresholds, setting.measure)
        h, w = flags.shape[:2]
        q = np.asarray(self.quads).reshape(-1)
        slot = np.full(h * w * 4, -1, np.int64)
        slot[q[q >= 0]] = np.flatnonzero(q >= 0)
        slot = jnp.asarray(slot.reshape(h, w, 4).astype(np.int32))
        sas, grid = _per_quadrant(self.p1.linear, flags, slot, f2, self.samples[0], self.sub_rgb)
        feat = self.samples[1]
        return {
            "flags": np.asarray(flags),
            "subflags": np.asarray(f2[slot]),
            "sas": np.asarray(sas),
            "grid": np.asarray(grid),
            "level1": np.asarray(self.samples[0][slot]),
            "level2": np.asarray(self.sub_rgb[slot]),
            "obj": np.asarray(feat.obj[slot]),
            "shadow_mask": np.asarray(feat.shadow_mask[slot]),
        }

    def level2_records(self) -> dict:
        """The ObjectID and shadow bits of every level-2 ray, traced again (the cache keeps only their colours).

        Level-2 ray m of sub-cell k of quadrant q sits in a fixed cell of the pixel's 8 x 8 grid
        (`jaxss.sampling.sas._levels.subcell_ray_positions`); without jitter that is the same sub-pixel position
        in every pixel, so each of the 64 is one pass 1 at that offset (64 frames of one ray per pixel).

        Returns:
            numpy arrays by name, [H, W, 4, 4, 4] (quadrant, sub-cell, ray): ``obj``, ``shadow_mask``, and
            ``linear`` [H, W, 4, 4, 4, 3] (their colours: the mean over the last ray axis is
            ``quadrants(...)["level2"]`` up to rounding, as pass 1 and the refinement are different programs).

        Raises:
            ValueError: a one-level or jittered cache (jittered rays sit at a different place in each pixel).
        """
        if self.levels != 2 or self.config.jitter:
            raise ValueError(
                f"level2_records: a two-level cache without jitter, this one has levels = {self.levels}, "
                f"jitter = {self.config.jitter}"
            )
        h, w = self.prep.height, self.prep.width
        obj = np.empty((h, w, 4, 4, 4), np.int32)
        shadow = np.empty((h, w, 4, 4, 4), np.int32)
        lin = np.empty((h, w, 4, 4, 4, 3), np.float32)
        for q in range(4):
            for k in range(4):
                for m in range(4):
                    ci = 2 * (2 * (q % 2) + k % 2) + m % 2
                    cj = 2 * (2 * (q // 2) + k // 2) + m // 2
                    rec = pass1(self.prep, self.config, offset=((ci + 0.5) / 8, (cj + 0.5) / 8))
                    obj[:, :, q, k, m] = np.asarray(rec.obj)
                    shadow[:, :, q, k, m] = np.asarray(rec.shadow_mask)
                    lin[:, :, q, k, m] = np.asarray(rec.linear)
        return {"obj": obj, "shadow_mask": shadow, "linear": lin}


@jax.jit
def _per_quadrant(centre, flags, slot, flags2, rgb4, sub_rgb):
    """SAS's and the grid's colour of each quadrant [H, W, 4, 3], `slot` naming its place in the cache."""
    cells = jnp.where(flags2[..., None], sub_rgb, rgb4).mean(axis=1)[slot]
    sas = jnp.where(flags[..., None], cells, centre[:, :, None, :])
    return sas, sub_rgb.mean(axis=1)[slot]
