"""jaxss against Mitsuba 3 on the integrands both compute: SSIM and mean brightness per scene, one table.

    python experiments/crosscheck_mitsuba.py --size 128 --spp 256 --out experiments/results/crosscheck_mitsuba.txt

For each built-in scene with a light (and for coverage every built-in scene), the scene is reduced by
`jaxss.scene.cross_check_scene` to the `coverage` or `direct` integrand and rendered by jaxss (jittered) and by
Mitsuba 3 (stratified, the scalar variant); the table gives SSIM between the two display images, and each
image's mean linear value. `tests/render/test_mitsuba.py` asserts the same at a small size.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from jaxss.io import atomic, provenance
from jaxss.metrics import ssim
from jaxss.render import display, prepare
from jaxss.sampling import render_jittered
from jaxss.scene import INTEGRANDS, cross_check_scene, get_scene, list_builtins, mitsuba_dict


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--spp", type=int, default=256, help="samples per pixel of both (a perfect square)")
    ap.add_argument("--scenes", default=",".join(list_builtins()))
    ap.add_argument("--out", default=None, help="also write the table to this file")
    args = ap.parse_args(argv)
    import mitsuba as mi

    mi.set_variant("scalar_rgb")
    lines = [
        f"# jaxss against Mitsuba 3 (scalar_rgb {mi.__version__}), {args.size}x{args.size}, {args.spp} spp each "
        "(jaxss jittered, Mitsuba stratified), box filter",
        f"# {provenance.banner()}",
        f"{'scene':10s} {'integrand':9s} {'SSIM':>7s} {'mean jaxss':>11s} {'mean Mitsuba':>13s} {'seconds':>8s}",
    ]
    print("\n".join(lines), flush=True)
    worst = 1.0
    for name in args.scenes.split(","):
        base = get_scene(name)
        for integrand in INTEGRANDS:
            if integrand == "direct" and not base.lights:
                continue
            t = time.perf_counter()
            scene = cross_check_scene(base, integrand)
            ours = render_jittered(prepare(scene, args.size, args.size), spp=args.spp, seed=3, repeats=0)
            with tempfile.TemporaryDirectory() as tmp:
                d = mitsuba_dict(scene, args.size, args.size, integrand, args.spp, tmp)
                theirs = np.asarray(mi.render(mi.load_dict(d)))[..., :3].astype(np.float32)
            s = ssim(ours.image, np.asarray(display(theirs)))
            worst = min(worst, s)
            line = (
                f"{name:10s} {integrand:9s} {s:7.4f} {float(ours.linear.mean()):11.4f} {float(theirs.mean()):13.4f} "
                f"{time.perf_counter() - t:8.1f}"
            )
            print(line, flush=True)
            lines.append(line)
    lines.append(f"# lowest SSIM: {worst:.4f}")
    print(lines[-1])
    if args.out:
        atomic.write_text(args.out, "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
