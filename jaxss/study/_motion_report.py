"""A motion study's report: per scene, flicker and quality against time and rays, and the temporal profiles.

`write_motion_report` writes ``report/report.md`` (a table per scene, the figures beside it) and ``summary.txt``
(the tables alone, for the README) from a motion study's rows and scene records.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxss.io import atomic
from jaxss.study._rows import scene_stem
from jaxss.study._temporal import GRID_TOP

_HEAD = (
    "| setting | camera rays/px | all rays/px | ms/frame, median [quartiles] | 1 - SSIM mean (max) | TE x1e3 | "
    f"TE / grid {GRID_TOP} | TE grid-eq spp | TE_mc x1e3 | TE_mc / grid {GRID_TOP} | TE_mc grid-eq spp | "
    "flag churn (compensated) |"
)


def _ratio(v) -> str:
    return "-" if v is None else f"{v:.2f}x"


def _row_line(r: dict) -> str:
    q = r["frame_seconds_quartiles"]
    churn = "-" if "flag_churn" not in r else f"{r['flag_churn']:.4f} ({r['flag_churn_mc']:.4f})"
    return (
        f"| {r['label']} | {r['rays_per_pixel']:.2f} | {r['all_rays_per_pixel']:.2f} | "
        f"{1e3 * q[1]:.0f} [{1e3 * q[0]:.0f}-{1e3 * q[2]:.0f}] | "
        f"{r['ssim_error_mean']:.2e} ({r['ssim_error_max']:.2e}) | {1e3 * r['te']:.3f} | "
        f"{_ratio(r[f'te_ratio_grid{GRID_TOP}'])} | {r['te_equivalent_text']} | {1e3 * r['te_mc']:.3f} | "
        f"{_ratio(r[f'te_mc_ratio_grid{GRID_TOP}'])} | {r['te_mc_equivalent_text']} | {churn} |"
    )


def scene_table(rows: list[dict], info: dict) -> list[str]:
    """The Markdown lines of one scene: what its path and references were, then a row per setting."""
    r0 = rows[0]
    run = r0["run"]
    lines = [
        f"### {info['scene']}, {run['width']}x{run['height']}, {info['frames']} frames",
        "",
        f"Camera path {info['path']}: the image moves {info['image_motion_px']:.2f} px per frame (median over the "
        f"pixels the reprojection keeps: {100 * info['valid_share']:.1f}% of them; the rest were hidden or off "
        f"screen in the previous frame). References: jittered {run['ref_spp']} spp, two seeds; the floor (one "
        f"reference against the other) is TE {1e3 * info['floor_te']:.3f}e-3, "
        f"TE_mc {1e3 * info['floor_te_mc']:.3f}e-3, 1 - SSIM {info['floor_ssim_error_mean']:.2e}; "
        f"reference status: {', '.join(info['reference_status']) or 'none'}.",
        "",
        _HEAD,
        "|" + "---|" * (_HEAD.count("|") - 1),
    ]
    lines += [_row_line(r) for r in rows]
    bad = [r for r in rows if r["status"] or r["dropped_branches"]]
    for r in bad:
        lines.append(
            f"\n{r['label']}: status {', '.join(r['status']) or 'none'}, {r['dropped_branches']} dropped branches"
        )
    return lines


def _matches(run: dict, entry: dict) -> bool:
    return all(run.get(k) == v for k, v in entry.items())


def profile_rows(rows: list[dict], profile) -> tuple[list[dict], list[dict]]:
    """The first row of each profile entry, and the entries no row matches."""
    chosen, missing = [], []
    for e in profile:
        hit = next((r for r in rows if _matches(r["run"], {"method": e["method"], **e})), None)
        (chosen if hit is not None else missing).append(hit if hit is not None else e)
    return chosen, missing


def plot_profiles(profiles: dict, rows: list[dict], info: dict, path: Path) -> Path:
    """The scanline `info['profile_row']` stacked over the frames (time down) for the reference and `rows`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [("reference", profiles["reference"])] + [(r["label"], profiles[r["hash"]]) for r in rows]
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 1.2 + 1.1 * len(panels)), squeeze=False)
    for ax, (name, img) in zip(axes[:, 0], panels, strict=True):
        ax.imshow(img, aspect="auto", interpolation="nearest")
        ax.set_title(name, fontsize=9)
        ax.set_ylabel("frame", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[-1, 0].set_xlabel(f"x (pixels) along row {info['profile_row']}", fontsize=8)
    fig.suptitle(f"{info['scene']}: one scanline over {info['frames']} frames", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def plot_te_cost(rows: list[dict], info: dict, path: Path) -> Path:
    """Motion-compensated TE against ms per frame and against camera rays per pixel, the grid as a curve."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    grid = sorted((r for r in rows if r["run"]["method"] == "grid"), key=lambda r: r["run"]["spp"])
    for ax, (xk, xl) in zip(axes, (("ms", "ms per frame (median)"), ("rays", "camera rays per pixel")), strict=True):

        def x(r, xk=xk):
            return 1e3 * r["frame_seconds_quartiles"][1] if xk == "ms" else r["rays_per_pixel"]

        if grid:
            ax.plot([x(r) for r in grid], [r["te_mc"] for r in grid], "o-", color="k", label="grid")
        for i, r in enumerate(r for r in rows if r["run"]["method"] != "grid"):
            ax.plot([x(r)], [r["te_mc"]], "s", color=f"C{i % 10}", label=r["label"])
        ax.axhline(info["floor_te_mc"], color="grey", ls=":", label="floor (reference vs reference)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(xl)
        ax.set_ylabel("TE, motion-compensated")
        ax.grid(True, which="both", alpha=0.3)
    axes[1].legend(fontsize=7, loc="best")
    fig.suptitle(f"{info['scene']}: flicker against cost over {info['frames']} frames", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def _save(fig, path: Path) -> Path:
    import io

    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return atomic.write_bytes(path, buf.getvalue())


def write_motion_report(out: Path, rows: list[dict], infos: dict, motion, name: str) -> Path:
    """Write ``report/report.md``, its figures and ``summary.txt`` of a motion study.

    Args:
        out: the study's folder (its ``profiles/`` hold the stacked scanlines).
        rows: every row, scene by scene.
        infos: the scene records (``scenes.json``).
        motion: the study's `Motion` (its profile settings).
        name: the study's name.

    Returns:
        The report's path.
    """
    out = Path(out)
    rep = out / "report"
    first = next(iter(infos.values()))
    lines = [
        f"# Motion study {name}",
        "",
        f"device {first['device']}, jax {first['jax']}, commit {first['commit']}. TE = mean |(I_t - I_(t-1)) - "
        "(R_t - R_(t-1))| over frames, pixels and channels (display values); TE_mc reads the previous frames where "
        "each pixel's surface was (the centre hits reprojected, disocclusions left out). Times: every frame after an "
        "untimed warm-up of the same camera, the camera binned inside each timed frame, settings interleaved frame by "
        "frame.",
        "",
    ]
    summary = []
    for scene, info in infos.items():
        srows = [r for r in rows if r["run"]["scene"] == scene]
        table = scene_table(srows, info)
        stem = f"{scene_stem(scene)}_{srows[0]['run']['width']}x{srows[0]['run']['height']}"
        chosen, missing = profile_rows(srows, motion.profile)
        with np.load(out / "profiles" / f"{scene_stem(scene)}.npz") as z:
            profiles = {k: z[k] for k in z.files}
        plot_profiles(profiles, chosen, info, rep / f"{stem}_profile.png")
        plot_te_cost(srows, info, rep / f"{stem}_te_cost.png")
        lines += table + ["", f"![profile]({stem}_profile.png)", "", f"![TE against cost]({stem}_te_cost.png)", ""]
        lines += [f"Profile setting {e} has no run in this study." for e in missing]
        summary += table + [""]
    atomic.write_text(out / "summary.txt", "\n".join(summary).rstrip() + "\n")
    return atomic.write_text(rep / "report.md", "\n".join(lines).rstrip() + "\n")
