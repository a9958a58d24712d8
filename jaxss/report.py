"""What accuracy costs in time: figures and a Markdown report drawn from a sweep's result rows.

`write_report(results)` reads `results.jsonl` (see `jaxss.study`) and writes, per scene:
  - SSIM against time per frame and against rays per pixel, with the uniform baselines (grid, jittered),
    every SAS variant over its thresholds and the Pareto front (no other run is both faster and better);
  - the reference, the cheapest SAS image that matches the 16-spp grid, its flag and density maps, and
    error maps against the reference for it and for the 1- and 16-spp grids;
  - a table of the cheapest setting of each SAS variant whose SSIM lies within `tolerance` (0.005) of the
    16-spp grid's, with its rays, time and speed-up.
All numbers come from the rows; nothing is rendered. Figures and the report are written atomically.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from jaxss import atomic

MATCH_TOLERANCE = 0.005
VARIANT_ORDER = ("geometry", "color", "both", "features")


class ReportError(ValueError):
    """The results cannot be reported (missing file, no usable rows); the message names the file."""


def _rows(results: Path) -> tuple[list[dict], list[str]]:
    from jaxss.study import read_rows

    if results.is_dir():
        results = results / "results.jsonl"
    if not results.exists():
        raise ReportError(f"{results}: no such results file")
    rows, problems = read_rows(results)
    good = []
    for r in rows:
        run = r.get("run")
        if not (
            isinstance(run, dict)
            and all(k in run for k in ("scene", "method", "width", "height"))
            and all(isinstance(r.get(k), (int, float)) for k in ("ssim", "run_seconds", "rays_per_pixel"))
        ):
            problems.append(f"{results}: row {r.get('hash')} lacks the run, SSIM, time or rays; skipped")
            continue
        if not (np.isfinite(r["run_seconds"]) and r["run_seconds"] > 0):
            problems.append(f"{results}: row {r.get('hash')} has no measured time (repeats = 0?); skipped")
            continue
        good.append(r)
    if not good:
        raise ReportError(f"{results}: no result rows to report")
    return good, problems


def label(run: dict) -> str:
    if run["method"] == "sas":
        if run.get("tau") is None:  # a variant without the colour test: the threshold plays no part
            return f"SAS {run['variant']}"
        return f"SAS {run['variant']} tau={run['tau']:g}" + (
            f" ({run['measure']})" if run.get("measure", "max_channel") != "max_channel" else ""
        )
    return f"{run['method']} {run['spp']} spp"


def pareto(points: list[tuple[float, float]]) -> list[int]:
    """Indices of the points (cost, quality) that no other point beats: cheaper or as cheap, and better or as good,
    one of them strictly. Sorted by cost."""
    idx = sorted(range(len(points)), key=lambda i: (points[i][0], -points[i][1]))
    front, best = [], -np.inf
    for i in idx:
        if points[i][1] > best:
            front.append(i)
            best = points[i][1]
    return front


def cheapest_matches(rows: list[dict], tolerance: float = MATCH_TOLERANCE) -> dict:
    """Per SAS variant, the fastest run whose SSIM is within `tolerance` of the 16-spp grid's (or None).

    Returns {'grid16': row or None, 'variants': {variant: row or None}, 'best': row or None}.
    """
    g16 = [r for r in rows if r["run"]["method"] == "grid" and r["run"].get("spp") == 16]
    grid16 = g16[0] if g16 else None
    out = {"grid16": grid16, "variants": {}, "best": None}
    if grid16 is None:
        return out
    target = grid16["ssim"] - tolerance
    sas = [r for r in rows if r["run"]["method"] == "sas"]
    for v in sorted({r["run"]["variant"] for r in sas}, key=_variant_key):
        ok = [r for r in sas if r["run"]["variant"] == v and r["ssim"] >= target]
        out["variants"][v] = min(ok, key=lambda r: r["run_seconds"]) if ok else None
    found = [r for r in out["variants"].values() if r is not None]
    out["best"] = min(found, key=lambda r: r["run_seconds"]) if found else None
    return out


def _variant_key(v):
    return (VARIANT_ORDER.index(v) if v in VARIANT_ORDER else len(VARIANT_ORDER), v)


def _series(rows):
    """Plot series: (name, rows sorted by rays per pixel, style)."""
    out = []
    for m, style in (
        ("grid", dict(color="k", marker="s", ls="-")),
        ("jittered", dict(color="0.5", marker="D", ls="--")),
    ):
        rs = sorted((r for r in rows if r["run"]["method"] == m), key=lambda r: r["run"]["spp"])
        if rs:
            out.append((f"{m} (uniform)", rs, style))
    sas = [r for r in rows if r["run"]["method"] == "sas"]
    colours = {"geometry": "tab:blue", "color": "tab:orange", "both": "tab:green", "features": "tab:red"}
    groups = sorted(
        {(r["run"]["variant"], r["run"].get("measure") or "max_channel") for r in sas},
        key=lambda g: (_variant_key(g[0]), g[1]),
    )
    for v, meas in groups:
        rs = sorted(
            (r for r in sas if r["run"]["variant"] == v and (r["run"].get("measure") or "max_channel") == meas),
            key=lambda r: r["rays_per_pixel"],
        )
        name = f"SAS {v}" + (f" ({meas})" if meas != "max_channel" else "")
        out.append((name, rs, dict(color=colours.get(v), marker="o", ls="-", ms=4)))
    return out


def _savefig(fig, path: Path):
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    atomic.write_bytes(path, buf.getvalue())


def plot_tradeoff(rows: list[dict], title: str, path: Path | None = None):
    """SSIM against time per frame and against rays per pixel; returns the figure (or writes it to `path`)."""
    import matplotlib
    import matplotlib.ticker

    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, key, xlabel in (
        (axes[0], "run_seconds", "time per frame (s, median, log scale)"),
        (axes[1], "rays_per_pixel", "camera rays per pixel (log scale)"),
    ):
        for name, rs, style in _series(rows):
            ax.plot([r[key] for r in rs], [r["ssim"] for r in rs], label=name, **style)
        pts = [(r[key], r["ssim"]) for r in rows]
        front = pareto(pts)
        ax.step([pts[i][0] for i in front], [pts[i][1] for i in front], where="post", color="purple", lw=1, alpha=0.6)
        ax.scatter(
            [pts[i][0] for i in front],
            [pts[i][1] for i in front],
            s=90,
            facecolors="none",
            edgecolors="purple",
            label="Pareto front",
            zorder=5,
        )
        g16 = [r for r in rows if r["run"]["method"] == "grid" and r["run"].get("spp") == 16]
        if g16:
            ax.axhline(
                g16[0]["ssim"] - MATCH_TOLERANCE,
                color="k",
                lw=0.8,
                ls=":",
                label=f"16-spp grid SSIM - {MATCH_TOLERANCE}",
            )
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel(xlabel)
        ax.set_ylabel("SSIM vs reference")
        ax.grid(alpha=0.3)
    lo = min(r["ssim"] for r in rows)
    for ax in axes:
        ax.set_ylim(max(lo - 0.01 * (1 - lo + 1e-3), 0), 1.0 + 0.05 * (1 - lo + 1e-3))
    axes[1].legend(fontsize=7, loc="lower right")
    fig.suptitle(title)
    if path is not None:
        _savefig(fig, path)
    return fig


def _read_png(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"), np.float32) / 255.0


def error_map(image: np.ndarray, ref: np.ndarray, gain: float = 4.0) -> np.ndarray:
    """Per-pixel error |image - ref| (mean over RGB, display values), times `gain`, as a magma RGB image."""
    from matplotlib import colormaps

    err = np.abs(np.asarray(image, np.float32) - np.asarray(ref, np.float32)).mean(axis=-1)
    return colormaps["magma"](np.clip(err * gain, 0.0, 1.0))[..., :3]


def plot_maps(base: Path, rows: list[dict], match: dict, title: str, path: Path | None = None):
    """Reference, the chosen SAS image with its flag and density maps, and error maps; returns the figure."""
    import matplotlib

    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sas = match["best"] or max((r for r in rows if r["run"]["method"] == "sas"), key=lambda r: r["ssim"], default=None)
    ref_rel = next((r.get("reference_image") for r in rows if r.get("reference_image")), None)
    panels = []
    ref = _read_png(base / ref_rel) if ref_rel and (base / ref_rel).exists() else None
    if ref is not None:
        panels.append(("reference", ref))
    if sas is not None and (base / sas["image"]).exists():
        img = _read_png(base / sas["image"])
        panels.append((label(sas["run"]), img))
        for m in sas.get("maps", []):
            if (base / m).exists():
                panels.append(
                    ("flagged quadrants" if m.endswith("_flags.png") else "rays per pixel (1-17)", _read_png(base / m))
                )
        if ref is not None:
            panels.append((f"error x4: {label(sas['run'])}", error_map(img, ref)))
    for spp in (1, 16):
        g = [r for r in rows if r["run"]["method"] == "grid" and r["run"].get("spp") == spp]
        if g and ref is not None and (base / g[0]["image"]).exists():
            panels.append((f"error x4: grid {spp} spp", error_map(_read_png(base / g[0]["image"]), ref)))
    if not panels:
        return None
    fig, axes = plt.subplots(1, len(panels), figsize=(2.6 * len(panels), 2.9))
    for ax, (name, im) in zip(np.atleast_1d(axes), panels, strict=True):
        ax.imshow(im, interpolation="nearest")
        ax.set_title(name, fontsize=7)
        ax.axis("off")
    fig.suptitle(title, fontsize=9)
    if path is not None:
        _savefig(fig, path)
    return fig


def _fmt_row(r, g16):
    speed = g16["run_seconds"] / r["run_seconds"] if r["run_seconds"] > 0 else float("nan")
    return (
        f"{r['rays_per_pixel']:.2f} | {100 * r['rays_per_pixel'] / g16['rays_per_pixel']:.1f}% | "
        f"{r['run_seconds']:.4f} | {100 * r['run_seconds'] / g16['run_seconds']:.1f}% | {speed:.1f}x | "
        f"{r['ssim']:.4f} | {r['ssim'] - g16['ssim']:+.4f}"
    )


def write_report(results, out_dir=None, tolerance: float = MATCH_TOLERANCE) -> Path:
    """Write `report.md` and its figures for the rows in `results` (a results.jsonl or its folder)."""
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
        "reference. A setting *matches* the 16-spp grid when its SSIM is at most "
        f"{tolerance} below the grid's. Speed-up is the 16-spp grid's time per frame over the setting's, from "
        "the same sweep on the same machine.",
        "",
    ]
    if problems:
        lines += ["Skipped while reading:", ""] + [f"- {p}" for p in problems] + [""]
    summary = [
        "## Summary",
        "",
        "| scene | size | grid 16 spp: SSIM, s/frame | cheapest SAS match | rays/px | % of 16-spp rays | s/frame "
        "| % of 16-spp time | speed-up | SSIM | dSSIM |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    body = []
    for (scene, w, h), rs in by_scene.items():
        match = cheapest_matches(rs, tolerance)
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
            summary.append(f"| {scene} | {w}x{h} | - | no 16-spp grid | | | | | | | |")
            continue
        best = match["best"]
        summary.append(
            f"| {scene} | {w}x{h} | {g16['ssim']:.4f}, {g16['run_seconds']:.4f} | "
            + (f"{label(best['run'])} | {_fmt_row(best, g16)} |" if best else "none within tolerance | | | | | | | |")
        )
        body += [
            f"Cheapest setting of each variant within {tolerance} SSIM of the 16-spp grid "
            f"(SSIM {g16['ssim']:.4f}, {g16['run_seconds']:.4f} s per frame):",
            "",
            "| setting | rays/px | % of 16-spp rays | s/frame | % of 16-spp time | speed-up | SSIM | dSSIM |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for v, r in match["variants"].items():
            body.append(
                f"| {label(r['run'])} | {_fmt_row(r, g16)} |" if r else f"| SAS {v}: none matches | | | | | | | |"
            )
        body += [
            "",
            "Uniform baselines:",
            "",
            "| setting | rays/px | % of 16-spp rays | s/frame | % of 16-spp time | speed-up | SSIM | dSSIM |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in sorted(
            (r for r in rs if r["run"]["method"] != "sas"), key=lambda r: (r["run"]["method"], r["run"]["spp"])
        ):
            body.append(f"| {label(r['run'])} | {_fmt_row(r, g16)} |")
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
