"""Where the test suite's time goes: per test, its wall seconds and the XLA programs it compiled.

As a pytest plugin it records, in every pytest process that loads it (the workers, and the pytest runs that tests
start in child processes, as they inherit ``PYTEST_ADDOPTS``), each test's wall seconds and every XLA backend
compile (the jitted function's name and its seconds, JAX's ``/jax/core/compile/backend_compile_duration``
event), one JSON-lines file per process in ``COMPILE_PROFILE_DIR``. Compiles in child processes that are not
pytest (Ray workers, the scripts some tests run) are not seen; their time is in their test's wall seconds.

    rm -rf out/profile
    PYTHONPATH=experiments PYTEST_ADDOPTS="-p compile_profile" COMPILE_PROFILE_DIR=out/profile make test
    .venv/bin/python experiments/compile_profile.py out/profile

Run on an empty compile cache (a fresh clone, or after ``make clean``) for what a new machine pays.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import sys
import time
from pathlib import Path

import pytest

_state = {"test": "<collection>", "rows": []}
EVENT = "/jax/core/compile/backend_compile_duration"


def _listener(event, duration, **kwargs):
    if event == EVENT:
        _state["rows"].append([_state["test"], str(kwargs.get("fun_name", "?")), float(duration)])


def pytest_configure(config):
    from jax import monitoring

    monitoring.register_event_duration_secs_listener(_listener)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _state["test"] = item.nodeid
    start = time.perf_counter()
    yield
    _state["rows"].append([item.nodeid, "<wall>", time.perf_counter() - start])
    _state["test"] = "<between tests>"


def pytest_unconfigure(config):
    folder = Path(os.environ.get("COMPILE_PROFILE_DIR", "out/compile_profile"))
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{os.getpid()}.jsonl"
    tmp = path.with_suffix(".tmp")
    tmp.write_text("".join(json.dumps(r) + "\n" for r in _state["rows"]))
    tmp.replace(path)


def summary(folder: Path, top: int = 30) -> str:
    """The profile's totals, its costliest test files and tests, and the functions compiled most seconds."""
    files = sorted(folder.glob("*.jsonl"))
    if not files:
        raise SystemExit(f"{folder}: no profile files (*.jsonl); run the suite with the plugin first")
    wall, comp, count = collections.Counter(), collections.Counter(), collections.Counter()
    fun_n, fun_s = collections.Counter(), collections.Counter()
    for f in files:
        for line in f.read_text().splitlines():
            test, fun, sec = json.loads(line)
            if fun == "<wall>":
                wall[test] += sec
            else:
                comp[test] += sec
                count[test] += 1
                fun_n[fun] += 1
                fun_s[fun] += sec
    by_file = collections.defaultdict(lambda: [0.0, 0.0, 0])
    for test in set(wall) | set(comp):
        row = by_file[test.split("::")[0]]
        row[0] += wall[test]
        row[1] += comp[test]
        row[2] += count[test]
    out = [
        f"{len(files)} processes; tests' wall {sum(wall.values()):.0f} s, XLA compiles {sum(comp.values()):.0f} s "
        f"({sum(count.values())} programs)",
        "",
        "wall s  compile s  programs  file",
    ]
    for name, (w, c, n) in sorted(by_file.items(), key=lambda kv: -kv[1][0])[:top]:
        out.append(f"{w:6.1f} {c:10.1f} {n:9d}  {name}")
    out += ["", "wall s  compile s  programs  test"]
    for test in sorted(wall, key=lambda t: -wall[t])[:top]:
        out.append(f"{wall[test]:6.1f} {comp[test]:10.1f} {count[test]:9d}  {test}")
    out += ["", "programs  compile s  function"]
    for fun, sec in fun_s.most_common(top):
        out.append(f"{fun_n[fun]:8d} {sec:10.1f}  {fun}")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path, help="the COMPILE_PROFILE_DIR of a profiled run")
    ap.add_argument("--top", type=int, default=30)
    args = ap.parse_args(argv)
    print(summary(args.folder, args.top), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
