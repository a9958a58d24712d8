"""The main job of the quick start: the default scene rendered with SAS, beside the 1- and 16-spp grids.

Writes the SAS image with its flag and density maps, the grid images, and `report.md` with rays, time per
frame and SSIM / PSNR against the scene's reference (jittered, cached on disk after the first run); the report
is written by `jaxss.study.write_demo_report`.
"""

from __future__ import annotations

from pathlib import Path

from jaxss import metrics
from jaxss.cli._errors import UsageError
from jaxss.cli._warn import warn_status
from jaxss.io import Progress, atomic
from jaxss.render import prepare, to_uint8
from jaxss.sampling import method_frames, reference, render_method
from jaxss.scene import DEFAULT_SCENE, get_scene
from jaxss.study import (
    FRAMES,
    MATCH_RATIO,
    DemoRival,
    DemoRun,
    DemoStudy,
    curve_text,
    interleaved,
    measured_curves,
    run_params,
    sweep,
    write_demo_report,
    write_maps,
    write_report,
)
from jaxss.study import label as setting_label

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
    runs = [  # (label, method, parameters, file stem)
        ("grid 1 spp", "grid", {"spp": 1}, "grid1"),
        ("grid 16 spp", "grid", {"spp": 16}, "grid16"),
        ("SAS both (default tau)", "sas", {"variant": "both"}, "sas_both"),
        ("SAS features (default tau)", "sas", {"variant": "features"}, "sas_features"),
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
    for k, (label, method, params, stem) in enumerate(runs):
        say(3 + k, f"{label}: compiling, then {repeats} timed frames", end="")
        res = render_method(prep, method, repeats=repeats, **params)
        say(
            3 + k,
            f"{label}: {res.rays_per_pixel:.2f} rays/pixel, {res.run_seconds:.3f} s/frame, status "
            f"{', '.join(res.status_names) or 'ok'}",
        )
        warn_status(label, res.status)
        path = out / f"{scene_name}_{stem}.png"
        atomic.write_png(path, to_uint8(res.image))
        maps = [p.name for p in write_maps(path, res)] if res.flags is not None else []
        score = metrics.score(res.image, ref.image, ref.obj)
        rows.append(DemoRun(label, res, path.name, maps, score))
    k = 3 + len(runs)
    say(k, f"uniform curves: {curve_text()}", end="")
    measured = measured_curves(prep, ref, ref_spp, repeats=1, progress=False)  # 1 timed frame per setting
    curves = measured["curves"]
    say(k, f"uniform curves: {'read from' if measured['cached'] else 'measured and written to'} {measured['cache']}")
    # the cheapest measured uniform setting at least as good as SAS (within the matching rule), timed with it
    sas = rows[2]
    limit = MATCH_RATIO * (1.0 - sas.score["ssim"])
    ok = [r for r in measured["rows"] if 1.0 - r["ssim"] <= limit]
    best = min(ok, key=lambda r: r["run_seconds"]) if ok else None
    rival = None
    if best is not None:
        rname = setting_label(best["run"])
        say(k + 1, f"timing SAS both against {rname}, interleaved, {FRAMES} frames each", end="")
        fns = {"SAS both": method_frames(prep, "sas", variant="both")}
        fns[rname] = method_frames(prep, best["run"]["method"], **run_params(best["run"]))
        t = interleaved(fns, FRAMES)
        rival = DemoRival(rname, best, t["SAS both"], t[rname])
        say(
            k + 1,
            f"SAS both {rival.sas.median:.4f} s, {rname} {rival.uniform.median:.4f} s per frame (median, interleaved)",
        )
    else:
        say(k + 1, "no uniform setting up to 64 spp is as good as SAS both: nothing to time it against")
    smoke = None
    if study is not None:
        say(steps, f"the smoke `{Path(study).stem}` study on `{scene_name}`", end="")
        results = sweep(study, out / "study", smoke=True, scenes=[scene_name])
        study_report = write_report(results)
        say(steps, f"the smoke `{Path(study).stem}` study: {study_report}")
        smoke = DemoStudy(Path(study), results, study_report)
    report = write_demo_report(
        out / "report.md", scene_name, prep, rows, curves, repeats, ref_spp, ref.cached, rival, smoke
    )
    bar.close()
    return report
