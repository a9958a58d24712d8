"""The `jaxss` command line: render scenes, list the built-ins, run the demo job.

Bad input ends with one line on stderr naming the problem and exit status 2, never a traceback, and leaves no
half-written file behind (outputs are written to a temporary name and renamed).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from jaxss.scene import SceneError


def _positive_int(name):
    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a positive integer, got {text!r}") from None
        if v <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be a positive integer, got {text!r}")
        return v

    return parse


def _render_record(name, prep, result, method: dict) -> dict:
    from jaxss import provenance

    return {
        "scene": name,
        "method": method,
        "width": prep.width,
        "height": prep.height,
        "rays": result.rays,
        "rays_per_pixel": result.rays_per_pixel,
        "compile_seconds": result.compile_seconds,
        "run_seconds": result.run_seconds,
        "stage_seconds": result.stage_seconds,
        "status": result.status,
        "effects": {
            "shadows": list(prep.effects.shadows),
            "reflection": prep.effects.reflection,
            "refraction": prep.effects.refraction,
            "depth": prep.effects.depth,
            "textures": prep.effects.textures,
        },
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


def method_params(args) -> tuple[str, dict]:
    """The sampling method and its parameters from the command line (validated before any rendering)."""
    from jaxss.render import grid_offsets
    from jaxss.sas import VARIANTS

    if args.method == "grid":
        grid_offsets(args.spp)
        return "grid", {"spp": args.spp}
    if args.method == "jittered":
        n = int(round(args.spp**0.5))
        if n * n != args.spp or n > 16:
            raise ValueError(f"--spp: jittered sampling needs a perfect square from 1 to 256, got {args.spp}")
        return "jittered", {"spp": args.spp, "seed": args.seed}
    if args.variant not in VARIANTS:
        raise ValueError(f"--variant: unknown variant {args.variant!r} (known: {', '.join(VARIANTS)})")
    chosen = [
        n
        for n, v in (
            ("--tau", args.tau),
            ("--rays-per-pixel", args.rays_per_pixel),
            ("--time-per-frame", args.time_per_frame),
        )
        if v is not None
    ]
    if len(chosen) > 1:
        raise ValueError(f"{' and '.join(chosen)}: give one of them")
    if args.time_per_frame is not None and not args.time_per_frame > 0:
        raise ValueError(
            f"--time-per-frame: the budget must be a positive number of seconds, got {args.time_per_frame}"
        )
    if args.rays_per_pixel is not None and not args.rays_per_pixel >= 1:
        raise ValueError(f"--rays-per-pixel: the budget must be at least 1, got {args.rays_per_pixel}")
    if args.tau is not None and not args.tau >= 0:
        raise ValueError(f"--tau: the colour threshold must be >= 0, got {args.tau}")
    return "sas", {
        "variant": args.variant,
        "tau": args.tau,
        "measure": args.measure,
        "normal_angle_deg": args.normal_angle,
        "jitter": args.jitter,
        "seed": args.seed,
    }


def cmd_render(args) -> int:
    import numpy as np

    from jaxss import atomic
    from jaxss.builtins import get_scene, list_builtins
    from jaxss.color import to_uint8
    from jaxss.render import prepare
    from jaxss.sampling import render_method

    if args.list:
        from jaxss.builtins import BUILTIN_SCENES

        for name in list_builtins():
            print(f"{name:10s} {BUILTIN_SCENES[name]}")
        return 0
    if args.scene is None:
        raise ValueError("render: name a scene (a built-in, see --list, or a .toml file)")
    method, params = method_params(args)  # validates before any work
    out = Path(args.out)
    if out.suffix.lower() != ".png":
        raise ValueError(f"--out: expected a .png path, got {args.out!r}")
    scene = get_scene(args.scene)
    prep = prepare(scene, args.width, args.height)
    budget = None
    if method == "sas" and args.rays_per_pixel is not None:
        from jaxss.sas import budget_threshold

        budget = budget_threshold(prep, args.rays_per_pixel, params["variant"], params["measure"])
        if not budget["reachable"]:
            raise ValueError(
                f"--rays-per-pixel: {args.rays_per_pixel} is below what the {params['variant']} variant needs at any "
                f"threshold ({budget['floor']:.3f})"
            )
        params["tau"] = budget["tau"]
    if method == "sas" and args.time_per_frame is not None:
        from jaxss.sas import budget_threshold_time

        tb = budget_threshold_time(
            prep, args.time_per_frame, params["variant"], params["measure"], repeats=max(args.repeats, 1)
        )
        if not tb["reachable"]:
            raise ValueError(
                f"--time-per-frame: {args.time_per_frame} s is below what the {params['variant']} variant takes at "
                f"any threshold ({tb['seconds']:.3f} s per frame here)"
            )
        params["tau"] = tb["tau"]
        budget = {
            "seconds_per_frame": args.time_per_frame,
            **{k: v for k, v in tb.items() if k != "runs"},
            "calibration_runs": [list(r) for r in tb["runs"]],
        }
    result = render_method(prep, method, repeats=args.repeats, **params)
    rec = _render_record(args.scene, prep, result, result.method)
    rec["stage_seconds"] = result.stage_seconds
    if budget is not None:
        rec["budget"] = (
            {"rays_per_pixel": args.rays_per_pixel, **budget} if "seconds_per_frame" not in budget else budget
        )
    rec.update({k: v for k, v in result.extra.items() if isinstance(v, (int, float, str))})
    atomic.write_png(out, to_uint8(result.image))
    atomic.write_npz(out.with_suffix(".npz"), image=result.image.astype(np.float32), density=result.density)
    if method == "sas":
        from jaxss.maps import write_maps

        rec["maps"] = [p.name for p in write_maps(out, result)]
    atomic.write_json(out.with_suffix(".json"), rec)
    r = result.rays
    print(
        f"{out}: {prep.width}x{prep.height} {_describe(result.method)} | {result.rays_per_pixel:.2f} rays/pixel | "
        f"rays primary {r['primary']} shadow {r['shadow']} reflection {r['reflection']} refraction "
        f"{r['refraction']} | compile {result.compile_seconds:.2f} s, run {result.run_seconds:.3f} s | {rec['device']}"
    )
    return 0


def _describe(method: dict) -> str:
    if method["name"] == "sas":
        return f"sas {method['variant']} tau {method['tau']:g} ({method['measure']})"
    return f"{method['name']} {method['spp']} spp"


def cmd_compare(args) -> int:
    import json

    import numpy as np

    from jaxss import atomic, metrics
    from jaxss.builtins import get_scene
    from jaxss.render import prepare
    from jaxss.sampling import reference

    img_path = Path(args.image)
    if not img_path.exists():
        raise ValueError(f"{img_path}: no such image")
    rec_path = img_path.with_suffix(".json")
    rec = {}
    if rec_path.exists():
        try:
            rec = json.loads(rec_path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{rec_path}: not a valid render record ({exc})") from None
    scene_name = args.scene or rec.get("scene")
    if scene_name is None:
        raise ValueError(f"{img_path}: no record beside it names the scene; pass --scene")
    npz = img_path.with_suffix(".npz")
    if npz.exists():
        with np.load(npz) as z:
            image = z["image"]
    else:
        from PIL import Image

        image = np.asarray(Image.open(img_path).convert("RGB"), np.float32) / 255.0
    h, w = image.shape[:2]
    prep = prepare(get_scene(scene_name), w, h)
    ref = reference(prep, spp=args.ref_spp)
    m = metrics.score(image, ref["image"], ref["obj"])
    m.update(
        {"image": str(img_path), "scene": scene_name, "reference": str(ref["path"]), "reference_spp": args.ref_spp}
    )
    out = img_path.with_name(img_path.stem + ".metrics.json")
    atomic.write_json(out, m)
    flip = "n/a (flip-evaluator not installed)" if m["flip"] is None else f"{m['flip']:.4f}"
    print(
        f"{img_path}: SSIM {m['ssim']:.4f} (edges {m['ssim_edges']:.4f}) | PSNR {m['psnr']:.2f} dB "
        f"(edges {m['psnr_edges']:.2f}) | FLIP {flip} | vs {ref['path'].name} -> {out}"
    )
    return 0


def cmd_sweep(args) -> int:
    from jaxss.study import sweep

    results = sweep(args.config, args.out, smoke=args.smoke, progress=not args.quiet)
    print(f"wrote {results}")
    return 0


def cmd_report(args) -> int:
    from jaxss.report import write_report

    path = write_report(args.results, args.out)
    print(f"wrote {path}")
    return 0


def cmd_demo(args) -> int:
    from jaxss.demo import PAPER_STUDY, run_demo

    study = None if args.no_study else Path(args.study) if args.study else PAPER_STUDY
    report = run_demo(Path(args.out), args.scene, args.size, args.repeats, args.ref_spp, study)
    print(report.read_text())
    print(f"wrote {report}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="jaxss", description="Selective and adaptive supersampling experiments")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("render", help="render a scene to a PNG (and a JSON record beside it)")
    r.add_argument("scene", nargs="?", help="a built-in scene name or a scene .toml file")
    r.add_argument("--list", action="store_true", help="list the built-in scenes and exit")
    r.add_argument("--method", choices=["grid", "jittered", "sas"], default="grid", help="sampling method")
    r.add_argument("--spp", type=_positive_int("--spp"), default=1, help="samples per pixel (a perfect square)")
    r.add_argument("--seed", type=int, default=0, help="jitter seed (jittered; sas with --jitter)")
    r.add_argument("--variant", default="both", help="sas: geometry, color, both or features")
    r.add_argument("--tau", type=float, default=None, help="sas: colour threshold (default: the measure's)")
    r.add_argument("--measure", default="max_channel", choices=["max_channel", "luminance", "delta_e2000"])
    r.add_argument("--normal-angle", type=float, default=30.0, help="sas features: normal test angle, degrees")
    r.add_argument("--jitter", action="store_true", help="sas: jitter the extra rays within their cells")
    r.add_argument(
        "--rays-per-pixel", type=float, default=None, help="sas: pick the smallest tau within this budget (no tracing)"
    )
    r.add_argument(
        "--time-per-frame",
        type=float,
        default=None,
        help="sas: pick the smallest tau whose measured frame time fits this many seconds (real timed runs)",
    )
    r.add_argument("--width", type=_positive_int("--width"), default=256)
    r.add_argument("--height", type=_positive_int("--height"), default=256)
    r.add_argument("--out", default="out/render.png", help="PNG path; the record goes to the same name .json")
    r.add_argument("--repeats", type=_positive_int("--repeats"), default=1, help="timed runs after warm-up")
    r.set_defaults(func=cmd_render)
    c = sub.add_parser("compare", help="score a rendered image against its scene's reference")
    c.add_argument("image", help="a PNG written by `jaxss render` (its .json and .npz are read when present)")
    c.add_argument("--scene", default=None, help="the scene, when no record lies beside the image")
    c.add_argument("--ref-spp", type=_positive_int("--ref-spp"), default=256, help="reference samples per pixel")
    c.set_defaults(func=cmd_compare)
    w = sub.add_parser("sweep", help="run a study config: one JSONL row per run, resumable")
    w.add_argument("config", help="a study config, e.g. experiments/configs/paper.toml")
    w.add_argument("--smoke", action="store_true", help="the config's smoke mode (seconds)")
    w.add_argument("--out", default=None, help="results folder (default out/studies/NAME[-smoke])")
    w.add_argument("--quiet", action="store_true", help="no progress bar")
    w.set_defaults(func=cmd_sweep)
    rp = sub.add_parser("report", help="figures and a Markdown report (SSIM against time and rays) from sweep rows")
    rp.add_argument("results", help="a results.jsonl written by `jaxss sweep`, or its folder")
    rp.add_argument("--out", default=None, help="report folder (default: report/ beside the results)")
    rp.set_defaults(func=cmd_report)
    d = sub.add_parser("demo", help="the main job: render the default scene, write images and a report")
    d.add_argument("--out", default="out/demo")
    d.add_argument("--scene", default="bunny")
    d.add_argument("--size", type=_positive_int("--size"), default=256)
    d.add_argument("--repeats", type=_positive_int("--repeats"), default=3)
    d.add_argument("--ref-spp", type=_positive_int("--ref-spp"), default=256, help="reference samples per pixel")
    d.add_argument("--study", default=None, help="study config whose smoke mode runs on the scene (default: paper)")
    d.add_argument("--no-study", action="store_true", help="skip the smoke study")
    d.set_defaults(func=cmd_demo)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (SceneError, ValueError, OSError) as exc:
        print(f"jaxss: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
