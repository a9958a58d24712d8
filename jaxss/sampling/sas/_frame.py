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
registry's method (`render_sas`, with its parameter schema `SAS_PARAMS`). The package knows scenes only through
`jaxss.render.Prepared`, and nothing of metrics.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxss.render import RAY_KINDS, Prepared, RenderResult, bin_camera
from jaxss.sampling._params import Param, ParamError, parse_params
from jaxss.sampling.sas._blend import blend
from jaxss.sampling.sas._compact import Compacted, compact
from jaxss.sampling.sas._config import (
    DEFAULT_FOOTPRINT,
    DEFAULT_NORMAL_ANGLE_DEG,
    LEVELS,
    TESTS,
    VARIANTS,
    SASConfig,
    enabled_mask,
)
from jaxss.sampling.sas._measures import COLOR_MEASURES
from jaxss.sampling.sas._pass1 import Pass1, pass1, pass1_lanes
from jaxss.sampling.sas._quadrants import flag_quadrants
from jaxss.sampling.sas._refine import refine

SAS_PARAMS = (
    Param("variant", str, "both", "which quadrant tests run (see VARIANTS)", choices=tuple(VARIANTS)),
    Param("tau", float, None, "colour threshold of the measure (None: the measure's default)", low=0.0, nullable=True),
    Param("measure", str, "max_channel", "colour measure of the colour test", choices=tuple(COLOR_MEASURES)),
    Param(
        "normal_angle_deg",
        float,
        DEFAULT_NORMAL_ANGLE_DEG,
        "normal test: angle between neighbours, degrees",
        low=0.0,
        high=180.0,
    ),
    Param(
        "tests",
        tuple,
        None,
        "tests that replace the variant's (names from TESTS; None: the variant's)",
        choices=TESTS,
        nullable=True,
    ),
    Param(
        "footprint",
        float,
        DEFAULT_FOOTPRINT,
        "footprint test: flag a texture step between neighbours of more than this many checker squares or texels",
        low=0.0,
    ),
    Param("jitter", bool, False, "jitter the extra rays inside their cells (1/4 pixel; 1/8 at level 2)"),
    Param("seed", int, 0, "jitter seed (the 16-spp jittered sampler's keys; at level 2 the 64-spp one's)"),
    Param(
        "levels",
        int,
        1,
        "adaptive levels: 1 = the paper; 2 = the four samples of a refined quadrant are tested against each other "
        "and each failing 1/4-pixel cell gets four more rays (the 8 x 8 grid)",
        choices=LEVELS,
    ),
)


class SASFrame(NamedTuple):
    """One SAS frame, every stage's output, and each stage's wall time."""

    p1: Pass1
    flags: jax.Array  # [H, W, 4] bool
    tests: jax.Array  # [8, H, W, 4] bool, per test (or [1, H, W, 4]: the override)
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


def sas_frame(
    prep: Prepared,
    tau,
    normal_cos,
    enabled,
    config: SASConfig,
    flags_override=None,
    sub_override=None,
    footprint=DEFAULT_FOOTPRINT,
) -> SASFrame:
    """One SAS frame, stage by stage, with per-stage wall times (each stage waits for its result).

    The frame starts by binning the camera again (`jaxss.render.bin_camera`), so its time includes what a moving
    camera costs; ``times["static_camera"]`` is the frame less that binning.

    Args:
        prep: the prepared scene.
        tau: the colour threshold.
        normal_cos: the cosine of the normal-angle threshold.
        enabled: bool [8] over `TESTS`.
        config: static SAS settings.
        flags_override: [H, W, 4] flags to refine instead of the tests' (tests and timing of stages).
        sub_override: level 2: True / False refines every / no sub-cell of the flagged quadrants (see `refine`).
        footprint: the footprint test's threshold.

    Returns:
        The `SASFrame`.
    """
    times = {}
    t = time.perf_counter()
    prep = bin_camera(prep)  # what a moving camera redoes each frame
    times["binning"] = time.perf_counter() - t
    t = time.perf_counter()
    p1 = jax.block_until_ready(pass1(prep, config))
    times["pass1"] = time.perf_counter() - t
    t = time.perf_counter()
    if flags_override is None:
        flags, tests = jax.block_until_ready(
            flag_quadrants(
                p1,
                jnp.float32(tau),
                jnp.float32(normal_cos),
                jnp.asarray(enabled),
                jnp.float32(footprint),
                measure=config.measure,
            )
        )
    else:
        flags = jnp.asarray(flags_override)
        tests = flags[None]
    times["tests"] = time.perf_counter() - t
    t = time.perf_counter()
    comp = jax.block_until_ready(compact(prep, flags))
    times["compaction"] = time.perf_counter() - t
    t = time.perf_counter()
    refined = refine(prep, comp, config, (tau, normal_cos, enabled, footprint), sub_override)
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
    )


def method_record(
    variant, tau, measure, normal_angle_deg, enabled, jitter, seed, levels=1, footprint=DEFAULT_FOOTPRINT
) -> dict:
    """The `RenderResult.method` of an SAS setting: its parameters, `tau` resolved, the enabled tests by name.

    Args:
        variant, measure, normal_angle_deg, jitter, seed, levels, footprint: the setting's parameters.
        tau: the threshold used (the measure's default already filled in).
        enabled: bool [8] over `TESTS`.

    Returns:
        ``{"name": "sas", "variant", "tau", "measure", "normal_angle_deg", "tests", "jitter", "seed", "levels"}``,
        and ``footprint`` where the footprint test is enabled.
    """
    return {
        "name": "sas",
        "variant": variant,
        "tau": float(tau),
        "measure": measure,
        "normal_angle_deg": normal_angle_deg,
        "tests": [t for t, e in zip(TESTS, enabled, strict=True) if e],
        "jitter": jitter,
        "seed": seed,
        "levels": levels,
        **({"footprint": float(footprint)} if enabled[TESTS.index("footprint")] else {}),
    }


def render_sas(
    prep: Prepared,
    variant: str = "both",
    tau: float | None = None,
    measure: str = "max_channel",
    normal_angle_deg: float = DEFAULT_NORMAL_ANGLE_DEG,
    tests: tuple[str, ...] | None = None,
    footprint: float = DEFAULT_FOOTPRINT,
    jitter: bool = False,
    seed: int = 0,
    levels: int = 1,
    repeats: int = 5,
    config: SASConfig | None = None,
    flags_override=None,
    sub_override=None,
) -> RenderResult:
    """Render with selective and adaptive supersampling: a warm-up frame, then `repeats` timed frames.

    Args:
        prep: the prepared scene.
        variant, tau, measure, normal_angle_deg, tests, footprint, jitter, seed, levels: the method's parameters
            (`SAS_PARAMS`).
        repeats: timed frames after the warm-up (medians reported; 0: none, times are then NaN).
        config: static settings (capacities, shading) whose `measure`, `jitter`, `seed` and `levels` are used; giving
            one of those parameters too, off its default and different from the config's, is an error.
        flags_override: [H, W, 4] flags to refine instead of the tests' (for tests and benchmarks).
        sub_override: level 2: True / False refines every / no sub-cell of the flagged quadrants.

    Returns:
        `RenderResult` with per-stage times, the flag and per-test maps, and the flagged fraction.

    Raises:
        ParamError: a parameter of the wrong type or out of range, or one that contradicts `config`.
    """
    p, cfg, tau, enabled, normal_cos = _setting(
        variant, tau, measure, normal_angle_deg, tests, footprint, jitter, seed, levels, config
    )
    t0 = time.perf_counter()
    fp = p["footprint"]
    out = sas_frame(prep, tau, normal_cos, enabled, cfg, flags_override, sub_override, fp)
    first = time.perf_counter() - t0
    runs = [
        sas_frame(prep, tau, normal_cos, enabled, cfg, flags_override, sub_override, fp).times for _ in range(repeats)
    ]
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
        method=method_record(
            p["variant"],
            tau,
            cfg.measure,
            p["normal_angle_deg"],
            enabled,
            cfg.jitter,
            cfg.seed,
            cfg.levels,
            p["footprint"],
        ),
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
            "refine_iterations": out.refine_iterations,
            "refine_lanes": out.refine_lanes,
            "lanes": {
                "pass1": pass1_lanes(prep),
                "refinement": out.refine_lanes,
                "shadow_tests": out.work[0],
                "bvh_slots": out.work[1],
            },
            "dropped_branches": int(r1[4] + r2[4]),
            "dropped_weight_per_ray": out.dropped_weight / max(rays["primary"], 1),
        },
    )


def _setting(variant, tau, measure, normal_angle_deg, tests, footprint, jitter, seed, levels, config):
    """The parsed parameters of an SAS setting: (params, config, tau, enabled [8], cosine of the normal angle)."""
    given = dict(variant=variant, tau=tau, measure=measure, normal_angle_deg=normal_angle_deg, tests=tests)
    given.update(footprint=footprint, jitter=jitter, seed=seed, levels=levels)
    p = parse_params("sas", SAS_PARAMS, given)
    if config is not None:
        defaults = {q.name: q.default for q in SAS_PARAMS}
        for k in ("measure", "jitter", "seed", "levels"):
            if p[k] != defaults[k] and p[k] != getattr(config, k):
                raise ParamError(k, f"{p[k]!r} contradicts config.{k} = {getattr(config, k)!r}: give one of them")
    cfg = config or SASConfig(measure=p["measure"], jitter=p["jitter"], seed=p["seed"], levels=p["levels"])
    tau = COLOR_MEASURES[cfg.measure].default_tau if p["tau"] is None else p["tau"]
    enabled = enabled_mask(p["variant"], p["tests"])
    normal_cos = float(np.cos(np.radians(p["normal_angle_deg"])))
    return p, cfg, tau, enabled, normal_cos


def sas_frames(
    prep: Prepared,
    variant: str = "both",
    tau: float | None = None,
    measure: str = "max_channel",
    normal_angle_deg: float = DEFAULT_NORMAL_ANGLE_DEG,
    tests: tuple[str, ...] | None = None,
    footprint: float = DEFAULT_FOOTPRINT,
    jitter: bool = False,
    seed: int = 0,
    levels: int = 1,
):
    """A warm function that renders one SAS frame of this setting (binning included) and waits for it.

    Args:
        prep: the prepared scene.
        variant, tau, measure, normal_angle_deg, tests, footprint, jitter, seed, levels: the method's parameters
            (`SAS_PARAMS`).

    Returns:
        ``frame() -> SASFrame``; its stages are compiled (one frame was rendered) before it is returned.

    Raises:
        ParamError: a bad parameter.
    """
    p, cfg, tau, enabled, normal_cos = _setting(
        variant, tau, measure, normal_angle_deg, tests, footprint, jitter, seed, levels, None
    )

    def frame():
        return sas_frame(prep, tau, normal_cos, enabled, cfg, footprint=p["footprint"])

    frame()
    return frame
