"""What XLA's CPU settings cost in compile time and frame time: the test suite's settings against JAX's defaults.

Usage:  python experiments/bench_compile.py [--scenes whitted,shadows] [--width 64] [--height 48] [--rounds 3]
                                            [--frames 5] [--out experiments/results/bench_compile.txt]

Each round runs, for every setting in turn (interleaved: defaults, suite, defaults, suite, ...), a fresh child
process with that ``XLA_FLAGS`` and no persistent compilation cache, which prepares each scene, renders its 1-spp
grid once (the XLA compile seconds of that call summed from JAX's compile log) and then times ``--frames`` warm
frames. Per scene and setting: the median compile seconds over the rounds with their range, the median frame time
with its range, the compile ratio against the defaults, and whether the image equals the defaults' bit for bit
(else its largest difference). The suite's settings are `SUITE_XLA_FLAGS` of `tests/conftest.py`; ``-O0`` is shown
for reference (the suite fails under it: see the README's "Robustness"). Performance claims are ratios from one
run on one machine; the header names device, JAX version and commit.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SUITE = "--xla_cpu_use_fusion_emitters=false --xla_backend_optimization_level=1"
SETTINGS = {
    "defaults": "",
    "suite": SUITE,
    "suite, -O0": "--xla_cpu_use_fusion_emitters=false --xla_backend_optimization_level=0",
}


def child(args) -> dict:
    import logging
    import re
    import time

    import jax
    import numpy as np

    jax.config.update("jax_enable_compilation_cache", False)
    compiled = [0.0]
    pattern = re.compile(r"Finished XLA compilation of .+ in ([0-9.]+) sec")

    class _Compiles(logging.Handler):
        def emit(self, record):
            m = pattern.search(record.getMessage())
            if m:
                compiled[0] += float(m.group(1))

    for name in ("jax._src.dispatch", "jax._src.interpreters.pxla"):
        log = logging.getLogger(name)
        log.setLevel(logging.DEBUG)
        log.addHandler(_Compiles())
    from jaxss.render import prepare
    from jaxss.sampling import render_grid
    from jaxss.scene import get_scene

    out = {}
    for name in args.scenes.split(","):
        compiled[0] = 0.0
        prep = prepare(get_scene(name), args.width, args.height)
        r = render_grid(prep, 1, repeats=0)
        seconds = compiled[0]
        frames = []
        for _ in range(args.frames):
            t = time.perf_counter()
            render_grid(prep, 1, repeats=0)
            frames.append(time.perf_counter() - t)
        out[name] = {"compile": seconds, "frames": frames, "linear": np.asarray(r.linear).tolist()}
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="whitted,shadows")
    ap.add_argument("--width", type=int, default=64)
    ap.add_argument("--height", type=int, default=48)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--out", default=None)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print("RESULT " + json.dumps(child(args)))
        return 0
    import numpy as np

    from jaxss.io import provenance

    sys.path.insert(0, str(ROOT / "experiments"))
    from _printed import printed_to

    runs = {k: [] for k in SETTINGS}
    user = os.environ.get("XLA_FLAGS", "")
    passed = [a for a in (argv if argv is not None else sys.argv[1:]) if a != "--child"]
    for i in range(args.rounds):
        for label, flags in SETTINGS.items():
            env = dict(os.environ, XLA_FLAGS=f"{user} {flags}".strip(), JAX_PLATFORMS="cpu")
            cmd = [sys.executable, __file__, "--child", *passed]
            proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT)
            if proc.returncode != 0:
                sys.stderr.write(proc.stderr[-3000:])
                return proc.returncode
            line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT "))
            runs[label].append(json.loads(line[len("RESULT ") :]))
            print(f"round {i + 1}/{args.rounds}: {label} done", file=sys.stderr, flush=True)
    with printed_to(Path(args.out) if args.out else None):
        print(f"# {provenance.banner()}")
        print(
            f"# {args.width}x{args.height}, the 1-spp grid; {args.rounds} rounds, settings interleaved, a fresh "
            f"process each; compile: XLA seconds of the first frame, median (range); frame: {args.frames} warm "
            "frames per round, median (range) over all"
        )
        for label, flags in SETTINGS.items():
            print(f"# {label}: XLA_FLAGS={flags or '(none)'}")
        for scene in args.scenes.split(","):
            base = statistics.median(r[scene]["compile"] for r in runs["defaults"])
            ref = np.asarray(runs["defaults"][0][scene]["linear"], np.float32)
            for label in SETTINGS:
                c = [r[scene]["compile"] for r in runs[label]]
                f = [t for r in runs[label] for t in r[scene]["frames"]]
                img = np.asarray(runs[label][0][scene]["linear"], np.float32)
                diff = float(np.abs(img - ref).max())
                same = "bit-equal to defaults" if np.array_equal(img, ref) else f"max difference {diff:.2e}"
                print(
                    f"{scene:8s} {label:11s} compile {statistics.median(c):6.2f} s ({min(c):.2f}-{max(c):.2f}) "
                    f"ratio {statistics.median(c) / base:.2f} | frame {statistics.median(f):.4f} s "
                    f"({min(f):.4f}-{max(f):.4f}) | image {same}"
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
