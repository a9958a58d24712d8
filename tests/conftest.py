"""Shared fixtures: small geometries built once per session (few compiles, small sizes); `require`, the one way
a test imports a peer package (Mitsuba 3, Ray, FLIP).

Importing this module imports neither JAX nor jaxss (`tests/test_peers.py` imports it in a bare child process).
`make test-nans` sets ``JAXSS_DEBUG_NANS=1``: `pytest_configure` turns on `jax_debug_nans` in the test processes,
and importing jaxss turns it on in every child process or local Ray worker they start (they inherit the
environment).
"""

from __future__ import annotations

import importlib
import os

import numpy as np
import pytest

# The suite's XLA settings: the CPU compiler's legacy elemental emitters and LLVM at -O1, instead of its fusion
# emitters at the default level. The suite is mostly compiling, and these compile its programs in less time:
# `experiments/bench_compile.py` (results in `experiments/results/bench_compile.txt`) measured 0.78 and 0.61 of
# the defaults' compile seconds for whitted's and shadows' 1-spp grid at 64 x 48, frames at 1.27x and 0.69x the
# defaults' time (medians), and images within 1.2e-6 of theirs (not bit for bit). -O0 compiles faster still, but the
# suite fails under it (distances and bit-for-bit frames move; see the README's "Robustness"), so it is not
# used. Set here, before JAX starts its backend, so the child processes and Ray workers the tests start inherit
# them; a flag already in ``XLA_FLAGS`` is left as it is. The product's own settings are JAX's defaults:
# `tests/test_compiler_settings.py` runs the tests that depend most on how the compiler fuses arithmetic (the
# watertight edge tests) in a child process with them.
SUITE_XLA_FLAGS = ("--xla_cpu_use_fusion_emitters=false", "--xla_backend_optimization_level=1")
# set (to 1) in that child process: the suite's settings are not added
DEFAULT_XLA = "JAXSS_TEST_DEFAULT_XLA"


def _with_suite_xla_flags(flags: str) -> str:
    """`flags` (an ``XLA_FLAGS`` value) with each of `SUITE_XLA_FLAGS` whose name it does not set appended."""
    have = {f.split("=")[0] for f in flags.split()}
    return " ".join(flags.split() + [f for f in SUITE_XLA_FLAGS if f.split("=")[0] not in have])


def without_suite_xla_flags(flags: str) -> str:
    """`flags` with `SUITE_XLA_FLAGS` taken out (what the user had set, as far as this suite knows)."""
    return " ".join(f for f in flags.split() if f not in SUITE_XLA_FLAGS)


if os.environ.get(DEFAULT_XLA) != "1":
    os.environ["XLA_FLAGS"] = _with_suite_xla_flags(os.environ.get("XLA_FLAGS", ""))


def pytest_collection_modifyitems(config, items):
    """The tests marked slow run first, spread over the two halves of the collection that pytest-xdist's
    ``worksteal`` scheduler gives its two workers at the start: a long test started last would leave the other
    worker idle while it runs, and one worker with every long test at its front would run them one after another
    while the other steals only from the end of its queue. A module's slow tests stay in one half (they share its
    fixtures and programs); the halves are filled by the estimated seconds of each (``slow(seconds=N)``, 30 when
    not given), the longest first, and then with the other tests in their order."""
    slow: dict = {}
    for item in items:
        mark = item.get_closest_marker("slow")
        if mark is not None:
            group = slow.setdefault(item.path, [0.0, []])
            group[0] += float(mark.kwargs.get("seconds", 30))
            group[1].append(item)
    halves, loads = ([], []), [0.0, 0.0]
    for seconds, group in sorted(slow.values(), key=lambda g: -g[0]):
        i = int(loads[1] < loads[0])
        halves[i].extend(group)
        loads[i] += seconds
    rest = [item for item in items if item.get_closest_marker("slow") is None]
    first = max(len(items) // 2 - len(halves[0]), 0)  # worksteal sends the first half to one worker
    items[:] = halves[0] + rest[:first] + halves[1] + rest[first:]


def pytest_configure(config):
    if os.environ.get("JAXSS_DEBUG_NANS") == "1":  # `make test-nans`: the whole suite with NaN checks on
        import jax

        jax.config.update("jax_debug_nans", True)


# module -> (what it is, the pip package, the extra of this project that installs it)
PEERS = {
    "mitsuba": ("Mitsuba 3", "mitsuba", "test"),
    "ray": ("Ray", "ray", "cluster"),
    "flip_evaluator": ("FLIP", "flip-evaluator", "flip"),
}


def peers_required() -> str | None:
    """Why a missing peer fails its tests, or None where its tests skip: under CI (``CI=true``, which CI runners
    set) or with ``JAXSS_REQUIRE_PEERS=1``."""
    if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
        return f"CI={os.environ['CI']}"
    return "JAXSS_REQUIRE_PEERS=1" if os.environ.get("JAXSS_REQUIRE_PEERS") == "1" else None


def require(module: str):
    """The peer `module` (a key of `PEERS`), imported; when it is not installed the calling test skips, or under
    CI (`peers_required`) fails, with a message naming the package and the extra that installs it."""
    what, package, extra = PEERS[module]
    how = f"pip install -e '.[{extra}]' installs it (`make test` does)"
    why = peers_required()
    if why is None:
        return pytest.importorskip(module, reason=f"{what} (`{package}`) is not installed: {how}")
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        error = exc
    pytest.fail(f"{what} (`{package}`) does not import ({error}) and {why} requires it: {how}", pytrace=False)


def soup(n: int, seed: int = 0, spread: float = 1.0, size: float = 0.3):
    """n random triangles: vertices [3n, 3], faces [n, 3]."""
    rng = np.random.default_rng(seed)
    c = rng.uniform(-spread, spread, (n, 1, 3))
    v = (c + size * rng.normal(size=(n, 3, 3))).reshape(-1, 3)
    return v, np.arange(3 * n).reshape(n, 3)


def geometry(vertices, faces, obj=None):
    from jaxss.trace import build_geometry

    faces = np.asarray(faces).reshape(-1, 3)
    obj = np.zeros(len(faces), np.int32) if obj is None else np.asarray(obj, np.int32)
    geom, _ = build_geometry(vertices, faces, obj, np.arange(len(faces), dtype=np.int32))
    return geom


@pytest.fixture(scope="session")
def icosphere():
    """A closed, watertight mesh with shared vertices (1280 triangles)."""
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    assert m.is_watertight
    return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)


@pytest.fixture(scope="session")
def random_rays():
    def make(n, seed=1, spread=2.0):
        rng = np.random.default_rng(seed)
        o = rng.uniform(-spread, spread, (n, 3)).astype(np.float32)
        d = rng.normal(size=(n, 3)).astype(np.float32)
        return o, d

    return make
