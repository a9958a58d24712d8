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
