"""A frame on every core against the same frame pinned to one core: what the machine's other cores buy today.

Usage:  python experiments/bench_cores.py [--scene bunny] [--size 512] [--frames 5] [--rounds 2]
                                          [--xla-flags "--xla_cpu_use_fusion_emitters=false"]
                                          [--json experiments/results/bench_cores.json]
                                          [--out experiments/results/bench_cores.txt]

Each measurement is a fresh process: it prepares the scene, compiles the frame (`method_frames`: one frame as a
new camera costs it, binning included) and times `--frames` warm frames, giving their median and the CPU time the
process spent per wall second over them (all its threads, so a thread that spins while it waits for work counts
as busy: an upper bound on the cores in use). The runs alternate, normal then pinned
(`taskset -c 0`, so XLA sees one CPU and sizes its thread pool to it), `--rounds` times per method, so the
machine's noise falls on both. Methods: the 1-spp and 16-spp grids and SAS (`both`, its default threshold). The
speed-up of a round is its pinned median over its normal median; the table gives its median and range over the
rounds. With `--xla-flags`, every round also runs both with those XLA flags added ("flags", its own compilation
cache), and the table adds their speed-up on all cores and the flags' speed-up over the normal runs (`make bench`
passes the CPU compiler's legacy elemental emitters, `--xla_cpu_use_fusion_emitters=false`). The compiled
programs are shared between the processes through a compilation cache of their own, so only the first process of
a method (and of the flags) compiles.
Performance claims are ratios from one run on one machine; the header names device, JAX version and commit.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
METHODS = [  # (label, method, parameters)
    ("grid 1 spp", "grid", {"spp": 1}),
    ("grid 16 spp", "grid", {"spp": 16}),
    ("sas both", "sas", {"variant": "both"}),
]


def child(scene: str, size: int, method: str, params: dict, frames: int) -> dict:
    """One process's measurement: median frame seconds and CPU seconds per wall second over the timed frames."""
    import time

    import numpy as np

    from jaxss.render import prepare
    from jaxss.sampling import method_frames
    from jaxss.scene import get_scene

    prep = prepare(get_scene(scene), size, size)
    frame = method_frames(prep, method, **params)
    times = []
    cpu0, wall0 = time.process_time(), time.perf_counter()
    for _ in range(frames):
        t0 = time.perf_counter()
        frame()
        times.append(time.perf_counter() - t0)
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    return {"median_s": float(np.median(times)), "times_s": times, "busy_cores": cpu / wall,
            "cpus_visible": len(os.sched_getaffinity(0))}  # fmt: skip


def run_child(args, label: str, pinned: bool, cache: str, xla_flags: str | None = None) -> dict:
    _, method, params = next(m for m in METHODS if m[0] == label)
    code = (
        "import json, sys; sys.path.insert(0, sys.argv[1]); from bench_cores import child; "
        "print('RESULT ' + json.dumps(child(sys.argv[2], int(sys.argv[3]), sys.argv[4], json.loads(sys.argv[5]), "
        "int(sys.argv[6]))))"
    )
    argv = [sys.executable, "-c", code, str(ROOT / "experiments"), args.scene, str(args.size), method]
    argv += [json.dumps(params), str(args.frames)]
    if pinned:
        argv = ["taskset", "-c", "0", *argv]
    env = dict(os.environ, JAX_COMPILATION_CACHE_DIR=cache, JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0")
    env["JAXSS_CACHE"] = os.path.join(cache, "jaxss")
    if xla_flags is not None:
        env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} {xla_flags}".strip()
    proc = subprocess.run(argv, env=env, capture_output=True, text=True, cwd=ROOT, timeout=1800)
    if proc.returncode != 0:
        mode = ("pinned" if pinned else "normal") + (f" {xla_flags}" if xla_flags else "")
        raise SystemExit(f"bench_cores: the {mode} {label} run failed:\n{proc.stderr[-3000:]}")
    line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT "))
    return json.loads(line[len("RESULT ") :])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="bunny")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--xla-flags", default=None, help="also time every run with these XLA flags added")
    ap.add_argument("--json", default=None)
    ap.add_argument("--out", default=None, help="also write the printed lines to this file (atomically)")
    args = ap.parse_args(argv)
    if shutil.which("taskset") is None:
        raise SystemExit("bench_cores: `taskset` (util-linux) is needed to pin a run to one core")
    from _printed import printed_to

    with printed_to(args.out):
        return bench(args)


def _per_round(runs: dict, slow: str, fast: str) -> tuple[str, list[float]]:
    """Per round, the `slow` mode's median frame over the `fast` one's: their median and range, and the list."""
    import numpy as np

    r = [a["median_s"] / b["median_s"] for a, b in zip(runs[slow], runs[fast], strict=True)]
    return f"{np.median(r):.2f}x ({min(r):.2f}-{max(r):.2f})", r


def bench(args) -> int:
    import numpy as np

    from jaxss.io import atomic, provenance

    n_cpu = len(os.sched_getaffinity(0))
    print(f"# {provenance.banner()} | {n_cpu} CPUs visible")
    print(f"# {args.scene} {args.size}x{args.size}; a fresh process per run, normal and pinned (taskset -c 0)")
    print(f"# alternated {args.rounds}x per method; {args.frames} warm frames per run, binning included")
    modes = [("normal", False, None), ("pinned", True, None)]
    if args.xla_flags:
        print(f'# and each with XLA_FLAGS={args.xla_flags} ("flags"), in the same alternation')
        modes += [("flags", False, args.xla_flags), ("flags pinned", True, args.xla_flags)]
    rows = []
    with tempfile.TemporaryDirectory() as cache:
        for label, _, _ in METHODS:
            runs = {m[0]: [] for m in modes}
            for _ in range(args.rounds):
                for mode, pinned, flags in modes:
                    # the flags change the programs: their own compilation cache
                    where = cache if flags is None else os.path.join(cache, "flags")
                    runs[mode].append(run_child(args, label, pinned, where, flags))
            med = {m: float(np.median([r["median_s"] for r in rs])) for m, rs in runs.items()}
            busy = {m: float(np.median([r["busy_cores"] for r in rs])) for m, rs in runs.items()}

            text, ratio = _per_round(runs, "pinned", "normal")
            rows.append({"method": label, "runs": runs, "speed_up": ratio})
            line = (
                f"{label:12s} normal {med['normal']:8.4f} s ({busy['normal']:.2f} CPU s/s)"
                f" | pinned {med['pinned']:8.4f} s ({busy['pinned']:.2f} CPU s/s) | speed-up on all cores {text}"
            )
            if args.xla_flags:
                t_flags, r_flags = _per_round(runs, "normal", "flags")
                t_fcores, r_fcores = _per_round(runs, "flags pinned", "flags")
                rows[-1].update(flags_speed_up=r_flags, flags_speed_up_on_all_cores=r_fcores)
                line += (
                    f"\n{'':12s} flags  {med['flags']:8.4f} s ({busy['flags']:.2f} CPU s/s)"
                    f" | pinned {med['flags pinned']:8.4f} s | speed-up on all cores {t_fcores}"
                    f" | flags against normal {t_flags}"
                )
            print(line)
    if args.json:
        meta = {"scene": args.scene, "size": args.size, "xla_flags": args.xla_flags}
        atomic.write_json(args.json, {"rows": rows, **provenance.record(), **meta})
    return 0


if __name__ == "__main__":
    sys.exit(main())
