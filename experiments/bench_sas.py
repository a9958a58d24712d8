"""Accuracy and time of SAS against the uniform grids, per built-in scene; refinement cost against flags.

Usage:  python experiments/bench_sas.py [--size 512] [--scenes bunny,fence,...] [--repeats 5] [--ref-spp 256]
                                        [--json out/bench_sas.json]

Table 1, per scene: the grid at 1, 4, 9 and 16 spp and SAS with each variant at its default threshold:
SSIM and PSNR against the reference (jittered, cached), rays per pixel, median time per frame (compile apart)
and SAS per-stage times; the last columns compare with the 16-spp grid (SSIM difference, share of its rays
and of its time).
Table 2, on the first scene: refinement time against the number of flagged quadrants (random flags at a
range of fractions), which must follow the flags, not the image.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from jaxss import metrics
from jaxss.io import provenance
from jaxss.render import prepare
from jaxss.sampling import reference, render_method
from jaxss.sampling.sas import SASSetting, render_sas
from jaxss.scene import get_scene, list_builtins

VARIANTS = ("geometry", "color", "both", "features")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--scenes", default=",".join(list_builtins()))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--ref-spp", type=int, default=256)
    ap.add_argument("--json", default=None)
    ap.add_argument("--skip-scaling", action="store_true")
    args = ap.parse_args(argv)
    scenes = [s for s in args.scenes.split(",") if s]
    print(
        f"# SAS benchmark at {args.size}x{args.size}, median of {args.repeats} frames, "
        f"reference jittered {args.ref_spp} spp"
    )
    print(f"# {provenance.banner()}")
    rows = []
    for name in scenes:
        t0 = time.perf_counter()
        prep = prepare(get_scene(name), args.size, args.size)
        ref = reference(prep, spp=args.ref_spp)
        print(f"\n## {name}: reference {'cached' if ref.cached else 'rendered'} ({time.perf_counter() - t0:.0f} s)")
        print(
            f"{'method':24s} {'rays/px':>8s} {'time s':>8s} {'SSIM':>7s} {'SSIMedge':>8s} {'PSNR':>6s} "
            f"{'dSSIM16':>8s} {'rays%16':>7s} {'time%16':>7s}  stages (s)"
        )
        runs = [("grid", {"spp": s}, f"grid {s}") for s in (1, 4, 9, 16)]
        runs += [("sas", {"variant": v}, f"sas {v}") for v in VARIANTS]
        scene_rows = []
        for method, params, label in runs:
            res = render_method(prep, method, repeats=args.repeats, **params)
            sc = metrics.score(res.image, ref.image, ref.obj)
            row = {
                "scene": name,
                "label": label,
                "method": res.method,
                "rays_per_pixel": res.rays_per_pixel,
                "rays": res.rays,
                "seconds": res.run_seconds,
                "compile_seconds": res.compile_seconds,
                "stage_seconds": res.stage_seconds,
                "flagged_fraction": res.extra.get("flagged_fraction"),
                **{k: sc[k] for k in ("ssim", "ssim_edges", "psnr", "psnr_edges", "flip")},
            }
            scene_rows.append(row)
        g16 = next(r for r in scene_rows if r["label"] == "grid 16")
        for r in scene_rows:
            r["dssim_vs_grid16"] = r["ssim"] - g16["ssim"]
            r["rays_share_grid16"] = r["rays_per_pixel"] / g16["rays_per_pixel"]
            r["time_share_grid16"] = r["seconds"] / g16["seconds"]
            st = ""
            if r["method"]["name"] == "sas":
                st = " ".join(f"{k}={v:.3f}" for k, v in r["stage_seconds"].items() if k != "frame")
                st += f" flagged={100 * r['flagged_fraction']:.1f}%"
            print(
                f"{r['label']:24s} {r['rays_per_pixel']:8.2f} {r['seconds']:8.3f} {r['ssim']:7.4f} "
                f"{r['ssim_edges']:8.4f} {r['psnr']:6.2f} {r['dssim_vs_grid16']:+8.4f} "
                f"{100 * r['rays_share_grid16']:6.1f}% {100 * r['time_share_grid16']:6.1f}%  {st}"
            )
        rows += scene_rows

    scaling = []
    if not args.skip_scaling:
        name = scenes[0]
        prep = prepare(get_scene(name), args.size, args.size)
        print(f"\n## refinement time against flagged quadrants ({name}, random flags)")
        print(f"{'flagged':>8s} {'quadrants':>10s} {'iters':>5s} {'refine s':>9s} {'frame s':>8s} {'refine/100%':>11s}")
        rng = np.random.default_rng(0)
        for frac in (0.01, 0.05, 0.10, 0.25, 0.50, 1.00):
            flags = rng.uniform(size=(args.size, args.size, 4)) < frac
            if frac == 1.0:
                flags[:] = True
            res = render_sas(prep, SASSetting("both"), repeats=args.repeats, flags_override=flags)
            scaling.append(
                {
                    "fraction": frac,
                    "quadrants": int(flags.sum()),
                    "refine_seconds": res.stage_seconds["refinement"],
                    "frame_seconds": res.stage_seconds["frame"],
                    "iterations": res.extra["refine_iterations"],
                }
            )
        full = scaling[-1]["refine_seconds"]
        for s in scaling:
            s["share_of_full"] = s["refine_seconds"] / full
            print(
                f"{100 * s['fraction']:7.0f}% {s['quadrants']:10d} {s['iterations']:5d} {s['refine_seconds']:9.3f} "
                f"{s['frame_seconds']:8.3f} {s['share_of_full']:11.3f}"
            )
    if args.json:
        from jaxss.io import atomic

        atomic.write_json(args.json, {"rows": rows, "scaling": scaling, "size": args.size, **provenance.record()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
