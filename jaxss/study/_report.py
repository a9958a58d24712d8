"""What accuracy costs in time: figures and a Markdown report drawn from a sweep's result rows.

`write_report(results)` reads `results.jsonl` (see `jaxss.study`) and writes, per scene:
  - SSIM against time per frame and against rays per pixel, with the uniform baselines (grid, jittered),
    every SAS variant over its thresholds and the Pareto front (no other run is both faster and better);
  - the reference, the cheapest SAS image that matches the 16-spp grid, its flag and density maps, and
    error maps against the reference for it and for the 1- and 16-spp grids;
  - a table of the cheapest setting of each SAS variant that matches the 16-spp grid (its 1 - SSIM at most
    `ratio` (1.1) times the grid's), with its rays, time and speed-up.
All numbers come from the rows; nothing is rendered. Figures and the report are written atomically.
"""

from __future__ import annotations

from pathlib import Path

from jaxss.io import atomic
from jaxss.study._plots import plot_maps, plot_tradeoff
from jaxss.study._rows import (
    MATCH_RATIO,
    _rows,
    cheapest_matches,
    equivalent_spp,
    label,
    pareto,
    row_status,
    uniform_curve,
)


def _fmt_row(r, g16, curve):
    speed = g16["run_seconds"] / r["run_seconds"] if r["run_seconds"] > 0 else float("nan")
    return (
        f"{r['rays_per_pixel']:.2f} | {100 * r['rays_per_pixel'] / g16['rays_per_pixel']:.1f}% | "
        f"{r['run_seconds']:.4f} | {100 * r['run_seconds'] / g16['run_seconds']:.1f}% | {speed:.1f}x | "
        f"{r['ssim']:.4f} | {r['ssim'] - g16['ssim']:+.4f} | {equivalent_spp(1.0 - r['ssim'], curve)[1]}"
    )


def write_report(results, out_dir=None, ratio: float = MATCH_RATIO) -> Path:
    """Write `report.md` and its figures for the rows in `results` (a results.jsonl or its folder).

    Rows without the run, SSIM, time or rays, or without a measured time, are skipped and listed in the report.

    Args:
        results: a results.jsonl file, or the folder that holds one.
        out_dir: the output folder (default: ``report`` beside the results file).
        ratio: a setting matches the 16-spp grid when its 1 - SSIM is at most `ratio` times the grid's.

    Returns:
        The path of the written `report.md`; per scene and resolution the figures ``<scene>_<W>x<H>_tradeoff.png``
        and ``<scene>_<W>x<H>_maps.png`` (when there is a panel to draw) lie beside it.

    Raises:
        ReportError: the results file does not exist, or it holds no usable rows.
    """
    results = Path(results)
    base = results if results.is_dir() else results.parent
    rows, problems = _rows(results)
    out = Path(out_dir) if out_dir is not None else base / "report"
    by_scene: dict[tuple, list[dict]] = {}
    for r in rows:
        by_scene.setdefault((r["run"]["scene"], r["run"]["width"], r["run"]["height"]), []).append(r)
    provenance = sorted({f"{r.get('device')} | JAX {r.get('jax')} | commit {r.get('commit')}" for r in rows})
    studies = sorted({r["run"].get("study", "?") + (" (smoke)" if r["run"].get("smoke") else "") for r in rows})
    lines = [
        f"# What accuracy costs in time: {', '.join(studies)}",
        "",
        f"{len(rows)} runs from `{results}`. Measured on: " + "; ".join(provenance) + ".",
        "",
        "Times are the median frame of real runs after a warm-up (compile apart); SAS quality numbers come from "
        "blends of cached sub-pixel samples, each checked bit-equal to its real run "
        f"({sum(bool(r.get('cache_equals_run')) for r in rows)} of "
        f"{sum(r['run']['method'] == 'sas' for r in rows)} SAS rows). SSIM is against each scene's jittered "
        "reference. A setting *matches* the 16-spp grid when its error 1 - SSIM is at most "
        f"{ratio}x the grid's. Speed-up is the 16-spp grid's time per frame over the setting's, from "
        "the same sweep on the same machine.",
        "",
    ]
    if problems:
        lines += ["Skipped while reading:", ""] + [f"- {p}" for p in problems] + [""]
    bad = [r for r in rows if row_status(r)]
    if bad:
        lines += ["Runs whose status reports rays not answered exactly (their numbers may be wrong):", ""]
        lines += [f"- {r['run']['scene']}, {label(r['run'])}: {', '.join(row_status(r))}" for r in bad] + [""]
    else:
        lines += ["Status: every run answered every ray exactly (no status bit set in any row).", ""]
    unknown = sum("reference_status" in r and r["reference_status"] is None for r in rows)
    if unknown:
        lines += [f"{unknown} rows' references were read from cache entries that hold no status.", ""]
    summary = [
        "## Summary",
        "",
        "| scene | size | grid 16 spp: SSIM, s/frame | cheapest SAS match | rays/px | % of 16-spp rays | s/frame "
        "| % of 16-spp time | speed-up | SSIM | dSSIM | grid-equivalent spp |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    body = []
    for (scene, w, h), rs in by_scene.items():
        match = cheapest_matches(rs, ratio)
        curve = uniform_curve(rs)
        g16 = match["grid16"]
        stem = f"{scene}_{w}x{h}"
        title = f"{scene} {w}x{h}"
        plot_tradeoff(rs, title, out / f"{stem}_tradeoff.png")
        if match["best"]:
            what = "cheapest SAS setting matching the 16-spp grid"
        elif match["grid16"] is None:
            what = "best SAS setting (no 16-spp grid to match)"
        else:
            what = "best SAS setting (none matches the 16-spp grid)"
        maps = plot_maps(base, rs, match, f"{title}: {what}, its maps and error maps", out / f"{stem}_maps.png")
        body += [f"## {scene} ({w}x{h})", "", f"![SSIM against time and rays]({stem}_tradeoff.png)", ""]
        if maps is not None:
            body += [f"![maps]({stem}_maps.png)", ""]
        if g16 is None:
            body += ["No 16-spp grid run in these rows: nothing to match.", ""]
            summary.append(f"| {scene} | {w}x{h} | - | no 16-spp grid | | | | | | | | |")
            continue
        best = match["best"]
        summary.append(
            f"| {scene} | {w}x{h} | {g16['ssim']:.4f}, {g16['run_seconds']:.4f} | "
            + (f"{label(best['run'])} | {_fmt_row(best, g16, curve)} |" if best else "none matches | | | | | | | | |")
        )
        body += [
            f"Cheapest setting of each variant that matches the 16-spp grid (1 - SSIM at most {ratio}x its) "
            f"(SSIM {g16['ssim']:.4f}, {g16['run_seconds']:.4f} s per frame):",
            "",
            "| setting | rays/px | % of 16-spp rays | s/frame | % of 16-spp time | speed-up | SSIM | dSSIM "
            "| grid-equivalent spp |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for v, r in match["variants"].items():
            body.append(
                f"| {label(r['run'])} | {_fmt_row(r, g16, curve)} |"
                if r
                else f"| SAS {v}: none matches | | | | | | | | |"
            )
        body += [
            "",
            "Uniform baselines:",
            "",
            "| setting | rays/px | % of 16-spp rays | s/frame | % of 16-spp time | speed-up | SSIM | dSSIM "
            "| grid-equivalent spp |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for r in sorted(
            (r for r in rs if r["run"]["method"] != "sas"), key=lambda r: (r["run"]["method"], r["run"]["spp"])
        ):
            body.append(f"| {label(r['run'])} | {_fmt_row(r, g16, curve)} |")
        front = pareto([(r["run_seconds"], r["ssim"]) for r in rs])
        body += [
            "",
            "Pareto front in time (fastest first): "
            + ", ".join(f"{label(rs[i]['run'])} ({rs[i]['run_seconds']:.3f} s, {rs[i]['ssim']:.4f})" for i in front)
            + ".",
            "",
        ]
    report = out / "report.md"
    atomic.write_text(report, "\n".join(lines + summary + [""] + body) + "\n")
    return report
