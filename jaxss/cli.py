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
        "run_seconds_all": result.run_seconds_all,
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


def cmd_render(args) -> int:
    from jaxss import atomic
    from jaxss.builtins import get_scene, list_builtins
    from jaxss.color import to_uint8
    from jaxss.render import grid_offsets, prepare, render_samples

    if args.list:
        from jaxss.builtins import BUILTIN_SCENES

        for name in list_builtins():
            print(f"{name:10s} {BUILTIN_SCENES[name]}")
        return 0
    if args.scene is None:
        raise ValueError("render: name a scene (a built-in, see --list, or a .toml file)")
    offsets = grid_offsets(args.spp)  # validates spp before any work
    out = Path(args.out)
    if out.suffix.lower() != ".png":
        raise ValueError(f"--out: expected a .png path, got {args.out!r}")
    scene = get_scene(args.scene)
    prep = prepare(scene, args.width, args.height)
    result = render_samples(prep, offsets, repeats=args.repeats)
    rec = _render_record(args.scene, prep, result, {"name": "grid", "spp": args.spp})
    atomic.write_png(out, to_uint8(result.image))
    atomic.write_json(out.with_suffix(".json"), rec)
    r = result.rays
    print(
        f"{out}: {prep.width}x{prep.height} grid {args.spp} spp | rays primary {r['primary']} shadow {r['shadow']} "
        f"reflection {r['reflection']} refraction {r['refraction']} | compile {result.compile_seconds:.2f} s, "
        f"run {result.run_seconds:.3f} s | {rec['device']}"
    )
    return 0


def cmd_demo(args) -> int:
    from jaxss.demo import run_demo

    report = run_demo(Path(args.out), args.scene, args.size, args.repeats)
    print(report.read_text())
    print(f"wrote {report}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="jaxss", description="Selective and adaptive supersampling experiments")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("render", help="render a scene to a PNG (and a JSON record beside it)")
    r.add_argument("scene", nargs="?", help="a built-in scene name or a scene .toml file")
    r.add_argument("--list", action="store_true", help="list the built-in scenes and exit")
    r.add_argument("--spp", type=_positive_int("--spp"), default=1, help="samples per pixel (a perfect square)")
    r.add_argument("--width", type=_positive_int("--width"), default=256)
    r.add_argument("--height", type=_positive_int("--height"), default=256)
    r.add_argument("--out", default="out/render.png", help="PNG path; the record goes to the same name .json")
    r.add_argument("--repeats", type=_positive_int("--repeats"), default=1, help="timed runs after warm-up")
    r.set_defaults(func=cmd_render)
    d = sub.add_parser("demo", help="the main job: render the default scene, write images and a report")
    d.add_argument("--out", default="out/demo")
    d.add_argument("--scene", default="bunny")
    d.add_argument("--size", type=_positive_int("--size"), default=256)
    d.add_argument("--repeats", type=_positive_int("--repeats"), default=3)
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
