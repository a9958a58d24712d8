"""The `jaxss` command line: the parser and `main`.

Bad input ends with one line on stderr naming the problem and exit status 2, never a traceback, and leaves no
half-written file behind.
"""

from __future__ import annotations

import argparse
import os
import sys

from jaxss.cli._commands import (
    _positive_int,
    add_method_options,
    cmd_compare,
    cmd_demo,
    cmd_export_mitsuba,
    cmd_render,
    cmd_report,
    cmd_sweep,
)
from jaxss.io import InputError
from jaxss.render import UNIT_BLOCKS
from jaxss.sampling import METHODS, load_methods
from jaxss.scene import DEFAULT_SCENE


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``jaxss`` and its subcommands."""
    p = argparse.ArgumentParser(prog="jaxss", description="Selective and adaptive supersampling experiments")
    p.add_argument(
        "--no-compile-cache",
        action="store_true",
        help="do not keep compiled programs on disk (default: kept under the jaxss cache folder, $JAXSS_CACHE/xla; "
        "JAXSS_COMPILE_CACHE=0 turns it off too)",
    )
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("render", help="render a scene to a PNG (and a JSON record beside it)")
    r.add_argument("scene", nargs="?", help="a built-in scene name or a scene .toml file")
    r.add_argument("--list", action="store_true", help="list the built-in scenes and exit")
    r.add_argument(
        "--method",
        choices=list(METHODS),
        default="grid",
        help="sampling method: " + "; ".join(f"{m.name}: {m.doc}" for m in METHODS.values()),
    )
    add_method_options(r)
    r.add_argument(
        "--rays-per-pixel",
        type=float,
        default=None,
        help="a method with a budget (sas): pick its parameter within this many camera rays per pixel (sas: the "
        "smallest tau, no tracing)",
    )
    r.add_argument(
        "--time-per-frame",
        type=float,
        default=None,
        help="a method with a budget (sas): pick its parameter whose measured frame time fits this many seconds "
        "(sas: the smallest tau, real timed runs)",
    )
    r.add_argument("--width", type=_positive_int("--width"), default=256)
    r.add_argument("--height", type=_positive_int("--height"), default=256)
    r.add_argument("--out", default="out/render.png", help="PNG path; the record goes to the same name .json")
    r.add_argument("--repeats", type=_positive_int("--repeats"), default=1, help="timed runs after warm-up")
    r.add_argument(
        "--devices",
        type=_positive_int("--devices"),
        default=1,
        help="shard the frame's ray blocks over this many devices (the image is the one-device image, bit for bit)",
    )
    r.add_argument(
        "--unit-blocks",
        type=_positive_int("--unit-blocks"),
        default=UNIT_BLOCKS,
        help=f"blocks of 64 camera rays per work unit, the shape dealt to devices (default {UNIT_BLOCKS})",
    )
    r.add_argument(
        "--score",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="also score the image against the scene's reference and give its equivalent spp along the uniform "
        "curves (both rendered once per scene, size and code, then read from the cache; default: not scored)",
    )
    r.add_argument("--ref-spp", type=_positive_int("--ref-spp"), default=256, help="reference samples per pixel")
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
    w.add_argument(
        "--ray",
        nargs="?",
        const="local",
        default=None,
        metavar="ADDRESS",
        help="run the runs as Ray tasks: on a local Ray instance over every core (no ADDRESS), or on a running "
        "cluster ('auto' or ray://HOST:PORT); needs the cluster extra",
    )
    w.add_argument("--ray-workers", type=_positive_int("--ray-workers"), default=None, help="local Ray: CPUs")
    w.add_argument(
        "--ray-timers",
        type=_positive_int("--ray-timers"),
        default=1,
        help="local Ray: timed tasks at once (default 1, so timed runs never share cores; rows record it)",
    )
    w.set_defaults(func=cmd_sweep)
    rp = sub.add_parser("report", help="figures and a Markdown report (SSIM against time and rays) from sweep rows")
    rp.add_argument("results", help="a results.jsonl written by `jaxss sweep`, or its folder")
    rp.add_argument("--out", default=None, help="report folder (default: report/ beside the results)")
    rp.add_argument(
        "--readme",
        default=None,
        help="also regenerate the generated blocks of this Markdown file (e.g. README.md) from the files they name",
    )
    rp.add_argument(
        "--readme-maps",
        action="store_true",
        help="first render the SAS setting whose flag and density maps the README shows (its figures block)",
    )
    rp.set_defaults(func=cmd_report)
    d = sub.add_parser("demo", help="the main job: render the default scene, write images and a report")
    d.add_argument("--out", default="out/demo")
    d.add_argument("--scene", default=DEFAULT_SCENE)
    d.add_argument("--size", type=_positive_int("--size"), default=256)
    d.add_argument("--repeats", type=_positive_int("--repeats"), default=3)
    d.add_argument("--ref-spp", type=_positive_int("--ref-spp"), default=256, help="reference samples per pixel")
    d.add_argument("--study", default=None, help="study config whose smoke mode runs on the scene (default: paper)")
    d.add_argument("--no-study", action="store_true", help="skip the smoke study")
    d.set_defaults(func=cmd_demo)
    x = sub.add_parser(
        "export-mitsuba",
        help="write a scene for Mitsuba 3: the coverage or direct-light integrand both renderers compute",
    )
    x.add_argument("scene", help="a built-in scene name or a scene .toml file")
    x.add_argument("out", help="output folder: scene.xml and meshes/")
    x.add_argument("--integrand", choices=["coverage", "direct"], default="direct")
    x.add_argument("--width", type=_positive_int("--width"), default=256)
    x.add_argument("--height", type=_positive_int("--height"), default=256)
    x.add_argument("--spp", type=_positive_int("--spp"), default=64, help="stratified samples per pixel (a square)")
    x.set_defaults(func=cmd_export_mitsuba)
    return p


def enable_compile_cache(enabled: bool = True) -> str | None:
    """Keep compiled programs on disk so a second run of the same scene and size starts without compiling.

    JAX's persistent compilation cache, under the jaxss cache folder (``$JAXSS_CACHE/xla``, default
    ``~/.cache/jaxss/xla``). A folder already set for JAX (``JAX_COMPILATION_CACHE_DIR``) is kept.

    Args:
        enabled: False (``--no-compile-cache``), or the environment variable ``JAXSS_COMPILE_CACHE=0``, leaves
            the cache off.

    Returns:
        The cache folder in use, or None when off.
    """
    import jax

    from jaxss.sampling import cache_dir

    if not enabled or os.environ.get("JAXSS_COMPILE_CACHE", "1") == "0":
        return None
    current = jax.config.jax_compilation_cache_dir
    if current:
        return str(current)
    folder = cache_dir() / "xla"
    folder.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(folder))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)
    return str(folder)


def main(argv=None) -> int:
    """Run ``jaxss`` with `argv` (default: the process's arguments); returns the exit status (2: bad input).

    The modules named in ``JAXSS_METHODS`` (comma-separated module names or ``.py`` files) are imported first,
    so the methods they register (`jaxss.sampling.register_method`) have their options, configs and reports.

    Args:
        argv: the arguments after ``jaxss`` (None: ``sys.argv[1:]``).
    """
    try:
        load_methods()
    except InputError as exc:
        print(f"jaxss: error: {exc}", file=sys.stderr)
        return 2
    parser = build_parser()
    args = parser.parse_args(argv)
    enable_compile_cache(not args.no_compile_cache)
    try:
        return args.func(args)
    except InputError as exc:  # bad input, named in the message: one line; anything else is a fault (traceback)
        print(f"jaxss: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
