"""Refinement cost per ray against the 16-spp grid's cost per ray, timed interleaved in one process.

Usage:  python experiments/bench_refine.py [--scenes bunny,fence] [--size 512] [--rounds 5] [--json out.json]
                                           [--out out.txt]

Per scene: SAS (`both`, default threshold), SAS with every quadrant flagged (its refinement traces exactly the
16-spp grid's rays) and the 16-spp grid, alternated for `rounds` rounds (warm-up apart, one timed frame each per
round). The refinement's cost per camera ray is its stage time over the rays it traced (four per flagged
quadrant; shading and shadow rays included, as in the grid's frame); the grid's is its frame time over its
16 W H camera rays. Printed as medians with min-max, the ratios of the medians, and the lanes the refinement
computed beside the rays it traced (the last chunk's padding). With every quadrant flagged the ratio measures
the refinement's own overhead; with the real flags it also holds where the flagged rays are (silhouettes and
shadow edges, whose tiles and light cells hold more triangles than the average pixel's).
Performance claims are ratios from one run on one machine; the header names device, JAX version and commit.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from _printed import printed_to

from jaxss.io import provenance
from jaxss.render import prepare
from jaxss.sampling import render_grid
from jaxss.sampling.sas import SASSetting, render_sas
from jaxss.scene import get_scene


def spread(xs):
    return f"{np.median(xs) * 1e9:7.1f} ns ({min(xs) * 1e9:.1f}-{max(xs) * 1e9:.1f})"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="bunny,fence")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--json", default=None)
    ap.add_argument("--out", default=None, help="also write the printed lines to this file (atomically)")
    args = ap.parse_args(argv)
    with printed_to(args.out):
        return bench(args)


def bench(args) -> int:
    w = h = args.size
    print(f"# refinement cost per ray against the 16-spp grid, {w}x{h}, {args.rounds} interleaved rounds")
    print(f"# {provenance.banner()}")
    rows = []
    for name in args.scenes.split(","):
        prep = prepare(get_scene(name), w, h)
        render_grid(prep, 16, repeats=0)  # compile both before the rounds
        both = SASSetting("both")
        render_sas(prep, both, repeats=0)
        every = np.ones((h, w, 4), bool)
        render_sas(prep, both, repeats=0, flags_override=every)
        ref_ray, all_ray, grid_ray, extra = [], [], [], None
        for _ in range(args.rounds):
            s = render_sas(prep, both, repeats=1)
            a = render_sas(prep, both, repeats=1, flags_override=every)
            g = render_grid(prep, 16, repeats=1)
            n_ref = s.rays["primary"] - w * h
            ref_ray.append(s.stage_seconds["refinement"] / max(n_ref, 1))
            all_ray.append(a.stage_seconds["refinement"] / (a.rays["primary"] - w * h))
            grid_ray.append(g.run_seconds / g.rays["primary"])
            extra = (s.extra, n_ref, s.stage_seconds)
        sx, n_ref, stages = extra
        ratio = float(np.median(ref_ray) / np.median(grid_ray))
        ratio_all = float(np.median(all_ray) / np.median(grid_ray))
        print(f"\n## {name}: {sx['flagged_quadrants']} flagged quadrants ({100 * sx['flagged_fraction']:.1f}%)")
        print(f"refinement per camera ray  {spread(ref_ray)}  ({n_ref} rays, {sx['refine_lanes']} lanes computed, ")
        print(f"                           {sx['refine_iterations']} iterations)")
        print(f"every quadrant flagged     {spread(all_ray)}")
        print(f"16-spp grid per camera ray {spread(grid_ray)}")
        print(f"ratio of medians           {ratio:.2f}x (real flags), {ratio_all:.2f}x (every quadrant)")
        rows.append(
            {
                "scene": name,
                "size": w,
                "flagged_quadrants": sx["flagged_quadrants"],
                "refine_rays": n_ref,
                "refine_lanes": sx["refine_lanes"],
                "refine_iterations": sx["refine_iterations"],
                "refine_seconds_per_ray": ref_ray,
                "every_quadrant_seconds_per_ray": all_ray,
                "grid16_seconds_per_ray": grid_ray,
                "ratio_of_medians": ratio,
                "ratio_of_medians_every_quadrant": ratio_all,
                "sas_stage_seconds_last": stages,
            }
        )
    if args.json:
        from jaxss.io import atomic

        atomic.write_json(args.json, {"rows": rows, "rounds": args.rounds, **provenance.record()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
