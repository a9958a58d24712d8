"""Figures drawn from sweep rows: SSIM against time and rays, and the image, map and error-map panels."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from jaxss.io import atomic
from jaxss.study._equal import MATCH_RATIO, match_threshold
from jaxss.study._rows import _variant_key, label, pareto, series_name


def _series(rows):
    """Plot series: (name, rows sorted by rays per pixel, style)."""
    out = []
    for m, what, style in (
        ("grid", "uniform", dict(color="k", marker="s", ls="-")),
        ("jittered", "uniform", dict(color="0.5", marker="D", ls="--")),
        ("filtered", "textures filtered", dict(color="tab:purple", marker="*", ls=":", ms=9)),
    ):
        rs = sorted((r for r in rows if r["run"]["method"] == m), key=lambda r: r["run"]["spp"])
        if rs:
            out.append((f"{m} ({what})", rs, style))
    sas = [r for r in rows if r["run"]["method"] == "sas"]
    colours = {
        "geometry": "tab:blue",
        "color": "tab:orange",
        "both": "tab:green",
        "features": "tab:red",
        "footprint": "tab:brown",
    }
    groups = sorted(
        {(r["run"]["variant"], series_name(r["run"])) for r in sas}, key=lambda g: (_variant_key(g[0]), g[1])
    )
    for v, name in groups:
        rs = sorted((r for r in sas if series_name(r["run"]) == name), key=lambda r: r["rays_per_pixel"])
        two = rs[0]["run"].get("levels", 1) == 2  # the second adaptive level: triangles, dashed
        style = dict(color=colours.get(v), marker="^" if two else "o", ls="--" if two else "-", ms=4)
        out.append((name, rs, style))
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
        g16 = [r for r in rows if r["run"]["method"] == "grid" and r["run"].get("spp") == 16]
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

    The SAS image is `match['best']`, or else the SAS row of highest SSIM; the error maps (gain 4) are of it
    and of the 1- and 16-spp grids against the reference. Panels whose images are missing are left out.

    Args:
        base: the folder the rows' image paths are relative to.
        rows: result rows of one scene and resolution.
        match: the answer of `cheapest_matches` for `rows`.
        title: the figure's title.
        path: where to write the figure as PNG (atomically); None to only return it.

    Returns:
        The matplotlib figure (closed once written to `path`), or None when there is no panel to draw.
    """

    sas = match["best"] or max((r for r in rows if r["run"]["method"] == "sas"), key=lambda r: r["ssim"], default=None)
    ref_rel = next((r.get("reference_image") for r in rows if r.get("reference_image")), None)
    panels = []
    ref = _read_png(base / ref_rel) if ref_rel and (base / ref_rel).exists() else None
    if ref is not None:
        panels.append(("reference", ref))
    if sas is not None and sas.get("image") and (base / sas["image"]).exists():
        img = _read_png(base / sas["image"])
        panels.append((label(sas["run"]), img))
        top = 81 if sas["run"].get("levels", 1) == 2 else 17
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
        g = [r for r in rows if r["run"]["method"] == "grid" and r["run"].get("spp") == spp]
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
    """Error (1 - SSIM) against time per frame, log-log: the SAS front against the uniform front.

    Every setting is a faint point; each front (no other setting of its kind is both faster and better) is a
    step line: SAS settings in green, uniform settings (grid and jittered) in black. Where the SAS front lies
    below and left of the uniform one, SAS reaches that error in less time.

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
    for name, pick, colour in (
        ("uniform (grid, jittered)", lambda r: r["run"]["method"] != "sas", "k"),
        ("SAS (every variant and threshold)", lambda r: r["run"]["method"] == "sas", "tab:green"),
    ):
        rs = [r for r in rows if pick(r)]
        if not rs:
            continue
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
        if r["run"]["method"] == "grid":
            ax.annotate(f"{r['run']['spp']}", (r["run_seconds"], max(1.0 - r["ssim"], floor)), fontsize=6)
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
