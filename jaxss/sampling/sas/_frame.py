"""Selective and adaptive supersampling (Jin et al., HPG 2009) as fixed-shape stages (SPEC section 4.2).

Stages, each one jitted program with fixed shapes:
  1. `pass1`: one camera ray per pixel centre: shaded colour, ObjectID and the feature record.
  2. `flag_quadrants`: each pixel quadrant against its three neighbours: the geometry test (ObjectIDs), the
     colour test (a measure of `COLOR_MEASURES` against tau) and the feature tests (shadow masks,
     reflection/refraction ObjectIDs, texture flags, normal angle) and, beyond the paper, the footprint test.
     Thresholds and the enabled tests are traced inputs: changing them does not recompile.
  3. `compact`: flagged quadrants, in tile order, packed densely into blocks of 16 quadrants (64 rays); a block
     that straddles tiles pairs with the items of each, so the refinement rays use the camera tile fast path
     and only the frame's last block is part-filled.
  4. `refine`: four rays per flagged quadrant at the quadrant centre +- 1/8 (the 4 x 4 grid), shaded, in one
     program that loops over chunks of blocks (the trip count is traced): none is dropped, only the last chunk
     is padded, and one compiled program serves every flag count. At two levels (`SASConfig.levels`) the four
     samples of each refined quadrant are tested against each other in that loop, and the failing 1/4-pixel
     cells get four rays each on the 8 x 8 grid in a second loop (`jaxss.sampling.sas._levels`).
  5. `blend`: a flagged quadrant takes the mean of its four rays (at two levels, of its four cells), an
     unflagged one the centre colour; the pixel is the mean of its quadrants (in linear RGB). No flag gives the
     1-spp grid, all flags the 16-spp grid (all flags at both levels the 64-spp grid).

Only the refinement traces extra rays, and its cost follows the number of blocks, i.e. of flagged quadrants.
Each stage has its own module in this package; this one runs them as one frame (`sas_frame`) and as the
method (`render_sas`), each for one `SASSetting` (`jaxss.sampling.sas._setting`, with the parameter schema
`SAS_PARAMS`). The package knows scenes only through `jaxss.render.Prepared`, and nothing of metrics.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxss.render import RAY_KINDS, Prepared, RenderResult, bin_camera
from jaxss.sampling.sas._blend import blend
from jaxss.sampling.sas._compact import Compacted, compact
from jaxss.sampling.sas._config import SASConfig
from jaxss.sampling.sas._coverage import (
    BEAM_UNTESTED,
    quadrant_beam_lanes,
    quadrant_coverage,
    quadrant_coverage_lanes,
)
from jaxss.sampling.sas._pass1 import Pass1, pass1, pass1_lanes
from jaxss.sampling.sas._quadrants import flag_quadrants
from jaxss.sampling.sas._refine import refine
from jaxss.sampling.sas._setting import SASSetting


class SASFrame(NamedTuple):
    """One SAS frame, every stage's output, and each stage's wall time."""

    p1: Pass1
    flags: jax.Array  # [H, W, 4] bool
    tests: jax.Array  # [10, H, W, 4] bool, per test (or [1, H, W, 4]: the override)
    comp: Compacted
    rays2: jax.Array  # [5] refinement rays: primary, shadow, reflection, refraction; and secondary rays dropped
    linear: jax.Array  # [H, W, 3]
    display: jax.Array  # [H, W, 3]
    status: int  # OR of `jaxss.trace.Status` bits over pass 1's and the refinement's rays
    times: dict  # seconds: binning, pass1, tests, compaction, refinement, blend; frame, static_camera (less binning)
    refine_iterations: int  # refinement loop iterations
    refine_lanes: int  # camera-ray lanes the refinement computed (padding included)
    dropped_weight: float = 0.0  # throughput of the ray tree's dropped branches over pass 1's and the refinement's rays
    work: tuple = (0, 0)  # shadow-bundle ray-triangle tests, BVH query slots, over pass 1 and the refinement
    subcells: jax.Array | None = None  # level 2: [H, W, 4] flagged sub-cells per quadrant; None at level 1
    coverage_lanes: int = 0  # level 2: cell lanes the coverage tests computed in the refinement
    beam_lanes: int = 0  # level 2: cell beams the thin-shadow tests computed in the refinement
    beams_untested: int = 0  # level 1: quadrants whose beam left its light cell, flagged without a test


def sas_frame(
    prep: Prepared,
    setting: SASSetting,
    config: SASConfig | None = None,
    flags_override=None,
    sub_override=None,
) -> SASFrame:
    """One SAS frame, stage by stage, with per-stage wall times (each stage waits for its result).

    The frame starts by binning the camera again (`jaxss.render.bin_camera`), so its time includes what a moving
    camera costs; ``times["static_camera"]`` is the frame less that binning.

    Args:
        prep: the prepared scene.
        setting: the SAS setting (its thresholds are traced inputs, its measure, jitter, seed and levels static).
        config: static settings beyond the setting (see `SASSetting.config`; None: the defaults).
        flags_override: [H, W, 4] flags to refine instead of the tests' (tests and timing of stages).
        sub_override: level 2: True / False refines every / no sub-cell of the flagged quadrants (see `refine`).

    Returns:
        The `SASFrame`.

    Raises:
        ParamError: `config` contradicts the setting.
    """
    config = setting.config(config)
    times = {}
    t = time.perf_counter()
    prep = bin_camera(prep)  # what a moving camera redoes each frame
    times["binning"] = time.perf_counter() - t
    t = time.perf_counter()
    p1 = jax.block_until_ready(pass1(prep, config))
    times["pass1"] = time.perf_counter() - t
    t = time.perf_counter()
    thresholds = setting.thresholds  # the traced inputs of the tests, on the device
    coverage = None
    if flags_override is None:
        coverage = quadrant_coverage(prep, p1, thresholds[2])  # nothing computed unless a coverage test is on
        flags, tests = jax.block_until_ready(flag_quadrants(p1, *thresholds, coverage, measure=config.measure))
    else:
        flags = jnp.asarray(flags_override)
        tests = flags[None]
    times["tests"] = time.perf_counter() - t
    t = time.perf_counter()
    comp = jax.block_until_ready(compact(prep, flags))
    times["compaction"] = time.perf_counter() - t
    t = time.perf_counter()
    gate = None if coverage is None else (coverage, p1.tri, p1.shadow_mask)
    refined = refine(prep, comp, config, thresholds, sub_override, gate)
    jax.block_until_ready(refined.blocks)
    times["refinement"] = time.perf_counter() - t
    t = time.perf_counter()
    lin, disp = jax.block_until_ready(blend(p1, refined.blocks))
    times["blend"] = time.perf_counter() - t
    times["frame"] = sum(times.values())
    times["static_camera"] = times["frame"] - times["binning"]
    status = int(p1.status) | refined.status
    w_drop = float(p1.dropped_weight) + refined.dropped_weight
    w1 = [int(round(float(x))) for x in p1.work]
    work = (w1[0] + refined.work[0], w1[1] + refined.work[1])
    untested = 0 if coverage is None else int(jnp.sum((coverage & BEAM_UNTESTED) > 0))
    return SASFrame(
        p1,
        flags,
        tests,
        comp,
        refined.rays,
        lin,
        disp,
        status,
        times,
        refined.iterations,
        refined.lanes,
        w_drop,
        work,
        refined.subcells,
        refined.coverage_lanes,
        refined.beam_lanes,
        untested,
    )


def render_sas(
    prep: Prepared,
    setting: SASSetting = SASSetting(),
    repeats: int = 5,
    config: SASConfig | None = None,
    flags_override=None,
    sub_override=None,
) -> RenderResult:
    """Render with selective and adaptive supersampling: a warm-up frame, then `repeats` timed frames.

    ``render_sas(prep, SASSetting(variant="features", tau=0.1), repeats=3)``; by name and keyword parameters,
    ``jaxss.sampling.render_method(prep, "sas", variant="features", tau=0.1, repeats=3)`` does the same.

    Args:
        prep: the prepared scene.
        setting: the SAS setting (`SASSetting`; the default one: the paper's `both` at the default threshold).
        repeats: timed frames after the warm-up (medians reported; 0: none, times are then NaN).
        config: static settings beyond the setting (capacities, shading); its measure, jitter, seed and levels
            must be their defaults or the setting's (see `SASSetting.config`).
        flags_override: [H, W, 4] flags to refine instead of the tests' (for tests and benchmarks).
        sub_override: level 2: True / False refines every / no sub-cell of the flagged quadrants.

    Returns:
        `RenderResult` with per-stage times, the flag and per-test maps, and the flagged fraction; its ``method``
        is `SASSetting.method_record`.

    Raises:
        ParamError: `config` contradicts the setting.
    """
    cfg = setting.config(config)
    t0 = time.perf_counter()
    out = sas_frame(prep, setting, cfg, flags_override, sub_override)
    first = time.perf_counter() - t0
    runs = [sas_frame(prep, setting, cfg, flags_override, sub_override).times for _ in range(repeats)]
    if runs:
        stage = {k: float(np.median([r[k] for r in runs])) for k in out.times}
        compile_s = max(0.0, first - stage["frame"])
    else:  # nothing timed: the warm-up frame holds compile time, so it is no frame time
        stage = {k: float("nan") for k in out.times}
        compile_s = first
    h, w = prep.height, prep.width
    flags = np.asarray(out.flags)
    n_flag = int(flags.sum())
    r1 = np.asarray(out.p1.rays)
    r2 = np.asarray(out.rays2)
    rays = {k: int(r1[i] + r2[i]) for i, k in enumerate(RAY_KINDS)}
    rays["total"] = sum(rays.values())
    sub = np.zeros(flags.shape, np.int32) if out.subcells is None else np.asarray(out.subcells)
    n_sub = int(sub.sum())
    if rays["primary"] != h * w + 4 * n_flag + 4 * n_sub:
        raise RuntimeError(
            f"SAS traced {rays['primary']} camera rays for {n_flag} flagged quadrants and {n_sub} sub-cells"
        )
    # camera rays per pixel by level: 1 centre ray, 4 per flagged quadrant, 4 per flagged sub-cell
    per_level = np.stack([np.ones((h, w), np.int32), 4 * flags.sum(axis=-1), 4 * sub.sum(axis=-1)])
    density = per_level.sum(axis=0).astype(np.int32)
    return RenderResult(
        method=setting.method_record(),
        linear=np.asarray(out.linear),
        image=np.asarray(out.display),
        rays=rays,
        rays_per_pixel=rays["primary"] / (h * w),
        density=density,
        compile_seconds=compile_s,
        run_seconds=stage["frame"],
        run_seconds_all=[r["frame"] for r in runs],
        stage_seconds=stage,
        status=int(out.status),
        maps={
            "flags": flags,
            "tests": np.asarray(out.tests),
            "obj": np.asarray(out.p1.obj),
            "level_density": per_level[: cfg.levels + 1],
            **({"subcells": sub} if cfg.levels == 2 else {}),
        },
        extra={
            "flagged_quadrants": n_flag,
            "flagged_subcells": n_sub,
            "levels": cfg.levels,
            "flagged_fraction": n_flag / (4 * h * w),
            "beams_untested": out.beams_untested,
            "refine_iterations": out.refine_iterations,
            "refine_lanes": out.refine_lanes,
            "lanes": {
                "pass1": pass1_lanes(prep),
                "refinement": out.refine_lanes,
                # squares the coverage tests tested against their tiles' items: every quadrant, then the cells
                "coverage": quadrant_coverage_lanes(prep, setting.enabled) + out.coverage_lanes,
                # footprint beams the thin-shadow tests tested against their lights' cells, per light
                "beams": quadrant_beam_lanes(prep, setting.enabled) + out.beam_lanes,
                "shadow_tests": out.work[0],
                "bvh_slots": out.work[1],
            },
            "dropped_branches": int(r1[4] + r2[4]),
            "dropped_weight_per_ray": out.dropped_weight / max(rays["primary"], 1),
        },
    )


def sas_frames(prep: Prepared, setting: SASSetting = SASSetting()):
    """A warm function that renders one SAS frame of this setting (binning included) and waits for it.

    Args:
        prep: the prepared scene.
        setting: the SAS setting.

    Returns:
        ``frame() -> SASFrame``; its stages are compiled (one frame was rendered) before it is returned.
    """
    config = setting.config()

    def frame():
        return sas_frame(prep, setting, config)

    frame()
    return frame
