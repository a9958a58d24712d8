"""The main job of the quick start: the default scene rendered with SAS, beside the 1- and 16-spp grids.

Writes the SAS image with its flag and density maps, the grid images, and `report.md` with rays, time per
frame and SSIM / PSNR against the scene's reference (jittered, cached on disk after the first run).
"""

from __future__ import annotations

import os
from pathlib import Path

from jaxss import metrics
from jaxss.cli._errors import UsageError
from jaxss.cli._warn import warn_status
from jaxss.io import Progress, atomic, provenance
from jaxss.render import prepare, to_uint8
from jaxss.sampling import method_frames, reference, render_method
from jaxss.scene import DEFAULT_SCENE, get_scene
from jaxss.study import (
    CURVE_SPP,
    FRAMES,
    MATCH_RATIO,
    equal_quality,
    interleaved,
    measured_curves,
    sweep,
    write_maps,
    write_report,
)

PAPER_STUDY = Path(__file__).resolve().parents[2] / "experiments" / "configs" / "paper.toml"


def run_demo(
    out: Path,
    scene_name: str = DEFAULT_SCENE,
    size: int = 256,
    repeats: int = 3,
    ref_spp: int = 256,
    study: Path | None = PAPER_STUDY,
) -> Path:
    """The main job: render the demo images and `report.md`; then the smoke `study` on the scene and its report.

    Args:
        out: the output folder.
        scene_name: a built-in scene or a scene file.
        size: width and height in pixels.
        repeats: timed frames per method after the warm-up.
        ref_spp: the reference's samples per pixel.
        study: a study config whose smoke mode runs on the scene (None: none).

    Returns:
        The path of ``report.md``.

    Raises:
        ValueError: the study config is missing.
        SceneError: an unknown or invalid scene.
    """
    out = Path(out)
    if study is not None and not Path(study).exists():
        raise UsageError(f"{study}: the study config is missing (the demo runs its smoke mode)")
    runs = [
        ("grid 1 spp", "grid", {"spp": 1}),
        ("grid 16 spp", "grid", {"spp": 16}),
        ("SAS both (default tau)", "sas", {"variant": "both"}),
        ("SAS features (default tau)", "sas", {"variant": "features"}),
    ]
    steps = 4 + len(runs) + (study is not None)

    bar = Progress("demo", total=steps, unit="step")

    def say(step, text, end="\n"):
        """Progress on stderr (`jaxss.io.Progress`): end="" says what step `step` is doing, else that it is done."""
        bar.step(0 if end == "" else step - bar.done, note=text)

    say(1, f"loading and preparing `{scene_name}` at {size}x{size}", end="")
    scene = get_scene(scene_name)
    prep = prepare(scene, size, size)
    say(1, f"prepared `{scene_name}`: {prep.host.n_triangles} triangles, effects {prep.effects.record()}")

    def ref_progress(done, total):
        say(2, f"reference: rendering jittered {total} spp, {done}/{total} samples per pixel", end="")

    ref = reference(prep, spp=ref_spp, progress=ref_progress)
    say(2, f"reference: jittered {ref_spp} spp, {'read from' if ref.cached else 'written to'} {ref.path}")
    rows = []
    for k, (label, method, params) in enumerate(runs):
        say(3 + k, f"{label}: compiling, then {repeats} timed frames", end="")
        res = render_method(prep, method, repeats=repeats, **params)
        say(
            3 + k,
            f"{label}: {res.rays_per_pixel:.2f} rays/pixel, {res.run_seconds:.3f} s/frame, status "
            f"{', '.join(res.status_names) or 'ok'}",
        )
        warn_status(label, res.status)
        stem = f"{scene_name}_{method}" + (f"{params['spp']}" if method == "grid" else f"_{params['variant']}")
        path = out / f"{stem}.png"
        atomic.write_png(path, to_uint8(res.image))
        maps = [p.name for p in write_maps(path, res)] if method == "sas" else []
        score = metrics.score(res.image, ref.image, ref.obj)
        rows.append((label, res, path.name, maps, score))
    k = 3 + len(runs)
    say(k, f"uniform curves: grid and jittered at {', '.join(map(str, CURVE_SPP))} spp", end="")
    measured = measured_curves(prep, ref, ref_spp, repeats=1, progress=False)  # 1 timed frame per setting
    curves = measured["curves"]
    say(k, f"uniform curves: {'read from' if measured['cached'] else 'measured and written to'} {measured['cache']}")
    sas_row = _row(prep, rows[2][1], rows[2][4]["ssim"])
    eq = equal_quality(sas_row, curves)
    # the cheapest measured uniform setting at least as good as SAS (within the matching rule), timed with it
    limit = MATCH_RATIO * (1.0 - rows[2][4]["ssim"])
    ok = [r for r in measured["rows"] if 1.0 - r["ssim"] <= limit]
    rival = min(ok, key=lambda r: r["run_seconds"]) if ok else None
    lead = []
    if rival is not None:
        rname = f"{rival['run']['method']} {rival['run']['spp']} spp"
        say(k + 1, f"timing SAS both against {rname}, interleaved, {FRAMES} frames each", end="")
        fns = {"SAS both": method_frames(prep, "sas", variant="both")}
        fns[rname] = method_frames(prep, rival["run"]["method"], spp=rival["run"]["spp"])
        t = interleaved(fns, FRAMES)
        ts, tu = t["SAS both"], t[rname]
        say(k + 1, f"SAS both {ts.median:.4f} s, {rname} {tu.median:.4f} s per frame (median, interleaved)")
        lead = [
            f"- Timed interleaved ({FRAMES} frames each, A B A B ...) against the cheapest uniform setting "
            f"whose 1 - SSIM is at most {MATCH_RATIO}x SAS's, **{rname}**: SAS {ts.median:.4f} s (range "
            f"{ts.low:.4f}-{ts.high:.4f}), {rname} {tu.median:.4f} s (range {tu.low:.4f}-{tu.high:.4f}) per frame: "
            f"**time ratio {tu.median / ts.median:.2f}x**, camera-ray ratio "
            f"{rival['rays_per_pixel'] / rows[2][1].rays_per_pixel:.2f}x, all-ray ratio "
            f"{rival['rays']['total'] / rows[2][1].rays['total']:.2f}x (above 1: SAS is cheaper).",
        ]
    else:
        say(k + 1, "no uniform setting up to 64 spp is as good as SAS both: nothing to time it against")
        lead = ["- No uniform setting up to 64 spp is as good as SAS both here: no ratio to time."]
    best = eq["uniform"].get(eq["best"]) if eq["best"] else None
    t16 = rows[1][1].run_seconds
    r16 = rows[1][1].rays_per_pixel
    lines = [
        f"# jaxss demo: `{scene_name}` at {size}x{size}",
        "",
        provenance.banner(),
        "",
        "## SAS (both tests, default threshold) at equal quality",
        "",
        f"- 1 - SSIM {1 - rows[2][4]['ssim']:.5f} with {rows[2][1].rays_per_pixel:.2f} camera rays per pixel: "
        "**equivalent spp "
        + ", ".join(f"{m} {v[1]}" for m, v in eq["equivalent_spp"].items())
        + "** (the uniform spp of the same error, interpolated in log spp along curves measured at "
        + f"{', '.join(map(str, CURVE_SPP))} spp).",
        (
            f"- Interpolated along those curves, the cheapest uniform sampler of that error is {eq['best']} at "
            f"{best['spp']:.1f} spp, {best['seconds']:.4f} s per frame: time ratio "
            f"{'> ' if eq['bound'] == '>' else ''}{eq['time_ratio']:.2f}x, camera-ray ratio {eq['ray_ratio']:.2f}x."
            if best
            else "- No uniform curve to compare with."
        ),
        *lead,
        "",
        f"Scene: {prep.host.n_triangles} triangles; effects: shadows {list(prep.effects.shadows)}, reflection "
        f"{prep.effects.reflection}, refraction {prep.effects.refraction}, depth {prep.effects.depth}. "
        "Status: the tracer's status bits over every ray of the frame (ok: every ray answered exactly). "
        f"Reference: jittered {ref_spp} spp ({'cached' if ref.cached else 'rendered now'}). "
        f"Times: median of {repeats} frames after a warm-up, compile apart, the camera's binning included "
        "(static camera: the frame less its binning). Rays: camera rays, and all rays (camera, shadow, "
        "reflection, refraction) per pixel.",
        "",
        "| method | camera rays/pixel | % of 16-spp rays | time/frame s | % of 16-spp time | SSIM | SSIM edges "
        "| PSNR dB | status | image | all rays/pixel | static-camera s | grid-equivalent spp |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, res, name, _maps, sc in rows:
        geq = equal_quality(_row(prep, res, sc["ssim"]), curves)["equivalent_spp"].get("grid", [None, "-"])[1]
        lines.append(
            f"| {label} | {res.rays_per_pixel:.2f} | {100 * res.rays_per_pixel / r16:.1f} | {res.run_seconds:.3f} | "
            f"{100 * res.run_seconds / t16:.1f} | {sc['ssim']:.4f} | {sc['ssim_edges']:.4f} | {sc['psnr']:.2f} | "
            f"{', '.join(res.status_names) or 'ok'} | ![]({name}) | {res.rays['total'] / (size * size):.2f} | "
            f"{res.stage_seconds['static_camera']:.3f} | {geq} |"
        )
    lines += ["", "SAS stage times (s, median):", ""]
    for label, res, _, maps, _ in rows:
        if res.method["name"] == "sas":
            st = ", ".join(f"{k} {v:.4f}" for k, v in res.stage_seconds.items())
            lines.append(
                f"- {label}: {st}; flagged quadrants {res.extra['flagged_fraction'] * 100:.1f}%; maps: "
                + ", ".join(f"![]({m})" for m in maps)
            )
    if study is not None:
        say(steps, f"the smoke `{Path(study).stem}` study on `{scene_name}`", end="")
        results = sweep(study, out / "study", smoke=True, scenes=[scene_name])
        study_report = write_report(results)
        say(steps, f"the smoke `{Path(study).stem}` study: {study_report}")
        lines += [
            "",
            f"## The smoke `{Path(study).stem}` study on `{scene_name}`",
            "",
            f"Every method and SAS variant of `{study.name}` in its smoke mode (tiny images, seconds): "
            f"rows in `{results.relative_to(out)}`, report in [{study_report.relative_to(out)}]"
            f"({study_report.relative_to(out)}). The full study: `jaxss sweep {os.path.relpath(study)}`, then "
            f"`jaxss report out/studies/{Path(study).stem}`.",
        ]
    report = out / "report.md"
    atomic.write_text(report, "\n".join(lines) + "\n")
    bar.close()
    return report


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
