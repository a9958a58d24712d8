"""Shared fixtures: small geometries built once per session (few compiles, small sizes)."""

from __future__ import annotations

import os

import numpy as np
import pytest
import trimesh

from jaxss.trace import build_geometry


def pytest_configure(config):
    if os.environ.get("JAXSS_DEBUG_NANS") == "1":  # `make test-nans`: the whole suite with NaN checks on
        import jax

        jax.config.update("jax_debug_nans", True)


def soup(n: int, seed: int = 0, spread: float = 1.0, size: float = 0.3):
    """n random triangles: vertices [3n, 3], faces [n, 3]."""
    rng = np.random.default_rng(seed)
    c = rng.uniform(-spread, spread, (n, 1, 3))
    v = (c + size * rng.normal(size=(n, 3, 3))).reshape(-1, 3)
    return v, np.arange(3 * n).reshape(n, 3)


def geometry(vertices, faces, obj=None):
    faces = np.asarray(faces).reshape(-1, 3)
    obj = np.zeros(len(faces), np.int32) if obj is None else np.asarray(obj, np.int32)
    geom, _ = build_geometry(vertices, faces, obj, np.arange(len(faces), dtype=np.int32))
    return geom


@pytest.fixture(scope="session")
def icosphere():
    """A closed, watertight mesh with shared vertices (1280 triangles)."""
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
