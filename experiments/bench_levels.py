"""SAS with two adaptive levels against the 64-spp grid: quality from a study's rows, time interleaved here.

Usage:  python experiments/bench_levels.py [--results experiments/results/beyond_levels] [--frames 5] [--out FILE]

Per scene and size of the study (`experiments/configs/beyond_levels.toml`): the 64-spp grid's row, and for each
family of two-level settings (the paper's tests, `both` and `features`; with the coverage tests, `coverage` and
`features_coverage`; with the coverage and thin-shadow tests, `coverage_shadows`) the setting that matches it
(1 - SSIM at most 1.1x the grid's, `jaxss.study.MATCH_RATIO`) with the fewest camera rays, or where none matches
the setting of least error (the line says which). They are chosen by rays or error, which are exact, so no noisy
time picks them. All are rendered again
here, compiled and warmed first, then timed interleaved in one process (A B C A B C ..., `frames` frames each;
`jaxss.study.interleaved`). Printed: each one's 1 - SSIM and its ratio to the grid's, camera rays per pixel and
their share of the grid's, grid- and jittered-equivalent spp (from the rows, against the study's curves), the
frame times' medians and quartiles, and the SAS median's share of the grid's. The rays of the run made here
are checked equal to the row's (the same code and setting). Performance claims are ratios from one run on one
machine; the header names device, JAX version and commit.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from jaxss.io import atomic, provenance
from jaxss.render import prepare
from jaxss.sampling import method_frames, render_method
from jaxss.scene import get_scene
from jaxss.study import MATCH_RATIO, annotate, interleaved, label, match_threshold, read_rows, run_params

# the families of two-level settings compared: the paper's tests one level down, with the coverage tests, and
# with the thin-shadow tests besides
FAMILIES = {
    "the paper's tests": ("both", "features"),
    "with the coverage tests": ("coverage", "features_coverage"),
    "with the coverage and thin-shadow tests": ("coverage_shadows",),
}


def pick(rows: list[dict], variants: tuple[str, ...] | None = None):
    """(64-spp grid row, two-level SAS row, whether it matches the grid) of one scene and size.

    The SAS row is the fewest-rays two-level setting (of `variants`, None: any) that matches the grid, or where
    none does the two-level setting of least error; (None, None, False) without a 64-spp grid row or a
    two-level one.
    """
    g64 = [r for r in rows if r["run"]["method"] == "grid" and r["run"]["spp"] == 64]
    two = [r for r in rows if r["run"]["method"] == "sas" and r["run"].get("levels") == 2]
    if variants is not None:
        two = [r for r in two if r["run"].get("variant") in variants]
    if not g64 or not two:
        return None, None, False
    bound = 1.0 - match_threshold(g64[0]["ssim"], MATCH_RATIO)
    ok = [r for r in two if 1 - r["ssim"] <= bound]
    if ok:
        return g64[0], min(ok, key=lambda r: r["rays_per_pixel"]), True
    return g64[0], max(two, key=lambda r: r["ssim"]), False


def study_groups(results: str):
    """The rows of a study's results (annotated), and them grouped by (scene, width, height), in order.

    Raises:
        SystemExit: the results file has problems (named).
    """
    path = Path(results)
    rows, problems = read_rows(path / "results.jsonl" if path.is_dir() else path)
    if problems:
        raise SystemExit(f"{results}: {'; '.join(problems)}")
    annotate(rows)
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["run"]["scene"], r["run"]["width"], r["run"]["height"]), []).append(r)
    return rows, groups


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default="experiments/results/beyond_levels")
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--out", default=None, help="also write the printed lines to this file (atomically)")
    args = ap.parse_args(argv)
    rows, groups = study_groups(args.results)
    lines = [
        f"# SAS with two levels against the 64-spp grid: rows of {args.results}, times interleaved x{args.frames}",
        f"# {provenance.banner()} (rows: commit {', '.join(sorted({r['commit'] for r in rows}))})",
    ]
    for (scene, w, h), rs in groups.items():
        picked = {fam: pick(rs, v) for fam, v in FAMILIES.items()}
        picked = {fam: p for fam, p in picked.items() if p[0] is not None}
        if not picked:
            continue
        grid = next(iter(picked.values()))[0]
        lines.append(f"## {scene} {w}x{h}: grid 64 spp 1 - SSIM {1 - grid['ssim']:.6f}")
        prep = prepare(get_scene(scene), w, h)
        frames = {}
        for _, sas, _ in picked.values():
            check = render_method(prep, "sas", repeats=0, **run_params(sas["run"]))
            if check.rays_per_pixel != sas["rays_per_pixel"]:
                raise SystemExit(
                    f"{scene}: {label(sas['run'])} traces {check.rays_per_pixel} rays/px, the row "
                    f"{sas['rays_per_pixel']}"
                )
            frames[label(sas["run"])] = method_frames(prep, "sas", **run_params(sas["run"]))
        frames["grid 64 spp"] = method_frames(prep, "grid", spp=64)
        t = interleaved(frames, n=args.frames)
        tg = t["grid 64 spp"]
        for fam, (_, sas, matches) in picked.items():
            why = "the fewest-rays one that matches the grid" if matches else "none matches the grid: the least error"
            ts = t[label(sas["run"])]
            eq = sas["equal_quality"]["equivalent_spp"]
            lines += [
                f"{fam} ({why}): {label(sas['run'])}: 1 - SSIM {1 - sas['ssim']:.6f} "
                f"({(1 - sas['ssim']) / (1 - grid['ssim']):.2f}x the grid's), {sas['rays_per_pixel']:.2f} camera "
                f"rays/px ({sas['rays_per_pixel'] / 64:.1%} of 64), equivalent spp: grid {eq['grid'][1]}, "
                f"jittered {eq['jittered'][1]}",
                f"  s/frame: SAS {ts.median:.4f} ({ts.q25:.4f}-{ts.q75:.4f}), grid 64 spp {tg.median:.4f} "
                f"({tg.q25:.4f}-{tg.q75:.4f}); SAS takes {ts.median / tg.median:.1%} of the grid's time "
                f"({ts.q25 / tg.q75:.1%}-{ts.q75 / tg.q25:.1%} from the quartiles)",
            ]
        print("\n".join(lines[-1 - 2 * len(picked) :]), flush=True)
    if args.out:
        atomic.write_text(args.out, "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
