"""SAS budget modes: the smallest threshold within a rays-per-pixel or a time-per-frame budget."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jaxss.io import Progress
from jaxss.render import Prepared
from jaxss.sampling.sas._compact import compact
from jaxss.sampling.sas._config import QUADS_PER_BLOCK
from jaxss.sampling.sas._coverage import quadrant_coverage
from jaxss.sampling.sas._frame import render_sas
from jaxss.sampling.sas._measures import COLOR_MEASURES
from jaxss.sampling.sas._pass1 import pass1
from jaxss.sampling.sas._quadrants import flag_quadrants, subcell_flags
from jaxss.sampling.sas._refine import level1_samples
from jaxss.sampling.sas._setting import SASSetting


class RayBudget(NamedTuple):
    """The answer of `budget_threshold`.

    Attributes:
        tau: the smallest threshold found within the budget (the largest useful one when unreachable).
        rays_per_pixel: the camera rays per pixel a real run at `tau` traces.
        reachable: whether any threshold fits the budget.
        floor: rays per pixel at the largest useful threshold (what the tau-independent tests flag).
        status: `jaxss.trace.Status` bits of the rays the flags were counted from (pass 1; at level 2 also level 1).
    """

    tau: float
    rays_per_pixel: float
    reachable: bool
    floor: float
    status: int = 0


class TimeRun(NamedTuple):
    """One real run of the time-budget search: threshold, flagged tile blocks, measured seconds per frame."""

    tau: float
    blocks: int
    seconds: float


class TimeBudget(NamedTuple):
    """The answer of `budget_threshold_time`.

    Attributes:
        tau: the smallest measured threshold within the budget (the largest useful one when unreachable).
        seconds: its measured time per frame.
        predicted_seconds: what the fitted line predicted for it.
        reachable: whether any threshold fits the budget.
        runs: every real run the search made, in order.
        status: `jaxss.trace.Status` bits of the rays the flags were counted from (pass 1; at level 2 also level 1).
    """

    tau: float
    seconds: float
    predicted_seconds: float
    reachable: bool
    runs: list[TimeRun]
    status: int = 0


def _counter(prep, setting: SASSetting):
    """Pass 1 once (and at level 2 the level-1 rays of every quadrant, once, with their records).

    Returns (tau -> (flagged quadrants, flagged sub-cells, refinement blocks of 16 items), the status bits of
    the rays traced for it): the quadrant and sub-cell tests only, no candidate threshold traces a ray. The
    setting's own tau plays no part.
    """
    _, ncos, enabled, fp = setting.thresholds
    measure, levels = setting.measure, setting.levels
    config = setting.config()  # level 2: jitter and seed move the level-1 samples the cell tests compare
    p1 = pass1(prep, config)
    cov1 = quadrant_coverage(prep, p1, enabled)
    status = int(p1.status)
    if levels == 2:
        h, w = prep.height, prep.width
        all_quads = compact(prep, jnp.ones((h, w, 4), bool))
        quads, (rgb4, feat, cov2), st = level1_samples(prep, all_quads, config, (cov1, p1.tri, p1.shadow_mask))
        status |= st
        q = quads.reshape(-1)

    def count(tau):
        flags = flag_quadrants(p1, jnp.float32(tau), ncos, enabled, fp, cov1, measure=measure)[0]
        comp = compact(prep, flags)
        n1, blocks = int(comp.n_flagged), int(comp.n_blocks)
        if levels == 1:
            return n1, 0, blocks
        chosen = (q >= 0) & flags.reshape(-1)[jnp.maximum(q, 0)]
        f2 = subcell_flags(rgb4, feat, p1.textures, jnp.float32(tau), ncos, enabled, fp, cov2, measure=measure)[0]
        f2 = f2 & chosen[:, None]
        n2 = int(jnp.sum(f2))
        return n1, n2, blocks + -(-n2 // QUADS_PER_BLOCK)

    return count, status


def budget_threshold(
    prep: Prepared,
    rays_per_pixel: float,
    setting: SASSetting = SASSetting(),
    tau_max: float | None = None,
    iterations: int = 40,
) -> RayBudget:
    """The smallest threshold tau whose SAS frame stays within `rays_per_pixel` camera rays per pixel.

    Flags are cheap to count: pass 1 runs once, then a bisection over tau runs only the quadrant tests (no
    candidate threshold traces a ray). At level 2 the level-1 rays of every quadrant are traced once too (the
    16-spp grid's worth), and the sub-cell tests run on their records. Rays per pixel fall as tau grows (the
    colour test is monotone); the tests that do not depend on tau set a floor.

    Args:
        prep: the prepared scene.
        rays_per_pixel: the budget of camera rays per pixel (>= 1).
        setting: the SAS setting whose threshold is searched (its own tau plays no part; at level 2 its jitter
            and seed move the level-1 samples the cell tests compare).
        tau_max: the upper end of the search (default: the measure's `tau_max`).
        iterations: bisection steps.

    Returns:
        `RayBudget`.

    Raises:
        ValueError: a budget below 1 ray per pixel.
    """
    if not rays_per_pixel >= 1.0:
        raise ValueError(f"rays_per_pixel: the budget must be at least 1 (the centre rays), got {rays_per_pixel!r}")
    count, status = _counter(prep, setting)
    n_pix = prep.width * prep.height

    def rpp(tau):
        n1, n2, _ = count(tau)
        return 1.0 + 4.0 * (n1 + n2) / n_pix

    hi = tau_max if tau_max is not None else COLOR_MEASURES[setting.measure].tau_max
    floor = rpp(hi)
    if floor > rays_per_pixel:
        return RayBudget(hi, floor, False, floor, status)
    lo_rpp = rpp(0.0)
    if lo_rpp <= rays_per_pixel:
        return RayBudget(0.0, lo_rpp, True, floor, status)
    lo = 0.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if rpp(mid) <= rays_per_pixel:
            hi = mid
        else:
            lo = mid
    return RayBudget(hi, rpp(hi), True, floor, status)


def budget_threshold_time(
    prep: Prepared,
    seconds_per_frame: float,
    setting: SASSetting = SASSetting(),
    repeats: int = 3,
    rounds: int = 4,
    tau_max: float | None = None,
    timer=None,
    progress: bool = False,
) -> TimeBudget:
    """The smallest threshold tau whose SAS frame time stays within `seconds_per_frame`.

    Times are not predictable from flags alone, so they come from real adaptive runs; flags still need no
    tracing. The frame time is modelled as a line in the number of flagged tile blocks (the refinement's
    cost; at level 2, the blocks of both levels), fitted to real runs: one at the largest threshold (the
    floor), one half-way in blocks. A bisection over tau then finds the smallest threshold whose block count
    the line puts within the budget, and a real run checks it; a run over the budget becomes one more point of
    the fit and the search repeats, at most `rounds` times.

    Args:
        prep: the prepared scene.
        seconds_per_frame: the budget (> 0).
        setting: the SAS setting whose threshold is searched (its own tau plays no part); each real run is
            this setting at a candidate tau.
        repeats: timed frames of each real run (median).
        rounds: at most this many fitted guesses after the first two runs.
        tau_max: the upper end of the search (default: the measure's `tau_max`).
        timer: `timer(tau) -> seconds` replaces the real run (for tests).
        progress: show each real run on stderr (`jaxss.io.Progress`).

    Returns:
        `TimeBudget`; its `seconds` are measured, never predicted.

    Raises:
        ValueError: a budget that is not a positive time, `repeats` < 1 (no timed frame), or `rounds` < 1.
    """
    if not seconds_per_frame > 0:
        raise ValueError(f"seconds_per_frame: the budget must be a positive time, got {seconds_per_frame!r}")
    if repeats < 1 and timer is None:
        raise ValueError(f"repeats: the search needs timed frames (at least 1), got {repeats!r}")
    if rounds < 1:
        raise ValueError(f"rounds: at least one search round is needed, got {rounds!r}")
    count, status = _counter(prep, setting)

    def blocks(tau):
        return count(tau)[2]

    if timer is None:

        def timer(tau):
            return render_sas(prep, dataclasses.replace(setting, tau=tau), repeats).run_seconds

    bar = Progress(f"time budget {seconds_per_frame:g} s", total=2 + rounds, unit="run", enabled=progress)

    def run(tau):
        """One real run (or the test's timer), shown."""
        seconds = timer(tau)
        bar.step(note=f"tau {tau:.4g}: {seconds:.4f} s per frame")
        return seconds

    hi = tau_max if tau_max is not None else COLOR_MEASURES[setting.measure].tau_max
    runs = [TimeRun(hi, blocks(hi), run(hi))]
    if runs[0].seconds > seconds_per_frame:
        bar.close()
        return TimeBudget(hi, runs[0].seconds, runs[0].seconds, False, runs, status)
    b0 = blocks(0.0)

    def smallest_tau(max_blocks):
        """Smallest tau (by bisection) with at most `max_blocks` flagged blocks."""
        if b0 <= max_blocks:
            return 0.0
        lo, up = 0.0, hi
        for _ in range(30):
            mid = 0.5 * (lo + up)
            lo, up = (lo, mid) if blocks(mid) <= max_blocks else (mid, up)
        return up

    if b0 > runs[0].blocks:
        mid = smallest_tau(0.5 * (runs[0].blocks + b0))
        runs.append(TimeRun(mid, blocks(mid), run(mid)))
    for _ in range(rounds):
        b = np.array([r.blocks for r in runs], float)
        t = np.array([r.seconds for r in runs], float)
        if np.ptp(b) > 0:
            slope, icpt = np.polyfit(b, t, 1)
            slope = max(slope, 1e-12)
        else:
            slope, icpt = 1e-12, t.mean()
        tau = smallest_tau((seconds_per_frame - icpt) / slope)
        if any(r.tau == tau for r in runs):  # measured already
            break
        runs.append(TimeRun(tau, blocks(tau), run(tau)))
        if runs[-1].seconds <= seconds_per_frame:
            break
    # the smallest measured threshold within the budget (the floor is, so there is one)
    best = min((r for r in runs if r.seconds <= seconds_per_frame), key=lambda r: r.tau)
    bar.close()
    return TimeBudget(best.tau, best.seconds, float(icpt + slope * best.blocks), True, runs, status)
