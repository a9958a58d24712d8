"""Figures drawn from sweep rows: SSIM against time and rays, and the image, map and error-map panels."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from jaxss.io import atomic
from jaxss.study._equal import MATCH_RATIO, match_threshold
from jaxss.study._roles import TARGET_METHOD, cost_param, cost_value, methods_in, of_role, role, target_rows
from jaxss.study._rows import label, pareto, series_key, series_name

# Styles of the built-in methods' series (presentation only); any other series takes the next colour of the cycle.
_BASELINE_STYLES = {
    "grid": dict(color="k", marker="s", ls="-"),
    "jittered": dict(color="0.5", marker="D", ls="--"),
    "filtered": dict(color="tab:purple", marker="*", ls=":", ms=9),
}
_VARIANT_COLOURS = {
    "geometry": "tab:blue",
    "color": "tab:orange",
    "both": "tab:green",
    "features": "tab:red",
    "footprint": "tab:brown",
    "coverage": "tab:cyan",
    "features_coverage": "tab:olive",
    "coverage_shadows": "tab:pink",
}
_FRONT_COLOURS = {"grid": "k", "jittered": "0.5", "filtered": "tab:purple", "sas": "tab:green"}


def _sas_style(run: dict) -> dict:
    two = run.get("levels", 1) == 2  # the second adaptive level: triangles, dashed
    colour = _VARIANT_COLOURS.get(run.get("variant"))
    return dict(color=colour, marker="^" if two else "o", ls="--" if two else "-", ms=4)


def _style(run: dict, i: int) -> dict:
    if run["method"] in _BASELINE_STYLES:
        return _BASELINE_STYLES[run["method"]]
    if run["method"] in _STYLE_FNS:
        return _STYLE_FNS[run["method"]](run)
    return dict(color=f"C{i % 10}", marker="o", ls="-", ms=4)


_STYLE_FNS = {"sas": _sas_style}


def _series(rows):
    """Plot series: (name, rows sorted by cost, style): one per baseline method and one per series of each method
    under study (`series_name`), in `series_key` order; a baseline's rows along its cost, others' along rays."""
    first: dict[str, dict] = {}
    for r in rows:
        first.setdefault(series_name(r["run"]), r)
    baseline = [n for n in first if role(first[n]) != "adaptive"]
    under = [n for n in first if role(first[n]) == "adaptive"]
    out = []
    for i, name in enumerate(sorted(baseline, key=lambda n: (series_key(first[n]["run"]), n))):
        rs = [r for r in rows if series_name(r["run"]) == name]
        if cost_param(first[name]) is not None:
            rs = sorted(rs, key=lambda r: (cost_value(r) is None, cost_value(r) or 0, r["rays_per_pixel"]))
        else:
            rs = sorted(rs, key=lambda r: r["rays_per_pixel"])
        out.append((name, rs, _style(first[name]["run"], i)))
    for i, name in enumerate(sorted(under, key=lambda n: (series_key(first[n]["run"]), n))):
        rs = sorted((r for r in rows if series_name(r["run"]) == name), key=lambda r: r["rays_per_pixel"])
        out.append((name, rs, _style(first[name]["run"], len(baseline) + i)))
    return out


def _figure(figsize):
    """A figure of its own (`matplotlib.figure.Figure`): no pyplot state, the process's backend left alone, so a
    notebook keeps showing its own figures (a returned figure displays there as it is)."""
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def _savefig(fig, path: Path):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    atomic.write_bytes(path, buf.getvalue())


def plot_tradeoff(rows: list[dict], title: str, path: Path | None = None):
    """Plot SSIM against time per frame and against rays per pixel, with the Pareto front of each.

    Args:
        rows: result rows of one scene and resolution (at least one).
        title: the figure's title.
        path: where to write the figure as PNG (atomically); None to only return it.

    Returns:
        The `matplotlib.figure.Figure` (of its own: no pyplot state, the backend untouched).
    """
    import matplotlib.ticker

    fig = _figure((11, 4.2))
    axes = fig.subplots(1, 2)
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
        g16 = target_rows(rows, 16)
        if g16:
            ax.axhline(
                match_threshold(g16[0]["ssim"]),
                color="k",
                lw=0.8,
                ls=":",
                label=f"matches the 16-spp grid (1 - SSIM at most {MATCH_RATIO}x its)",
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
    """Per-pixel error |image - ref| (mean over RGB, display values), times `gain`, as a magma RGB image.

    Args:
        image: [H, W, 3] display image (in [0, 1]).
        ref: [H, W, 3] display reference.
        gain: the factor applied to the error before it is clipped to [0, 1] and coloured.

    Returns:
        [H, W, 3] float RGB in [0, 1].
    """
    from matplotlib import colormaps

    err = np.abs(np.asarray(image, np.float32) - np.asarray(ref, np.float32)).mean(axis=-1)
    return colormaps["magma"](np.clip(err * gain, 0.0, 1.0))[..., :3]


def plot_maps(base: Path, rows: list[dict], match: dict, title: str, path: Path | None = None):
    """Plot the reference, the chosen SAS image with its flag and density maps, and error maps, in one row.

    The image is `match['best']`, or else the row of a method under study (SAS) of highest SSIM; the error
    maps (gain 4) are of it and of the 1- and 16-spp grids against the reference. Panels whose images are
    missing are left out.

    Args:
        base: the folder the rows' image paths are relative to.
        rows: result rows of one scene and resolution.
        match: the answer of `cheapest_matches` for `rows`.
        title: the figure's title.
        path: where to write the figure as PNG (atomically); None to only return it.

    Returns:
        The matplotlib figure (closed once written to `path`), or None when there is no panel to draw.
    """

    sas = match["best"] or max(of_role(rows, "adaptive"), key=lambda r: r["ssim"], default=None)
    ref_rel = next((r.get("reference_image") for r in rows if r.get("reference_image")), None)
    panels = []
    ref = _read_png(base / ref_rel) if ref_rel and (base / ref_rel).exists() else None
    if ref is not None:
        panels.append(("reference", ref))
    if sas is not None and sas.get("image") and (base / sas["image"]).exists():
        img = _read_png(base / sas["image"])
        panels.append((label(sas["run"]), img))
        top = 81 if any(m.endswith("_density_level2.png") for m in sas.get("maps", [])) else 17
        names = {
            "_flags.png": "flagged quadrants",
            "_density.png": f"rays per pixel (1-{top})",
            "_density_level1.png": "level-1 rays per pixel (0-16)",
            "_density_level2.png": "level-2 rays per pixel (0-64)",
        }
        for m in sas.get("maps", []):
            name = next((v for k, v in names.items() if m.endswith(k)), None)
            if name is not None and (base / m).exists():
                panels.append((name, _read_png(base / m)))
        if ref is not None:
            panels.append((f"error x4: {label(sas['run'])}", error_map(img, ref)))
    for spp in (1, 16):
        g = target_rows(rows, spp)
        if g and ref is not None and g[0].get("image") and (base / g[0]["image"]).exists():
            panels.append((f"error x4: grid {spp} spp", error_map(_read_png(base / g[0]["image"]), ref)))
    if not panels:
        return None
    fig = _figure((2.6 * len(panels), 2.9))
    axes = fig.subplots(1, len(panels))
    for ax, (name, im) in zip(np.atleast_1d(axes), panels, strict=True):
        ax.imshow(im, interpolation="nearest")
        ax.set_title(name, fontsize=7)
        ax.axis("off")
    fig.suptitle(title, fontsize=9)
    if path is not None:
        _savefig(fig, path)
    return fig


def plot_error_time(rows: list[dict], title: str, path: Path | None = None):
    """Error (1 - SSIM) against time per frame, log-log: each method's front.

    Every setting is a faint point; each method's front (no other setting of the method is both faster and
    better) is a step line: SAS in green, the grid in black, the jittered sampler in grey, the filtered-texture
    grid in purple, any other method in a colour of its own. Where the SAS front lies below and left of the
    baselines', SAS reaches that error in less time.

    Args:
        rows: result rows of one scene and resolution (at least one).
        title: the figure's title.
        path: where to write the figure as PNG (atomically); None to only return it.

    Returns:
        The `matplotlib.figure.Figure` (of its own: no pyplot state, the backend untouched).
    """
    fig = _figure((6.2, 4.4))
    ax = fig.subplots()
    floor = 1e-6  # a perfect score is drawn at this error, not dropped from the log axis
    names = methods_in(rows, "uniform", "baseline") + methods_in(rows, "adaptive")
    for i, name in enumerate(names):
        rs = [r for r in rows if r["run"]["method"] == name]
        colour = _FRONT_COLOURS.get(name, f"C{i % 10}")
        pts = [(r["run_seconds"], r["ssim"]) for r in rs]
        err = [max(1.0 - q, floor) for _, q in pts]
        ax.scatter([p[0] for p in pts], err, s=10, color=colour, alpha=0.3)
        front = pareto(pts)
        ax.step(
            [pts[i][0] for i in front],
            [err[i] for i in front],
            where="post",
            color=colour,
            marker="o",
            ms=4,
            label=f"{name}: front",
        )
    for r in rows:
        if r["run"]["method"] == TARGET_METHOD and cost_value(r) is not None:
            ax.annotate(f"{cost_value(r)}", (r["run_seconds"], max(1.0 - r["ssim"], floor)), fontsize=6)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("time per frame (s, median of the sweep's frames, log scale)")
    ax.set_ylabel("1 - SSIM vs reference (log scale)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    ax.set_title(title + " (grid points labelled by spp)", fontsize=9)
    if path is not None:
        _savefig(fig, path)
    return fig
