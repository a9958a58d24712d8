"""What a full SAS threshold sweep costs next to one 16-spp grid render.

Usage:  python experiments/bench_sweep.py [--size 256] [--scenes shadows,bunny] [--repeats 3]
                                          [--taus 0.02,0.03,...] [--ref-spp 256]

Per scene, all measured in this one run (ratios only; the machine is shared and noisy):
  - one 16-spp grid frame (median of `--repeats`, compile apart);
  - the cheap quality sweep: `SampleCache` (pass 1 + all sixteen samples, traced once) and, for each of the
    4 variants x the thresholds, the flag test, the blend and the SSIM against the reference;
  - the timed sweep: a real adaptive run of every setting (one warm-up frame + `--repeats` frames), which is
    where the times in `jaxss sweep` rows come from.
Every setting's cached image is checked bit-equal to its real run.
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

from jaxss import metrics
from jaxss.io import provenance
from jaxss.render import prepare
from jaxss.sampling import reference, render_method
from jaxss.sampling.sas import SampleCache, SASSetting, render_sas
from jaxss.scene import get_scene

VARIANTS = ("geometry", "color", "both", "features")
TAUS = "0.02,0.03,0.05,0.07,0.1,0.14,0.2,0.28,0.4,0.56"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--scenes", default="shadows,bunny")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ref-spp", type=int, default=256)
    ap.add_argument("--taus", default=TAUS)
    args = ap.parse_args(argv)
    taus = [float(t) for t in args.taus.split(",")]
    n_settings = len(VARIANTS) * len(taus)
    print(f"# threshold sweep cost at {args.size}x{args.size}: {len(VARIANTS)} variants x {len(taus)} thresholds")
    print(f"# {provenance.banner()}")
    print(
        f"{'scene':8s} {'grid16 s':>9s} {'cache s':>8s} {'blend+score s':>13s} {'cheap sweep s':>13s} "
        f"{'x grid16':>8s} {'timed sweep s':>13s} {'x grid16':>8s} {'equal':>7s}"
    )
    for name in [s for s in args.scenes.split(",") if s]:
        prep = prepare(get_scene(name), args.size, args.size)
        ref = reference(prep, spp=args.ref_spp)
        g16 = render_method(prep, "grid", spp=16, repeats=args.repeats)
        SampleCache(prep)  # compile the cache's programs once; the timed build below is warm
        t = time.perf_counter()
        cache = SampleCache(prep)
        jax.block_until_ready(cache.rgb)
        t_cache = time.perf_counter() - t
        cached = {}
        t = time.perf_counter()
        for v in VARIANTS:
            for tau in taus:
                c = cache.render(SASSetting(v, tau))
                cached[v, tau] = (c, metrics.ssim(c.image, ref.image))
        t_blend = time.perf_counter() - t
        t = time.perf_counter()
        equal = 0
        for v in VARIANTS:
            for tau in taus:
                r = render_sas(prep, SASSetting(v, tau), repeats=args.repeats)
                equal += bool(np.array_equal(r.image, cached[v, tau][0].image))
        t_timed = time.perf_counter() - t
        cheap = t_cache + t_blend
        print(
            f"{name:8s} {g16.run_seconds:9.3f} {t_cache:8.3f} {t_blend:13.3f} {cheap:13.3f} "
            f"{cheap / g16.run_seconds:8.2f} {t_timed:13.1f} {t_timed / g16.run_seconds:8.1f} "
            f"{equal:3d}/{n_settings}"
        )


if __name__ == "__main__":
    main()
