"""A study serially against the same study on Ray, on this machine: wall times of whole `jaxss sweep` commands.

Usage:  python experiments/bench_cluster.py [--config experiments/configs/paper.toml] [--scenes fence,shadows]
                                            [--rounds 2] [--out experiments/results/bench_cluster.txt]

Runs the config's smoke mode over `--scenes` as a new user would, one fresh process per sweep, each into an
empty results folder with the references already cached (so the sweeps time their runs, not the references):
serially, with ``--ray`` (a local Ray instance over every core, one timed task at a time: the default, so
timed runs never share cores), and with ``--ray --ray-timers 2`` (two timed tasks at once: more throughput, and
every row says its times were taken beside another). The three are alternated for `--rounds` rounds and every
wall time is printed. The rows of the three are checked equal in every field but times and hosts.
Performance claims are ratios from one run on one machine; the header names device, JAX version and commit.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TIMES = {"compile_seconds", "run_seconds", "run_seconds_all", "timing", "stage_seconds", "cache_build_seconds"}


def comparable(row: dict) -> dict:
    out = {k: v for k, v in row.items() if k not in TIMES | {"timed_on"}}
    out["equal_quality"] = row["equal_quality"]["equivalent_spp"]
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "experiments" / "configs" / "paper.toml"))
    ap.add_argument("--scenes", default="fence,shadows")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)

    import ray

    from jaxss.io import atomic, provenance
    from jaxss.study import expand, load_config, read_rows

    jaxss = [sys.executable, "-m", "jaxss.cli"]
    work = Path(tempfile.mkdtemp(prefix="jaxss-bench-cluster-"))
    env = dict(os.environ, JAXSS_CACHE=os.environ.get("JAXSS_CACHE", str(work / "cache")))
    scenes = args.scenes.split(",")
    n_runs = len(expand(load_config(args.config), smoke=True, scenes=scenes))

    def sweep(tag, extra):
        out = work / tag
        cmd = [*jaxss, "sweep", str(work / "config.toml"), "--smoke", "--quiet", "--out", str(out), *extra]
        t = time.perf_counter()
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
        seconds = time.perf_counter() - t
        if proc.returncode != 0:
            raise SystemExit(f"{tag}: {proc.stderr[-2000:]}")
        return seconds, {r["hash"]: r for r in read_rows(out / "results.jsonl")[0]}

    # the config's smoke mode over --scenes (a copy whose [smoke] scenes are replaced)
    text = Path(args.config).read_text()
    smoke_scenes = f"scenes = {scenes!r}".replace("'", '"')
    lines = text.splitlines()
    i = lines.index("[smoke]")
    lines = [x for j, x in enumerate(lines) if not (j > i and x.startswith("scenes ="))]
    lines.insert(lines.index("[smoke]") + 1, smoke_scenes)
    (work / "config.toml").write_text("\n".join(lines) + "\n")
    sweep("warm-references", [])  # references cached, compiled programs in the persistent cache
    kinds = {"serial": [], "ray": ["--ray"], "ray, 2 timers": ["--ray", "--ray-timers", "2"]}
    walls: dict[str, list[float]] = {k: [] for k in kinds}
    rows = {}
    for r in range(args.rounds):
        for name, extra in kinds.items():
            s, rows[name] = sweep(f"{name.replace(', ', '-').replace(' ', '')}-{r}", extra)
            walls[name].append(s)
    same = all(
        {h: comparable(x) for h, x in rows[k].items()} == {h: comparable(x) for h, x in rows["serial"].items()}
        for k in kinds
    )
    size = load_config(args.config)["smoke"]["width"]
    out = [
        f"# the smoke `paper` study over {', '.join(scenes)} ({n_runs} runs, {size} px), serial against --ray "
        f"on this machine ({os.cpu_count()} cores, Ray {ray.__version__}), "
        f"{args.rounds} alternated rounds, references cached",
        f"# {provenance.banner()}",
    ]
    for name, ws in walls.items():
        out.append(f"{name:14s} wall {', '.join(f'{w:6.1f} s' for w in ws)}")
    med = {k: statistics.median(v) for k, v in walls.items()}
    out.append(
        f"ratio serial / ray: {med['serial'] / med['ray']:.2f}x; serial / ray with 2 timers: "
        f"{med['serial'] / med['ray, 2 timers']:.2f}x (medians); rows equal in all but times and hosts: {same}"
    )
    print("\n".join(out))
    if args.out:
        atomic.write_text(Path(args.out), "\n".join(out) + "\n")


if __name__ == "__main__":
    sys.exit(main())
