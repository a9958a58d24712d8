"""Where a frame's time goes on the CPU's threads: which compiled stages run on one thread and which on several.

Usage:  python experiments/profile_frame.py [--scene bunny] [--size 512] [--method grid] [--param spp=1 ...]
                                            [--frames 3] [--top 15] [--out experiments/results/profile_frame.txt]

The frame is `method_frames` (one frame as a new camera costs it, binning included), compiled and run twice
before `--frames` frames are recorded with `jax.profiler`. XLA's CPU runtime records each executed operation
(a fusion, a sort, a while loop, a library call) as an event on the thread that ran it; a parallel loop fusion
runs as tasks on several threads under one name. Per operation name, per frame: its CPU time (the events summed
over threads), its wall time (the union of its events' intervals) and their ratio, the threads it kept busy on
average while it ran. An operation at 1.00 ran on one thread whenever it ran. The summary gives the frame's
wall time (the profiler adds to it), the CPU time of all operations, the time some thread was in an operation,
the time only one was (a second core had no operation to run) and the time two or more were. Events nested in
another of the same thread (a while loop's body inside the loop) are counted once, under the outermost.
Performance figures are from one run on one machine; the header names device, JAX version and commit.
"""

from __future__ import annotations

import argparse
import collections
import glob
import sys
import tempfile
import time


def _intervals_union(iv: list[tuple[int, int]]) -> int:
    """Total length of the union of half-open intervals [a, b)."""
    total, end = 0, None
    for a, b in sorted(iv):
        if end is None or a > end:
            total += b - a
            end = b
        elif b > end:
            total += b - end
            end = b
    return total


def _outermost(events: list[tuple[int, int, str]]) -> list[tuple[int, int, str]]:
    """The events of one thread that no other event of that thread contains."""
    out, end = [], -1
    for a, b, name in sorted(events, key=lambda e: (e[0], -e[1])):
        if a >= end:
            out.append((a, b, name))
            end = b
    return out


def _parse_value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="bunny")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--method", default="grid")
    ap.add_argument("--param", action="append", default=[], help="a method parameter, NAME=VALUE (repeatable)")
    ap.add_argument("--frames", type=int, default=3)
    ap.add_argument("--top", type=int, default=15)
    ap.add_argument("--out", default=None, help="also write the printed lines to this file (atomically)")
    args = ap.parse_args(argv)
    params = {}
    for p in args.param:
        if "=" not in p:
            raise SystemExit(f"profile_frame: --param {p!r} is not NAME=VALUE")
        k, v = p.split("=", 1)
        params[k] = _parse_value(v)
    from _printed import printed_to

    with printed_to(args.out):
        return profile(args, params)


def profile(args, params: dict) -> int:
    import jax
    from jax._src.lib import _profile_data

    from jaxss.io import provenance
    from jaxss.render import prepare
    from jaxss.sampling import method_frames
    from jaxss.scene import get_scene

    prep = prepare(get_scene(args.scene), args.size, args.size)
    frame = method_frames(prep, args.method, **params)
    frame()
    frame()
    with tempfile.TemporaryDirectory() as folder:
        with jax.profiler.trace(folder):
            t0 = time.perf_counter()
            for _ in range(args.frames):
                frame()
            wall_all = time.perf_counter() - t0
        path = glob.glob(f"{folder}/**/*.xplane.pb", recursive=True)[0]
        data = _profile_data.ProfileData.from_file(path)
    # every XLA thread's events (the Python thread's are host calls, not operations)
    threads: dict[str, list[tuple[int, int, str]]] = {}
    for plane in data.planes:
        for line in plane.lines:
            if not line.name.startswith("tf_XLA"):
                continue
            evs = [(e.start_ns, e.start_ns + e.duration_ns, e.name) for e in line.events]
            evs = [e for e in evs if not e[2].startswith("ThunkExecutor")]
            if evs:
                threads[line.name] = _outermost(evs)
    n = args.frames
    by_name: dict[str, list[tuple[int, int]]] = collections.defaultdict(list)
    for evs in threads.values():
        for a, b, name in evs:
            by_name[name].append((a, b))
    cpu = {k: sum(b - a for a, b in v) for k, v in by_name.items()}
    wall = {k: _intervals_union(v) for k, v in by_name.items()}
    # wall time with exactly one thread inside an operation
    edges = sorted(
        [(a, 1) for v in threads.values() for a, _, _ in v] + [(b, -1) for v in threads.values() for _, b, _ in v]
    )
    one, some, depth, last = 0, 0, 0, None
    for t, step in edges:
        if last is not None:
            one += (t - last) if depth == 1 else 0
            some += (t - last) if depth >= 1 else 0
        depth += step
        last = t
    ms = 1e-6 / n
    label = " ".join(f"{k}={v}" for k, v in params.items())
    print(f"# {provenance.banner()} | {len(threads)} XLA threads seen")
    print(f"# {args.scene} {args.size}x{args.size}, {args.method} {label}; {n} profiled frames (binning included)")
    print(
        f"# per frame: wall {wall_all * 1e3 / n:.1f} ms (profiler on); operations' CPU {sum(cpu.values()) * ms:.1f} ms;"
        f" some thread in an operation {some * ms:.1f} ms, one thread alone {one * ms:.1f} ms,"
        f" two or more at once {(some - one) * ms:.1f} ms"
    )
    for tname, evs in sorted(threads.items()):
        print(f"#   thread {tname}: busy {sum(b - a for a, b, _ in evs) * ms:.1f} ms per frame")
    print(f"# the {args.top} operations with the most CPU time, per frame:")
    print(f"{'operation':40s} {'CPU ms':>8s} {'wall ms':>8s} {'threads':>8s} {'events':>6s}")
    for name in sorted(cpu, key=lambda k: -cpu[k])[: args.top]:
        runs = len(by_name[name]) / n
        par = cpu[name] / max(wall[name], 1)
        print(f"{name[:40]:40s} {cpu[name] * ms:8.2f} {wall[name] * ms:8.2f} {par:8.2f} {runs:6.0f}")
    single = [k for k in cpu if cpu[k] / max(wall[k], 1) < 1.05]
    print(
        f"# operations that ran on one thread: {len(single)} of {len(cpu)}, {sum(cpu[k] for k in single) * ms:.1f} ms"
        " of CPU per frame"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
