"""Equal quality: uniform error curves, equivalent samples per pixel, and cost ratios against the best uniform.

A uniform sampler's error (1 - SSIM against the reference) falls with its samples per pixel; its curve
(`uniform_curve`) is read off a study's rows. A setting's *equivalent spp* is the uniform spp of the same error,
interpolated in log spp (`equivalent_spp`); the time and rays the uniform sampler needs for that error are
interpolated the same way, in log-log (`interpolate_cost`), and `equal_quality` sets them against the
setting's own: a time ratio above 1 means the setting is cheaper than the cheapest uniform sampler of its
quality. `headline` picks, at the quality of a uniform grid, the cheapest setting of a method under study (role
``adaptive``: SAS) and the cheapest baseline setting (role ``uniform`` or ``baseline``) that match it: the pair
whose ratio a report leads with (and a sweep times again, interleaved). Which methods are which, and the
parameter a curve runs along, come from the registry (`jaxss.sampling.Method.role`, `Method.cost`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from jaxss.study._jsonl import row_status_names
from jaxss.study._roles import cost_value, methods_in, of_role, target_rows

# A setting matches a target (a grid) when its error 1 - SSIM is at most this many times the target's.
MATCH_RATIO = 1.1
TARGET_SPP = (9, 16, 64)  # the grids whose quality the headline ratios are taken at (64: SAS with two levels)
# The roles of the baselines a headline setting is set against: the uniform samplers (grid, jittered), and the
# other samplers (the grid that filters its textures, and any method registered with that role)
BASELINE_ROLES = ("uniform", "baseline")


def match_threshold(target_ssim: float, ratio: float = MATCH_RATIO) -> float:
    """The lowest SSIM that matches a target of SSIM `target_ssim`: 1 - SSIM at most `ratio` times the target's."""
    return 1.0 - ratio * (1.0 - float(target_ssim))


def cheapest_match(rows: list[dict], target_ssim: float, ratio: float = MATCH_RATIO) -> dict | None:
    """The fastest of `rows` whose 1 - SSIM is at most `ratio` times that of SSIM `target_ssim`, or None."""
    limit = match_threshold(target_ssim, ratio)
    return min((r for r in rows if r["ssim"] >= limit), key=lambda r: r["run_seconds"], default=None)


class Curve(NamedTuple):
    """The error curve of one uniform sampler in one scene: arrays [K] in ascending cost.

    Attributes:
        spp: the values of the sampler's cost parameter (`jaxss.sampling.Method.cost`; samples per pixel for
            the grid and the jittered sampler).
        error: 1 - SSIM against the reference.
        seconds: time per frame (the sweep's median).
        rays: camera rays per pixel.
        all_rays: rays of every kind per pixel (camera, shadow, reflection, refraction).
        method: the sampler's name.
    """

    spp: np.ndarray
    error: np.ndarray
    seconds: np.ndarray
    rays: np.ndarray
    all_rays: np.ndarray
    method: str = "grid"


def all_rays_per_pixel(row: dict) -> float:
    """Rays of every kind per pixel of a row (camera rays only when the row has no ray counts)."""
    rays = row.get("rays") or {}
    n = row["run"]["width"] * row["run"]["height"]
    return float(rays["total"]) / n if "total" in rays else float(row["rays_per_pixel"])


def uniform_curve(rows: list[dict], method: str = "grid") -> Curve:
    """The error curve of uniform sampler `method` in `rows` (one scene and size), along its cost parameter.

    Rows of one cost value that differ only in their seed (a jittered sampler over several seeds) are averaged: error,
    time and rays are their means.

    Args:
        rows: result rows of one scene and size (current rows only: a sweep moves the others aside).
        method: the uniform sampler.

    Raises:
        ValueError: a row's SSIM or time is not a finite number (a NaN must never enter a curve).
    """
    pts: dict[int, list[dict]] = {}
    for r in rows:
        v = cost_value(r) if r["run"]["method"] == method else None
        if v is not None:
            for k in ("ssim", "run_seconds"):
                if not isinstance(r.get(k), (int, float)) or not np.isfinite(r[k]):
                    raise ValueError(f"row {r.get('hash')} ({method} at {v}): {k} is {r.get(k)!r}")
            pts.setdefault(v, []).append(r)
    ks = sorted(pts)

    def col(f):
        return np.array([np.mean([f(r) for r in pts[k]]) for k in ks], float)

    return Curve(
        np.array(ks, float),
        col(lambda r: 1.0 - float(r["ssim"])),
        col(lambda r: float(r["run_seconds"])),
        col(lambda r: float(r["rays_per_pixel"])),
        col(all_rays_per_pixel),
        method,
    )


def _crossing(error: float, curve):
    """(segment end i, fraction f in log spp) where `curve` first falls to `error`; ("<", 0) / (">", K-1) outside.

    Raises:
        ValueError: `error` or a point of the curve is not finite (NaN compares false with everything, so it would
            read as better than every point: "> 64" spp).
    """
    spp, err = np.asarray(curve[0], float), np.asarray(curve[1], float)
    if not np.isfinite(error) or not np.all(np.isfinite(err)):
        raise ValueError(f"equivalent spp of a non-finite error: error {error!r}, curve errors {err.tolist()}")
    if len(spp) == 0:
        return None, None
    if error >= err[0]:
        return (0, 1.0) if error == err[0] else ("<", 0)
    for i in range(1, len(spp)):
        if err[i] <= error:
            return i, (err[i - 1] - error) / (err[i - 1] - err[i])
    return ">", len(spp) - 1


def _log_interp(values, i: int, f: float) -> float:
    v = np.asarray(values, float)
    if i == 0:
        return float(v[0])
    return float(np.exp(np.log(v[i - 1]) + f * (np.log(v[i]) - np.log(v[i - 1]))))


def equivalent_spp(error: float, curve) -> tuple[float | None, str]:
    """The uniform sampler's spp whose error equals `error`: interpolated in log spp along `curve`.

    Args:
        error: a setting's 1 - SSIM.
        curve: a `Curve` (or any (spp [K] ascending, errors [K], ...)); the first crossing of `error` counts.

    Returns:
        (spp, text): the interpolated spp and its text ("9.6"), or (None, "< 1") above the curve's first
        error and (None, "> 64") below all of them (with the curve's own end points); (None, "-") without a
        curve.
    """
    i, f = _crossing(error, curve)
    spp = np.asarray(curve[0], float)
    if i is None:
        return None, "-"
    if i == "<":
        return None, f"< {spp[0]:.0f}"
    if i == ">":
        return None, f"> {spp[-1]:.0f}"
    if i == 0:
        return float(spp[0]), f"{spp[0]:.0f}"
    v = _log_interp(spp, i, f)
    return v, f"{v:.1f}"


def interpolate_cost(error: float, curve: Curve) -> dict | None:
    """What uniform sampler `curve` needs for error `error`: spp, seconds, camera and all rays per pixel.

    Each is interpolated in log-log between the two measured settings that bracket `error` (at the same
    fraction of log spp as `equivalent_spp`).

    Args:
        error: the 1 - SSIM to reach.
        curve: the sampler's `Curve`.

    Returns:
        ``{"spp", "seconds", "rays", "all_rays", "bound"}``; outside the curve the end point's numbers with
        ``bound`` ``"<"`` (the sampler needs less than its cheapest point: worse than 1 spp) or ``">"`` (more
        than its dearest point), else ``bound`` None. None without a curve.
    """
    i, f = _crossing(error, curve)
    if i is None:
        return None
    bound = i if i in ("<", ">") else None
    j, g = (0, 1.0) if i == "<" else (len(curve.spp) - 1, 1.0) if i == ">" else (i, f)
    out = {k: _log_interp(getattr(curve, k), j, g) for k in ("spp", "seconds", "rays", "all_rays")}
    out["bound"] = bound
    return out


def equal_quality(row: dict, curves: list[Curve]) -> dict:
    """A setting against the cheapest uniform sampler of its quality (`interpolate_cost` on each curve).

    Args:
        row: a result row (``ssim``, ``run_seconds``, ``rays_per_pixel``, ``rays``).
        curves: the scene's uniform curves.

    Returns:
        ``{"equivalent_spp": {method: [spp or None, text]}, "uniform": {method: cost}, "best": method or
        None, "time_ratio", "ray_ratio", "all_ray_ratio", "bound"}``: the ratios are the best uniform
        sampler's (least seconds among those whose curve reaches the error) over the setting's, so > 1 means
        the setting is cheaper; with no curve reaching the error, the dearest end point stands in and
        ``bound`` is ``">"`` (each ratio is then a lower bound) or ``"<"``.
    """
    err = 1.0 - float(row["ssim"])
    eq = {c.method: list(equivalent_spp(err, c)) for c in curves if len(c.spp)}
    costs = {c.method: interpolate_cost(err, c) for c in curves if len(c.spp)}
    inside = {m: c for m, c in costs.items() if c["bound"] is None}
    pool = inside or costs
    out = {"equivalent_spp": eq, "uniform": costs, "best": None, "time_ratio": None, "ray_ratio": None}
    out.update(all_ray_ratio=None, bound=None)
    if not pool:
        return out
    best = min(pool, key=lambda m: pool[m]["seconds"])
    c = pool[best]
    out.update(best=best, bound=c["bound"])
    out["time_ratio"] = c["seconds"] / row["run_seconds"] if row["run_seconds"] > 0 else None
    out["ray_ratio"] = c["rays"] / row["rays_per_pixel"]
    out["all_ray_ratio"] = c["all_rays"] / all_rays_per_pixel(row)
    return out


def scene_curves(rows: list[dict]) -> list[Curve]:
    """The curves of the uniform methods (role ``uniform``) found in `rows` of one scene and size."""
    return [c for c in (uniform_curve(rows, m) for m in methods_in(rows, "uniform")) if len(c.spp)]


def annotate(rows: list[dict]) -> None:
    """Give every one of `rows` (in place) its `equal_quality` record against its own scene's uniform curves.

    Args:
        rows: result rows of any scenes and sizes; each is set against the curves of its own scene and size,
            drawn from the rows whose status is clear only.
    """
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        run = r["run"]
        groups.setdefault((run["scene"], run["width"], run["height"]), []).append(r)
    for rs in groups.values():
        curves = scene_curves([r for r in rs if not row_status_names(r)])  # no curve point from a flagged run
        for r in rs:
            r["equal_quality"] = equal_quality(r, curves)


def headline(rows: list[dict], ratio: float, spp: int) -> dict | None:
    """At the quality of the `spp` grid: the cheapest matching setting of a method under study and the cheapest
    matching baseline.

    A setting matches when its 1 - SSIM is at most `ratio` times the grid's; cheapest is least sweep time. The
    candidates are the settings of the methods of role ``adaptive`` (SAS); the baselines those of the roles in
    `BASELINE_ROLES` (the uniform samplers, the grid with filtered textures, any other registered sampler). Rows
    whose status has a bit set (`row_status_names`) are no candidates, nor the target.

    Args:
        rows: result rows of one scene and resolution.
        ratio: the matching rule's factor (`MATCH_RATIO`).
        spp: the grid whose quality is the target.

    Returns:
        ``{"target": grid row, "error": the largest matching error, "adaptive": the cheapest matching row of a
        method under study or None, "baseline": the cheapest matching baseline row or None}``, or None without
        that grid row.
    """
    rows = [r for r in rows if not row_status_names(r)]  # a run with a status bit set is no candidate
    grid = target_rows(rows, spp)
    if not grid:
        return None
    target = grid[0]["ssim"]
    return {
        "target": grid[0],
        "error": 1.0 - match_threshold(target, ratio),
        "adaptive": cheapest_match(of_role(rows, "adaptive"), target, ratio),
        "baseline": cheapest_match(of_role(rows, *BASELINE_ROLES), target, ratio),
    }
