"""Where two-level SAS still differs from the 64-spp grid, split by the kind of quadrant (no new rays beyond a cache).

Usage:  python experiments/diagnose_levels.py [--results experiments/results/beyond_levels]
                                              [--json experiments/results/diagnose_levels.json]
                                              [--out experiments/results/diagnose_levels.txt]

Per scene and size of the study's rows, and per family of two-level settings (the paper's tests; with the
coverage tests): the setting that `bench_levels.py` reads (the fewest-rays one that matches the 64-spp grid, or
where none does the one of least error), its scene's two-level
`SampleCache` built once (pass 1, every quadrant's four level-1 rays, every sub-cell's four level-2 rays: the
64-spp grid's rays), the level-2 rays' records traced again (`SampleCache.level2_records`: their ObjectIDs and
shadow bits, which the cache does not keep), and that setting's error against the cache's grid image split by
class (`jaxss.study.error_classes`; the classes in its module docstring): quadrants not flagged at level 1 by
what their level-1 rays (or only their level-2 rays) saw that the centre did not, other geometry or another
shadow bit, or nothing; and the sub-cells of flagged quadrants that level 2 did not refine, by what their
level-2 rays saw that their level-1 ray did not. For each class: its parts, its share of the image and of the
area-weighted error (display values), and the image's 1 - SSIM against the grid if the class took the grid's
colours (what a test that flags it at both levels would give). The blend's camera rays per pixel are printed
beside the row's. Quality only: nothing here is timed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bench_levels import FAMILIES, pick, study_groups

from jaxss.io import atomic, provenance
from jaxss.render import prepare
from jaxss.sampling.sas import SampleCache, SASConfig, SASSetting
from jaxss.scene import get_scene
from jaxss.study import ERROR_CLASSES, ERROR_CLASSES_LEVEL2, error_classes, label, run_params

HEADER = "| class | parts | share of the image | share of the error | 1 - SSIM with the class fixed | of today's |"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default="experiments/results/beyond_levels")
    ap.add_argument("--json", default=None)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    rows, groups = study_groups(args.results)
    lines = [
        f"# Two-level SAS against the 64-spp grid, its error by quadrant class: settings from {args.results}",
        f"# {provenance.banner()} (rows: commit {', '.join(sorted({r['commit'] for r in rows}))})",
        "",
    ]
    rec = {"provenance": provenance.record(), "results": str(args.results), "scenes": {}}
    for (scene, w, h), rs in groups.items():
        caches, records_of = {}, {}
        for fam, variants in FAMILIES.items():
            _, sas, matches = pick(rs, variants)
            if sas is None:
                continue
            setting = SASSetting.parse(run_params(sas["run"]))
            key = (setting.jitter, setting.seed if setting.jitter else 0)
            if key not in caches:  # one cache per scene serves every unjittered setting
                print(f"{scene} {w}x{h}: building the two-level sample cache", file=sys.stderr, flush=True)
                cfg = SASConfig(levels=2, jitter=setting.jitter, seed=setting.seed)
                caches[key] = SampleCache(prepare(get_scene(scene), w, h), cfg)
                # jittered level-2 rays sit at a different place in each pixel: their records are not traced again
                records_of[key] = None if setting.jitter else caches[key].level2_records()
            cache, records = caches[key], records_of[key]
            blended = cache.render(setting)
            split = error_classes(cache, setting, records)
            diff = round((blended.rays_per_pixel - sas["rays_per_pixel"]) * w * h)  # nonzero: the code changed since
            why = "the fewest-rays setting that matches it" if matches else "none matches it: the least error"
            lines += [
                f"## {scene} {w}x{h}, {fam}: {label(sas['run'])} ({why}); cache built in {cache.build_seconds:.1f} s",
                f"1 - SSIM against the cache's 64-spp grid {split['one_minus_ssim']:.6f}, mean |error| "
                f"{split['mean_abs_error']:.6f} (display values), {split['quadrants']} quadrants; camera rays per "
                f"pixel {blended.rays_per_pixel:.4f} here, {sas['rays_per_pixel']:.4f} in the row ({diff:+d} rays)",
                "",
                HEADER,
                "|---|---|---|---|---|---|",
            ]
            for name in ERROR_CLASSES_LEVEL2 if records is not None else ERROR_CLASSES:
                c = split["classes"][name]
                f = c["fixed"]["one_minus_ssim"]
                lines.append(
                    f"| {name} | {c['parts']} | {100 * c['area']:.3f}% | {100 * c['error_share']:.1f}% "
                    f"| {f:.6f} | {f / split['one_minus_ssim']:.2f}x |"
                )
            lines.append("")
            rec["scenes"][f"{scene}_{w}x{h}_{variants[0]}"] = {
                "family": fam,
                "setting": sas["run"],
                "matches_grid": matches,
                "rays_per_pixel": blended.rays_per_pixel,
                "row_rays_per_pixel": sas["rays_per_pixel"],
                **split,
            }
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        atomic.write_text(Path(args.out), text)
    if args.json:
        atomic.write_json(Path(args.json), rec)
    return 0


if __name__ == "__main__":
    sys.exit(main())
