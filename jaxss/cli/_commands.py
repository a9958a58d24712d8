"""The `jaxss` subcommands: render, compare, sweep, report and demo.

The subcommands render, score and time; the reports on what they did (a render's record, the demo's and a
sweep's report) are written by `jaxss.study`.

Bad input ends with a `jaxss.io.InputError` (`UsageError` for an option, `SceneError`, `ConfigError`, ...)
whose message names the option, file, key or value; `jaxss.cli._main` prints it as one line and exits with
status 2. Any other exception is a fault of the program: its traceback is printed and the status is 1.
Outputs are written to a temporary name and renamed, so nothing is left half-written.
"""

from __future__ import annotations

import argparse
import glob
import json
import sys
import time
from pathlib import Path

import numpy as np

from jaxss import metrics
from jaxss.cli._demo import PAPER_STUDY, run_demo
from jaxss.cli._errors import UsageError
from jaxss.cli._warn import warn_status
from jaxss.io import atomic, samples_progress
from jaxss.render import block_mesh, prepare, to_uint8
from jaxss.sampling import METHODS, Param, ParamError, get_method, reference, render_method
from jaxss.scene import BUILTIN_SCENES, export_mitsuba, get_scene, list_builtins
from jaxss.study import (
    FAILED,
    STALE,
    RayOptions,
    count_stale,
    equal_quality,
    measured_curves,
    read_failures,
    render_readme_maps,
    sweep,
    update_readme,
    write_maps,
    write_render_report,
    write_report,
)
from jaxss.trace import status_names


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


def flag(param: str) -> str:
    """The command-line option of a method parameter (``normal_angle_deg`` -> ``--normal-angle-deg``)."""
    return "--" + param.replace("_", "-")


def _option_type(p: Param):
    """The text-to-value converter of a parameter's option: the schema's kind; lists are comma-separated."""
    name = flag(p.name)

    def convert(text: str, kind=p.kind, each=p.each):
        if kind in (tuple, list):
            parts = [t.strip() for t in text.split(",") if t.strip()]
            if kind is list and each is not None:
                return [convert(t, each.kind, each.each) for t in parts]
            return parts
        if kind is int:
            try:
                return int(text)
            except ValueError:
                raise argparse.ArgumentTypeError(f"{name} expects an integer, got {text!r}") from None
        if kind is float:
            try:
                return float(text)
            except ValueError:
                raise argparse.ArgumentTypeError(f"{name} expects a number, got {text!r}") from None
        return text

    return convert


def _describe_param(p: Param) -> str:
    bits = [p.doc]
    if p.choices is not None:
        bits.append("one of " if p.kind is not tuple else "comma-separated, from ")
        bits[-1] += ", ".join(map(str, p.choices))
    if p.low is not None or p.high is not None:
        lo = "-inf" if p.low is None else f"{p.low:g}"
        hi = "inf" if p.high is None else f"{p.high:g}"
        bits.append(f"range {lo} to {hi}")
    bits.append(f"default {p.default}")
    return "; ".join(bits)


def add_method_options(parser) -> None:
    """Add an option for every parameter of every registered method, from the schemas.

    A parameter several methods share (``spp``, ``seed``) is one option whose help names each method's meaning,
    range and default. Options default to None, so `method_params` knows which were given: a given option the
    chosen method does not take is an error naming that method's options.
    """
    by: dict[str, list] = {}
    for m in METHODS.values():
        for p in m.params:
            by.setdefault(p.name, []).append((m, p))
    group = parser.add_argument_group("method parameters (from each method's schema; see --method)")
    for name, entries in by.items():
        first = entries[0][1]
        distinct = []  # the distinct entries (by identity: a shared entry is one text)
        for _, q in entries:
            if not any(q is d for d in distinct):
                distinct.append(q)
        text = " | ".join(f"{', '.join(mm.name for mm, q in entries if q is p)}: {_describe_param(p)}"
                          for p in distinct)  # fmt: skip
        if first.kind is bool:
            group.add_argument(flag(name), action=argparse.BooleanOptionalAction, default=None, help=text)
        else:
            group.add_argument(flag(name), type=_option_type(first), default=None, metavar=name.upper(), help=text)


def method_params(args) -> tuple[str, dict, dict]:
    """The sampling method, its parameters and its budget from the command line, checked before any work.

    The options of the method's schema that were given are its parameters (the rest take the schema's
    defaults); a given option of another method's schema is an error naming the method's own options.

    Args:
        args: the parsed ``jaxss render`` options.

    Returns:
        (method name, the parameters given, the budget: ``{"rays_per_pixel": v}``, ``{"time_per_frame": v}`` or
        ``{}``).

    Raises:
        UsageError: a bad option; the message starts with the option (``--spp: ...``).
    """
    method = get_method(args.method)
    given = {}
    for m in METHODS.values():
        for p in m.params:
            v = getattr(args, p.name, None)
            if v is not None:
                given[p.name] = v
    foreign = [k for k in given if k not in method.param_names]
    if foreign:
        own = ", ".join(flag(k) for k in method.param_names) or "none"
        raise UsageError(f"{flag(foreign[0])}: method {method.name!r} takes no such option (its options: {own})")
    try:
        method.parse(given)
    except ParamError as exc:
        raise UsageError(f"{flag(exc.param)}: {exc.problem}") from None
    budget = {k: v for k, v in (("rays_per_pixel", args.rays_per_pixel), ("time_per_frame", args.time_per_frame))
              if v is not None}  # fmt: skip
    if budget and method.budget is None:
        takes = ", ".join(m.name for m in METHODS.values() if m.budget is not None) or "none"
        first = flag(next(iter(budget)))
        raise UsageError(f"{first}: method {method.name!r} takes no budget (methods that do: {takes})")
    chosen = [flag(k) for k in method.budget_picks if k in given] + [flag(k) for k in budget] if budget else []
    if len(chosen) > 1:
        raise UsageError(f"{' and '.join(chosen)}: give one of them (a budget picks {', '.join(method.budget_picks)})")
    if "time_per_frame" in budget and not budget["time_per_frame"] > 0:
        raise UsageError(
            f"--time-per-frame: the budget must be a positive number of seconds, got {budget['time_per_frame']}"
        )
    if "rays_per_pixel" in budget and not budget["rays_per_pixel"] >= 1:
        raise UsageError(f"--rays-per-pixel: the budget must be at least 1, got {budget['rays_per_pixel']}")
    return method.name, given, budget


def cmd_render(args) -> int:
    """``jaxss render``: one image, its record (.json), arrays (.npz) and, for an adaptive method such as SAS,
    flag and density maps; a failing render leaves none of them behind."""
    if args.list:
        for name in list_builtins():
            print(f"{name:10s} {BUILTIN_SCENES[name]}")
        return 0
    if args.scene is None:
        raise UsageError("render: name a scene (a built-in, see --list, or a .toml file)")
    name, params, asked = method_params(args)  # validates before any work
    method = get_method(name)
    out = Path(args.out)
    if out.suffix.lower() != ".png":
        raise UsageError(f"--out: expected a .png path, got {args.out!r}")
    scene = get_scene(args.scene)
    prep = prepare(scene, args.width, args.height, mesh=_device_mesh(args.devices), unit_blocks=args.unit_blocks)
    budget = None
    if asked:
        try:
            params, budget = method.budget(prep, params, repeats=args.repeats, **asked)
        except ParamError as exc:
            raise UsageError(f"{flag(exc.param)}: {exc.problem}") from None
    result = render_method(prep, name, repeats=args.repeats, **params)
    scored = _score(prep, result, args.ref_spp) if args.score else None
    eq_text = " | not scored (--score scores it)"
    if scored is not None:
        eq = scored["equal_quality"]["equivalent_spp"]
        eq_text = " | equivalent spp " + ", ".join(f"{m} {v[1]}" for m, v in eq.items())
        eq_text += f" | vs {'cached ' if scored['reference_cached'] else ''}reference {Path(scored['reference']).name}"
    describe = method.label({"method": name, **method.canonical_params(params)})
    started = time.time()
    try:
        atomic.write_png(out, to_uint8(result.image))
        atomic.write_npz(out.with_suffix(".npz"), image=result.image.astype(np.float32), density=result.density)
        maps = [p.name for p in write_maps(out, result)] if result.flags is not None else None
        rec = write_render_report(
            out.with_suffix(".json"), args.scene, prep, result, args.devices, budget, scored, maps
        )
    except BaseException:  # nothing of a failed render is left behind: what this command wrote is removed
        for p in [
            out,
            out.with_suffix(".npz"),
            out.with_suffix(".json"),
            *out.parent.glob(glob.escape(out.stem) + "_*.png"),
        ]:
            if p.exists() and p.stat().st_mtime >= started - 1.0:
                p.unlink()
        raise
    r = result.rays
    n_dropped = result.extra.get("dropped_branches", 0)
    w = result.extra.get("dropped_weight_per_ray", 0.0)
    dropped = f" (dropped at the stream limit: {n_dropped}, throughput {w:.2e} per camera ray)" if n_dropped else ""
    print(
        f"{out}: {prep.width}x{prep.height} {describe} | {result.rays_per_pixel:.2f} rays/pixel | "
        f"rays primary {r['primary']} shadow {r['shadow']} reflection {r['reflection']} refraction "
        f"{r['refraction']}{dropped} | compile {result.compile_seconds:.2f} s, run {result.run_seconds:.3f} s | "
        f"status {', '.join(result.status_names) or 'ok'}{eq_text} | {rec['device']}"
    )
    warn_status(str(out), result.status)
    if budget is not None and budget.get("status"):
        warn_status(f"{out} (budget calibration)", budget["status"])
    return 0


def _score(prep, result, ref_spp: int) -> dict:
    """A render's score against the reference and its equal-quality record against the measured curves."""
    shown, close = samples_progress(f"reference {prep.scene.name} {prep.width}x{prep.height}, jittered {ref_spp} spp")
    ref = reference(prep, spp=ref_spp, progress=shown)
    close()
    if ref.status:
        warn_status(f"reference {ref.path}", ref.status)
    sc = metrics.score(result.image, ref.image, ref.obj)
    measured = measured_curves(prep, ref, ref_spp)
    row = {
        "run": {"width": prep.width, "height": prep.height},
        "ssim": sc["ssim"],
        "run_seconds": result.run_seconds,
        "rays_per_pixel": result.rays_per_pixel,
        "rays": result.rays,
    }
    return {
        "score": {k: v for k, v in sc.items() if k != "ssim_settings"},
        "reference": str(ref.path),
        "reference_cached": ref.cached,
        "reference_spp": ref_spp,
        "equal_quality": equal_quality(row, measured["curves"]),
        "uniform_curves": {"cache": measured["cache"], "cached": measured["cached"], "commit": measured["commit"]},
    }


def _read_scored(path: Path) -> np.ndarray:
    """The display image in the file named: a PNG (8-bit) or a render's ``.npz`` (its float ``image``)."""
    try:
        if path.suffix.lower() == ".npz":
            with np.load(path) as z:
                image = np.asarray(z["image"], np.float32)
        else:
            from PIL import Image

            with Image.open(path) as im:
                image = np.asarray(im.convert("RGB"), np.float32) / 255.0
    except (OSError, ValueError, KeyError) as exc:
        raise UsageError(f"{path}: not a readable image ({type(exc).__name__}: {exc})") from None
    if image.ndim != 3 or image.shape[2] != 3:
        raise UsageError(f"{path}: expected an RGB image, got shape {image.shape}")
    if not np.all(np.isfinite(image)):
        raise UsageError(f"{path}: the image holds NaN or Inf values")
    return image


def cmd_compare(args) -> int:
    """``jaxss compare``: score the image file named (PNG, or a render's ``.npz``) against its scene's reference."""
    img_path = Path(args.image)
    if not img_path.exists():
        raise UsageError(f"{img_path}: no such image")
    rec_path = img_path.with_suffix(".json")
    rec = {}
    if rec_path.exists():
        try:
            rec = json.loads(rec_path.read_text())
        except json.JSONDecodeError as exc:
            raise UsageError(f"{rec_path}: not a valid render record ({exc})") from None
    scene_name = args.scene or rec.get("scene")
    if scene_name is None:
        raise UsageError(f"{img_path}: no record beside it names the scene; pass --scene")
    image = _read_scored(img_path)
    h, w = image.shape[:2]
    prep = prepare(get_scene(scene_name), w, h)
    shown, close = samples_progress(f"reference {prep.scene.name} {w}x{h}, jittered {args.ref_spp} spp")
    ref = reference(prep, spp=args.ref_spp, progress=shown)
    close()
    if ref.status:
        warn_status(f"reference {ref.path}", ref.status)
    m = metrics.score(image, ref.image, ref.obj)
    m.update({"image": str(img_path), "scene": scene_name, "reference": str(ref.path), "reference_spp": args.ref_spp})
    m["reference_status"] = None if ref.status is None else status_names(ref.status)
    out = img_path.with_name(img_path.stem + ".metrics.json")
    atomic.write_json(out, m)
    flip = "n/a (flip-evaluator not installed)" if m["flip"] is None else f"{m['flip']:.4f}"
    print(
        f"{img_path} ({'float image of the .npz' if img_path.suffix.lower() == '.npz' else '8-bit PNG'}): "
        f"SSIM {m['ssim']:.4f} (edges {m['ssim_edges']:.4f}) | PSNR {m['psnr']:.2f} dB "
        f"(edges {m['psnr_edges']:.2f}) | FLIP {flip} | vs {ref.path.name} -> {out}"
    )
    return 0


def _device_mesh(n: int):
    """A mesh over the first `n` devices for `--devices` (None for one), or a ValueError naming the option."""
    import jax

    if n == 1:
        return None
    devices = jax.devices()
    if n > len(devices):
        raise UsageError(f"--devices: {n} asked for, but JAX sees {len(devices)} ({', '.join(map(str, devices))})")
    return block_mesh(devices[:n])


def cmd_sweep(args) -> int:
    """``jaxss sweep``: run a study config (resumable)."""
    ray = None
    if args.ray is not None:
        address = None if args.ray == "local" else args.ray
        ray = RayOptions(address=address, workers=args.ray_workers, timers=args.ray_timers)
    results = sweep(args.config, args.out, smoke=args.smoke, progress=not args.quiet, ray=ray)
    print(f"wrote {results}")
    failed = read_failures(results.parent)
    if failed:
        print(
            f"jaxss: {len(failed)} run(s) failed (listed with their errors in {results.parent / FAILED}); "
            "the same command tries them again",
            file=sys.stderr,
        )
        return 1
    return 0


def cmd_report(args) -> int:
    """``jaxss report``: figures and report.md from a sweep's rows."""
    path = write_report(args.results, args.out)
    if args.readme_maps:
        folder = Path(args.results) if Path(args.results).is_dir() else Path(args.results).parent
        drawn = render_readme_maps(folder)
        print(f"wrote {drawn}" if drawn else f"{folder}: no SAS setting matches the 16-spp grid; no maps drawn")
    text = path.read_text()
    summary = text[text.index("## Summary") :].split("\n## ")[0] if "## Summary" in text else ""
    print(summary.rstrip() + "\n")  # the equivalent spp and the equal-quality ratios, per scene
    folder = Path(args.results) if Path(args.results).is_dir() else Path(args.results).parent
    if count_stale(folder):
        print(f"{count_stale(folder)} stale rows kept aside in {folder / STALE} (not read)")
    print(f"wrote {path}")
    if args.readme:
        _, changed = update_readme(args.readme)
        print(
            f"{args.readme}: "
            + (f"regenerated {', '.join(changed)}" if changed else "every generated block up to date")
        )
    return 0


def cmd_demo(args) -> int:
    """``jaxss demo``: the main job (see `jaxss.cli.run_demo`)."""
    study = None if args.no_study else Path(args.study) if args.study else PAPER_STUDY
    report = run_demo(Path(args.out), args.scene, args.size, args.repeats, args.ref_spp, study)
    print(report.read_text())
    print(f"wrote {report}")
    return 0


def cmd_export_mitsuba(args) -> int:
    """``jaxss export-mitsuba``: the scene's cross-check integrand as a Mitsuba 3 XML scene with its meshes."""
    scene = get_scene(args.scene)
    xml = export_mitsuba(scene, Path(args.out), args.width, args.height, args.integrand, args.spp)
    print(f"wrote {xml} ({args.integrand}, {args.width}x{args.height}, {args.spp} spp): render it with `mitsuba {xml}`")
    return 0
