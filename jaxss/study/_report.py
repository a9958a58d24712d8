"""What accuracy costs in time: figures and a Markdown report drawn from a sweep's result rows.

`write_report(results)` reads `results.jsonl` (see `jaxss.study`) and writes, per scene:
  - SSIM against time per frame and against rays per pixel, with a series per method (each baseline, and each
    SAS variant over its thresholds) and the Pareto front (no other run is both faster and better);
  - the reference, the cheapest image of a method under study (SAS) that matches the 16-spp grid, its flag
    and density maps, and error maps against the reference for it and for the 1- and 16-spp grids;
  - a table of the cheapest setting of each series of the methods under study that matches the 16-spp grid
    (its 1 - SSIM at most `ratio` (1.1) times the grid's), with its rays, time and speed-up.
What a method is (a uniform baseline that makes a curve, another baseline, a method under study) comes from
its registry entry (`jaxss.sampling.Method.role`), never from its name.
All numbers come from the rows; nothing is rendered. Figures and the report are written atomically.
"""

from __future__ import annotations

import json
from pathlib import Path

from jaxss.io import atomic
from jaxss.sampling import METHODS
from jaxss.study._equal import TARGET_SPP, annotate, headline
from jaxss.study._jsonl import FAILED, STALE, count_stale, read_failures
from jaxss.study._plots import plot_error_time, plot_maps, plot_tradeoff
from jaxss.study._retime import TIMINGS
from jaxss.study._roles import cost_value, methods_in, of_role
from jaxss.study._rows import (
    MATCH_RATIO,
    ReportError,
    _rows,
    cheapest_matches,
    default_rows,
    label,
    pareto,
    row_status,
    scene_stem,
    series_key,
    split_status,
)


def _n_pixels(r):
    return r["run"]["width"] * r["run"]["height"]


def _ratio_text(eq, key):
    v = eq.get(key)
    if v is None:
        return "-"
    return {">": "> ", "<": "< "}.get(eq.get("bound"), "") + f"{v:.2f}x"


def _eq_head(curves, what: str) -> str:
    """The equivalent-value columns: one per uniform method with a curve (``grid-eq. spp | jittered-eq. spp``)."""
    return "".join(f" {m}-{what} {_cost_name(m)} |" for m in curves)


def _cost_name(method: str) -> str:
    m = METHODS.get(method)
    return m.cost if m is not None and m.cost else "spp"


def _table_head(curves):
    cols = 10 + len(curves)
    return [
        "| setting | camera rays/px | all rays/px | s/frame | 1 - SSIM | SSIM |" + _eq_head(curves, "eq.")
        + " cheapest uniform of equal quality | time ratio | camera-ray ratio | all-ray ratio |",
        "|" + "---|" * cols,
    ]  # fmt: skip


def _metrics_row(r):
    def f(k, fmt):
        v = r.get(k)
        return format(v, fmt) if isinstance(v, (int, float)) else "-"

    return (
        f"| {label(r['run'])} | {1 - r['ssim']:.5f} | {f('psnr', '.2f')} | {f('ssim_edges', '.4f')} "
        f"| {f('psnr_edges', '.2f')} | {f('flip', '.4f')} |"
    )


def _table_row(r, curves):
    eq = r["equal_quality"]
    spp = eq["equivalent_spp"]
    best = eq.get("best")
    u = eq["uniform"].get(best) if best else None
    uni = f"{best} at {u['spp']:.1f} {_cost_name(best)}, {u['seconds']:.4f} s" if u else "-"
    tot = r.get("rays", {}).get("total")
    allr = f"{tot / _n_pixels(r):.2f}" if tot is not None else "-"
    eqs = "".join(f" {spp.get(m, [None, '-'])[1]} |" for m in curves)
    return (
        f"| {label(r['run'])} | {r['rays_per_pixel']:.2f} | {allr} | {r['run_seconds']:.4f} | {1 - r['ssim']:.5f} "
        f"| {r['ssim']:.4f} |{eqs} {uni} "
        f"| {_ratio_text(eq, 'time_ratio')} | {_ratio_text(eq, 'ray_ratio')} | {_ratio_text(eq, 'all_ray_ratio')} |"
    )


_WORK = ("shadow_tests", "bvh_slots")  # lane counts that are not camera-ray lanes


def lane_lines(rows: list[dict]) -> list[str]:
    """A table of the work each setting computed per frame beside the rays it traced (padding included)."""
    out = [
        "Work computed per frame beside the rays traced (fixed shapes, padding included): camera-ray lanes by "
        "stage against camera rays; the shadow bundles' ray-triangle tests against shadow rays; the slots of the "
        "fixed-shape BVH queries (reflection, refraction, and shadow rays on the BVH path) against those rays:",
        "",
        "| setting | camera lanes by stage | camera lanes per camera ray | shadow tests per shadow ray "
        "| BVH slots | reflection + refraction rays |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lanes = r.get("lanes")
        if not isinstance(lanes, dict) or not r.get("rays"):
            continue
        cam = {k: v for k, v in lanes.items() if k not in _WORK}
        rays = r["rays"]
        by = ", ".join(f"{k} {v}" for k, v in cam.items())
        per_shadow = (
            f"{lanes['shadow_tests'] / rays['shadow']:.1f}" if "shadow_tests" in lanes and rays["shadow"] else "-"
        )
        out.append(
            f"| {label(r['run'])} | {by} | {sum(cam.values()) / max(rays['primary'], 1):.3f} | {per_shadow} "
            f"| {lanes.get('bvh_slots', '-')} | {rays['reflection'] + rays['refraction']} |"
        )
    return out if len(out) > 4 else []


def read_timings(base: Path) -> tuple[dict, list[str]]:
    """The interleaved retimings of a study folder (``timings.json``), and any problem reading it."""
    path = Path(base) / TIMINGS
    if not path.exists():
        return {}, []
    try:
        data = json.loads(path.read_text())
        if not isinstance(data, dict):
            raise ValueError("not a mapping")
        return data, []
    except (json.JSONDecodeError, ValueError) as exc:
        return {}, [f"{path}: unreadable ({exc}); headline times are the sweep's"]


def headline_pairs(rows: list[dict], ratio: float, timings: dict) -> list[dict]:
    """Per target grid (`TARGET_SPP`): the cheapest matching settings under study and baseline, and their ratios.

    The times are the interleaved retiming's (`timings`, keyed by scene and row hash) where one was made for
    both rows, else the sweep's (and the record says so).

    Args:
        rows: result rows of one scene and resolution, annotated.
        ratio: the matching rule's factor.
        timings: this scene's entry of ``timings.json`` ({row hash: `Timing` record}), or {}.

    Returns:
        One dict per target: ``spp``, ``target``, ``adaptive``, ``baseline`` (rows or None), and when both
        exist ``adaptive_time``, ``baseline_time`` (`Timing` records), ``time_ratio`` (baseline median over the
        method's median),
        ``time_range`` (q25 / q75 ratio bounds), ``ray_ratio``, ``all_ray_ratio`` and ``timed``.
    """
    out = []
    for spp in TARGET_SPP:
        h = headline(rows, ratio, spp)
        if h is None:
            continue
        item = {"spp": spp, **h}
        s, u = h["adaptive"], h["baseline"]
        if s is not None and u is not None:
            ts, tu = timings.get(s["hash"]), timings.get(u["hash"])
            if ts is None or tu is None:
                ts = {"median": s["run_seconds"], "q25": s["run_seconds"], "q75": s["run_seconds"], "how": "sweep"}
                tu = {"median": u["run_seconds"], "q25": u["run_seconds"], "q75": u["run_seconds"], "how": "sweep"}
                item["timed"] = "sweep medians (not retimed)"
            else:
                item["timed"] = ts["how"]
            item.update(adaptive_time=ts, baseline_time=tu)
            item["time_ratio"] = tu["median"] / ts["median"]
            item["time_range"] = (tu["q25"] / ts["q75"], tu["q75"] / ts["q25"])
            item["ray_ratio"] = u["rays_per_pixel"] / s["rays_per_pixel"]
            item["all_ray_ratio"] = u["rays"]["total"] / s["rays"]["total"] if "total" in u.get("rays", {}) else None
        out.append(item)
    return out


def summary_lines(by_scene: dict, ratio: float, timings: dict) -> list[str]:
    """The report's leading tables: the equivalent spp of each method's highlighted settings
    (`jaxss.sampling.Method.highlights`: SAS at its default setting first), and the equal-quality ratios."""
    curves = methods_in([r for rs in by_scene.values() for r in rs], "uniform")
    lines = [
        "## Summary",
        "",
        "SAS at its default setting (the paper's: both tests, the max-channel measure's default tau): the uniform "
        "spp of equal 1 - SSIM, interpolated in log spp along each uniform curve. Beside it, where the rows have "
        "them, the other settings the methods highlight: for SAS the footprint test (variant `footprint`), two "
        "adaptive levels and the coverage tests at two levels (variants `coverage` and `features_coverage`, and "
        "`coverage_shadows` with the thin-shadow tests) at their defaults, and the grid that filters its textures "
        "at 1 spp.",
        "",
        "| scene | size | setting | 1 - SSIM | camera rays/px |" + _eq_head(curves, "equivalent"),
        "|" + "---|" * (5 + len(curves)),
    ]
    for (scene, w, h), rs in by_scene.items():
        for name, d in default_rows(rs):
            if d is None:
                empty = " |" * (2 + len(curves))
                lines.append(f"| {scene_stem(scene)} | {w}x{h} | {name}: no default-setting run |{empty}")
                continue
            eq = d["equal_quality"]["equivalent_spp"]
            lines.append(
                f"| {scene_stem(scene)} | {w}x{h} | {name} | {1 - d['ssim']:.5f} | {d['rays_per_pixel']:.2f} |"
                + "".join(f" {eq.get(m, [None, '-'])[1]} |" for m in curves)
            )
    lines += [
        "",
        f"At the quality of the 9-, 16- and 64-spp grids (1 - SSIM at most {ratio}x the grid's): the cheapest SAS "
        "setting against the cheapest baseline (grid, jittered or filtered textures, any spp) of that quality. "
        "Ratios are the baseline's cost over SAS's (above 1: SAS is cheaper); the time ratio is of medians, with the "
        "range from the quartiles (baseline q25 / SAS q75 to baseline q75 / SAS q25).",
        "",
        "| scene | size | quality of | SAS setting | baseline setting | SAS s/frame | baseline s/frame | time ratio "
        "| camera-ray ratio | all-ray ratio | timed |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (scene, w, h), rs in by_scene.items():
        for item in headline_pairs(rs, ratio, timings.get(f"{scene} {w}x{h}", {}).get("settings", {})):
            what = f"grid {item['spp']} spp"
            if item["adaptive"] is None:
                uni = label(item["baseline"]["run"]) if item["baseline"] else "-"
                lines.append(f"| {scene_stem(scene)} | {w}x{h} | {what} | none matches | {uni} | | | | | | |")
                continue
            ar = item["all_ray_ratio"]
            lo, hi = item["time_range"]
            lines.append(
                f"| {scene_stem(scene)} | {w}x{h} | {what} | {label(item['adaptive']['run'])} "
                f"| {label(item['baseline']['run'])} "
                f"| {item['adaptive_time']['median']:.4f} | {item['baseline_time']['median']:.4f} "
                f"| {item['time_ratio']:.2f}x ({lo:.2f}-{hi:.2f}) | {item['ray_ratio']:.2f}x "
                f"| {'-' if ar is None else f'{ar:.2f}x'} | {item['timed']} |"
            )
    return lines


def write_report(results, out_dir=None, ratio: float = MATCH_RATIO) -> Path:
    """Write `report.md` and its figures for the rows in `results` (a results.jsonl or its folder).

    Rows without the run, SSIM, time or rays, or without a measured time, are skipped and listed in the report.
    The report leads with SAS's equivalent spp at its default setting and the equal-quality ratios at the 9-
    and 16-spp grids' quality, timed interleaved where the sweep retimed them (``timings.json``).

    Args:
        results: a results.jsonl file, or the folder that holds one.
        out_dir: the output folder (default: ``report`` beside the results file).
        ratio: a setting matches a grid when its 1 - SSIM is at most `ratio` times the grid's.

    Returns:
        The path of the written `report.md`; per scene and resolution the figures ``<scene>_<W>x<H>_tradeoff.png``,
        ``<scene>_<W>x<H>_fronts.png`` and ``<scene>_<W>x<H>_maps.png`` (when there is a panel) lie beside it.

    Raises:
        ReportError: the results file does not exist, or it holds no usable rows, or they are a motion study's.
    """
    results = Path(results)
    base = results if results.is_dir() else results.parent
    if (base / "scenes.json").exists():
        raise ReportError(
            f"{base}: a motion study's rows (scenes.json beside them): its sweep writes its report; `jaxss sweep` "
            "on its config again rewrites it from the rows without rendering"
        )
    every, problems = _rows(results)
    rows, bad = split_status(every)  # rows with a status bit set stay out of curves, fronts, matches and ratios
    annotate(rows)
    timings, tproblems = read_timings(base)
    problems += tproblems
    out = Path(out_dir) if out_dir is not None else base / "report"
    by_scene: dict[tuple, list[dict]] = {}
    for r in rows:
        by_scene.setdefault((r["run"]["scene"], r["run"]["width"], r["run"]["height"]), []).append(r)
    provenance = sorted({f"{r.get('device')} | JAX {r.get('jax')} | commit {r.get('commit')}" for r in every})
    studies = sorted({r["run"].get("study", "?") + (" (smoke)" if r["run"].get("smoke") else "") for r in every})
    frames = sorted({len(r.get("run_seconds_all") or []) or r["run"].get("repeats") for r in every})
    lines = [
        f"# What accuracy costs in time: {', '.join(studies)}",
        "",
        f"{len(every)} runs from `{results}`. Measured on: " + "; ".join(provenance) + ".",
        "",
    ]
    if len(provenance) > 1:
        lines += ["**These rows come from more than one code version or machine (listed above).**", ""]
    lines += [
        "Error is 1 - SSIM against each scene's jittered reference. A setting *matches* a grid when its error is "
        f"at most {ratio}x the grid's. Every frame time includes the camera's binning (what a moving camera "
        "redoes); rows' times are the sweep's median of "
        f"{', '.join(str(f) for f in frames)} frame(s) after a warm-up, each setting timed alone; the headline "
        "pairs below are timed again after they were chosen, interleaved in one process (A B A B ...), and those "
        "times are the ones the headline ratios use. SAS quality numbers come from blends of cached sub-pixel "
        "samples, each checked bit-equal to its real run when it was made (a mismatch stops the sweep; "
        f"{sum(r.get('quality_from') == 'sample_cache' for r in rows)} of "
        f"{len(of_role(rows, 'adaptive'))} SAS rows). Rays: camera rays, and all rays (camera, "
        "shadow, reflection, refraction) per pixel.",
        "",
    ]
    if problems:
        lines += ["Skipped while reading:", ""] + [f"- {p}" for p in problems] + [""]
    stale = count_stale(base)
    if stale:
        lines += [
            f"{stale} rows of other code, scene files or settings were moved to `{STALE}` by a sweep; they are "
            "kept there and read by nothing below.",
            "",
        ]
    failed = read_failures(base)
    if failed:
        lines += [f"**{len(failed)} runs failed and have no row** (`{FAILED}`; a resumed sweep tries them again):", ""]
        lines += [f"- {f['run']['scene']}, {label(f['run'])}: {f['error']}" for f in failed.values()] + [""]
    if bad:
        lines += [
            "Runs whose status reports rays not answered exactly (their numbers may be wrong; they are left out of "
            "every curve, front, match and ratio below):",
            "",
        ]
        lines += [f"- {r['run']['scene']}, {label(r['run'])}: {', '.join(row_status(r))}" for r in bad] + [""]
    else:
        lines += ["Status: every run answered every ray exactly (no status bit set in any row).", ""]
    unknown = sum("reference_status" in r and r["reference_status"] is None for r in rows)
    if unknown:
        lines += [f"{unknown} rows' references were read from cache entries that hold no status.", ""]
    summary = summary_lines(by_scene, ratio, timings)
    body = []
    for (scene, w, h), rs in by_scene.items():
        curves = methods_in(rs, "uniform")
        stem = f"{scene_stem(scene)}_{w}x{h}"
        title = f"{scene_stem(scene)} {w}x{h}"
        plot_tradeoff(rs, title, out / f"{stem}_tradeoff.png")
        plot_error_time(rs, title, out / f"{stem}_fronts.png")
        h16 = headline(rs, ratio, 16)
        match = cheapest_matches(rs, ratio)
        chosen = {"best": h16["adaptive"] if h16 else None}
        what = "cheapest SAS setting matching the 16-spp grid" if chosen["best"] else "best SAS setting"
        maps = plot_maps(base, rs, chosen, f"{title}: {what}, its maps and error maps", out / f"{stem}_maps.png")
        body += [
            f"## {scene_stem(scene)} ({w}x{h})",
            "",
            f"![error against time: each method's front]({stem}_fronts.png)",
            "",
            f"![SSIM against time and rays]({stem}_tradeoff.png)",
            "",
        ]
        if maps is not None:
            body += [f"![maps]({stem}_maps.png)", ""]
        body += [
            "Baselines: the uniform curves every equivalent spp and ratio below is read from, and the other samplers:",
            "",
            *_table_head(curves),
        ]
        uni = sorted(of_role(rs, "uniform", "baseline"), key=lambda r: (series_key(r["run"]), cost_value(r) or 0))
        body += [_table_row(r, curves) for r in uni]
        body += [
            "",
            "The baselines in the other metrics (PSNR in dB, SSIM and PSNR on edge pixels, FLIP where installed):",
            "",
            "| setting | 1 - SSIM | PSNR | edge SSIM | edge PSNR | FLIP |",
            "|---|---|---|---|---|---|",
        ]
        body += [_metrics_row(r) for r in uni]
        g16 = match["grid16"]
        if g16 is not None:
            body += [
                "",
                f"Cheapest setting of each SAS variant that matches the 16-spp grid (1 - SSIM at most {ratio}x "
                f"{1 - g16['ssim']:.5f}):",
                "",
                *_table_head(curves),
            ]
            body += [
                _table_row(r, curves) if r else f"| {v}: none matches |" + " |" * (9 + len(curves))
                for v, r in match["variants"].items()
            ]
        for name in methods_in(rs, "adaptive"):
            sas = [r for r in rs if r["run"]["method"] == name]
            front = pareto([(r["run_seconds"], r["ssim"]) for r in sas])
            body += [
                "",
                f"The `{name}` front in time (no `{name}` setting is both faster and better), "
                "each against the cheapest uniform sampler of its quality (interpolated along the curves above; '>' "
                "where it is better than the curves' dearest point, so the ratio is a lower bound):",
                "",
                *_table_head(curves),
                *[_table_row(sas[i], curves) for i in front],
            ]
        body += ["", *lane_lines(rs), ""]
    report = out / "report.md"
    atomic.write_text(report, "\n".join(lines + summary + [""] + body) + "\n")
    return report
