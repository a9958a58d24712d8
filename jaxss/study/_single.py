"""Reports of single renders: the record `jaxss render` writes beside its image, and the demo's `report.md`.

`write_report` draws a sweep's report from its result rows; the writers here draw from renders made in this
process (`jaxss.render.RenderResult`s with their scores), and write the same way, atomically (`jaxss.io.atomic`).
What is rendered, scored and timed is the caller's; what the files say is decided here.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

from jaxss.io import atomic, provenance
from jaxss.render import Prepared
from jaxss.study._curves import curve_text
from jaxss.study._equal import MATCH_RATIO, equal_quality
from jaxss.study._timing import FRAMES, Timing, timing


def render_record(
    scene: str,
    prep: Prepared,
    result,
    devices: int = 1,
    budget: dict | None = None,
    scored: dict | None = None,
    maps: list[str] | None = None,
) -> dict:
    """The record of one render: its scene, method, resolution, rays, times, status, scene statistics and provenance.

    Args:
        scene: the scene as named (a built-in name or a scene file).
        prep: the prepared scene.
        result: its `jaxss.render.RenderResult`.
        devices: the devices the frame ran on.
        budget: the budget search that chose the threshold (SAS), or None.
        scored: the score against the reference and its equal-quality record (``score``, ``reference``,
            ``reference_cached``, ``reference_spp``, ``equal_quality``, ``uniform_curves``), or None: not scored.
        maps: the file names of the flag and density maps (SAS), or None.

    Returns:
        The record as a JSON-ready dict (``scored`` says whether ``score`` and ``equal_quality`` are filled).
    """
    rec = {
        "scene": scene,
        "method": result.method,
        "width": prep.width,
        "height": prep.height,
        "rays": result.rays,
        "rays_per_pixel": result.rays_per_pixel,
        "compile_seconds": result.compile_seconds,
        "run_seconds": result.run_seconds,
        "stage_seconds": result.stage_seconds,
        "status": result.status_names,
        "effects": prep.effects.record(),
        "scene_stats": {
            "triangles": prep.host.n_triangles,
            "bvh_nodes": prep.host.n_nodes,
            "bvh_depth": prep.host.bvh_depth,
            "bvh_build_seconds": prep.host.bvh_seconds,
            "tile_items": prep.tile_stats.n_items,
            "tile_binning_seconds": prep.tile_stats.seconds,
        },
        **provenance.record(),
    }
    if budget is not None:
        rec["budget"] = budget
    rec.update({k: v for k, v in result.extra.items() if isinstance(v, (int, float, str))})
    rec["lanes"] = result.extra.get("lanes")
    rec["devices"] = {"n": devices, "unit_blocks": prep.unit_blocks}  # the frame's devices and work unit
    frames = result.run_seconds_all
    rec["timing"] = timing(frames, f"{len(frames)} frame(s) after a warm-up").record()
    rec["scored"] = scored is not None
    if scored is not None:
        rec.update(scored)
    else:
        rec["equal_quality"] = None
        rec["score"] = None
    if maps is not None:
        rec["maps"] = maps
    return rec


def write_render_report(
    path,
    scene: str,
    prep: Prepared,
    result,
    devices: int = 1,
    budget: dict | None = None,
    scored: dict | None = None,
    maps: list[str] | None = None,
) -> dict:
    """Write the record of one render (`render_record`) as JSON to `path`, atomically.

    Args:
        path: the ``.json`` file (beside the render's image).
        scene, prep, result, devices, budget, scored, maps: as for `render_record`.

    Returns:
        The record written.
    """
    rec = render_record(scene, prep, result, devices, budget, scored, maps)
    atomic.write_json(path, rec)
    return rec


class DemoRun(NamedTuple):
    """One render of the demo: its label, `RenderResult`, image file name, map file names and score."""

    label: str
    result: object
    image: str
    maps: list[str]
    score: dict


class DemoRival(NamedTuple):
    """SAS timed interleaved against the cheapest uniform setting of its quality: that setting's name and curve row,
    and both `Timing`s."""

    name: str
    row: dict
    sas: Timing
    uniform: Timing


class DemoStudy(NamedTuple):
    """The smoke study the demo ran: its config, its results file and its report."""

    config: Path
    results: Path
    report: Path


def _row(prep, res, ssim) -> dict:
    """A render as the row `equal_quality` reads."""
    run = {"width": prep.width, "height": prep.height}
    return {
        "run": run,
        "ssim": ssim,
        "run_seconds": res.run_seconds,
        "rays_per_pixel": res.rays_per_pixel,
        "rays": res.rays,
    }


def _lead(sas, rival: DemoRival | None) -> list[str]:
    """The lines on SAS timed against its rival (or on there being none)."""
    if rival is None:
        return ["- No uniform setting up to 64 spp is as good as SAS both here: no ratio to time."]
    ts, tu, rname, r = rival.sas, rival.uniform, rival.name, rival.row
    return [
        f"- Timed interleaved ({FRAMES} frames each, A B A B ...) against the cheapest uniform setting "
        f"whose 1 - SSIM is at most {MATCH_RATIO}x SAS's, **{rname}**: SAS {ts.median:.4f} s (range "
        f"{ts.low:.4f}-{ts.high:.4f}), {rname} {tu.median:.4f} s (range {tu.low:.4f}-{tu.high:.4f}) per frame: "
        f"**time ratio {tu.median / ts.median:.2f}x**, camera-ray ratio "
        f"{r['rays_per_pixel'] / sas.result.rays_per_pixel:.2f}x, all-ray ratio "
        f"{r['rays']['total'] / sas.result.rays['total']:.2f}x (above 1: SAS is cheaper).",
    ]


def write_demo_report(
    path,
    scene: str,
    prep: Prepared,
    runs: list[DemoRun],
    curves: list,
    repeats: int,
    ref_spp: int,
    ref_cached: bool,
    rival: DemoRival | None = None,
    study: DemoStudy | None = None,
) -> Path:
    """Write the demo's ``report.md``: SAS at equal quality, a table of every run, SAS's stages and the study.

    Args:
        path: the report file (its folder holds the images the report shows).
        scene: the scene as named.
        prep: the prepared scene.
        runs: the renders: the 1- and 16-spp grids, then SAS `both` and SAS `features`.
        curves: the uniform curves measured for the scene (`measured_curves`'s ``curves``).
        repeats: timed frames per render after the warm-up.
        ref_spp: the reference's samples per pixel.
        ref_cached: whether the reference was read from the cache.
        rival: SAS `both` timed against the cheapest uniform setting of its quality, or None (none is).
        study: the smoke study the demo ran, or None.

    Returns:
        `path` as a `Path`.
    """
    path = Path(path)
    w, h = prep.width, prep.height
    g16, sas = runs[1], runs[2]
    eq = equal_quality(_row(prep, sas.result, sas.score["ssim"]), curves)
    best = eq["uniform"].get(eq["best"]) if eq["best"] else None
    t16 = g16.result.run_seconds
    r16 = g16.result.rays_per_pixel
    lines = [
        f"# jaxss demo: `{scene}` at {w}x{h}",
        "",
        provenance.banner(),
        "",
        "## SAS (both tests, default threshold) at equal quality",
        "",
        f"- 1 - SSIM {1 - sas.score['ssim']:.5f} with {sas.result.rays_per_pixel:.2f} camera rays per pixel: "
        "**equivalent spp "
        + ", ".join(f"{m} {v[1]}" for m, v in eq["equivalent_spp"].items())
        + "** (the uniform spp of the same error, interpolated in log spp along curves measured "
        + f"{curve_text()}).",
        (
            f"- Interpolated along those curves, the cheapest uniform sampler of that error is {eq['best']} at "
            f"{best['spp']:.1f} spp, {best['seconds']:.4f} s per frame: time ratio "
            f"{'> ' if eq['bound'] == '>' else ''}{eq['time_ratio']:.2f}x, camera-ray ratio {eq['ray_ratio']:.2f}x."
            if best
            else "- No uniform curve to compare with."
        ),
        *_lead(sas, rival),
        "",
        f"Scene: {prep.host.n_triangles} triangles; effects: shadows {list(prep.effects.shadows)}, reflection "
        f"{prep.effects.reflection}, refraction {prep.effects.refraction}, depth {prep.effects.depth}. "
        "Status: the tracer's status bits over every ray of the frame (ok: every ray answered exactly). "
        f"Reference: jittered {ref_spp} spp ({'cached' if ref_cached else 'rendered now'}). "
        f"Times: median of {repeats} frames after a warm-up, compile apart, the camera's binning included "
        "(static camera: the frame less its binning). Rays: camera rays, and all rays (camera, shadow, "
        "reflection, refraction) per pixel.",
        "",
        "| method | camera rays/pixel | % of 16-spp rays | time/frame s | % of 16-spp time | SSIM | SSIM edges "
        "| PSNR dB | status | image | all rays/pixel | static-camera s | grid-equivalent spp |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, res, name, _maps, sc in runs:
        geq = equal_quality(_row(prep, res, sc["ssim"]), curves)["equivalent_spp"].get("grid", [None, "-"])[1]
        lines.append(
            f"| {label} | {res.rays_per_pixel:.2f} | {100 * res.rays_per_pixel / r16:.1f} | {res.run_seconds:.3f} | "
            f"{100 * res.run_seconds / t16:.1f} | {sc['ssim']:.4f} | {sc['ssim_edges']:.4f} | {sc['psnr']:.2f} | "
            f"{', '.join(res.status_names) or 'ok'} | ![]({name}) | {res.rays['total'] / (w * h):.2f} | "
            f"{res.stage_seconds['static_camera']:.3f} | {geq} |"
        )
    lines += ["", "SAS stage times (s, median):", ""]
    for label, res, _, maps, _ in runs:
        if res.flags is not None:  # an adaptive method's stages and flags
            st = ", ".join(f"{k} {v:.4f}" for k, v in res.stage_seconds.items())
            f = res.extra.get("flagged_fraction")
            flagged = f"{f * 100:.1f}%" if f is not None else "not recorded"
            lines.append(f"- {label}: {st}; flagged quadrants {flagged}; maps: " + ", ".join(f"![]({m})" for m in maps))
    if study is not None:
        out = path.parent
        name = Path(study.config).stem
        rel = study.report.relative_to(out)
        lines += [
            "",
            f"## The smoke `{name}` study on `{scene}`",
            "",
            f"Every method and SAS variant of `{Path(study.config).name}` in its smoke mode (tiny images, seconds): "
            f"rows in `{study.results.relative_to(out)}`, report in [{rel}]({rel}). The full study: "
            f"`jaxss sweep {os.path.relpath(study.config)}`, then `jaxss report out/studies/{name}`.",
        ]
    atomic.write_text(path, "\n".join(lines) + "\n")
    return path
