"""The suite compiles with its own XLA settings (`SUITE_XLA_FLAGS`, set in `tests/conftest.py`); the product runs
with JAX's. The tests whose answers depend most on how the compiler fuses and contracts arithmetic run here again,
in a child process with JAX's default settings: watertightness at a closed mesh's shared vertices and edges (the
edge functions' antisymmetry), at four scales and offsets.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import DEFAULT_XLA, SUITE_XLA_FLAGS, without_suite_xla_flags

TESTS = [
    "tests/test_hard_cases.py::test_no_ray_leaks_through_shared_vertices_and_edges",
]


def test_the_suite_runs_under_its_xla_settings():
    flags = os.environ["XLA_FLAGS"].split()
    assert all(f in flags for f in SUITE_XLA_FLAGS) or os.environ.get(DEFAULT_XLA) == "1"


@pytest.mark.slow
def test_the_compiler_sensitive_tests_pass_under_the_default_xla_settings():
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, JAX_PLATFORMS="cpu", **{DEFAULT_XLA: "1"})
    env["XLA_FLAGS"] = without_suite_xla_flags(env.get("XLA_FLAGS", ""))
    env.pop("PYTEST_XDIST_WORKER", None)
    assert not any(f in env["XLA_FLAGS"].split() for f in SUITE_XLA_FLAGS)
    argv = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist"]
    proc = subprocess.run([*argv, *TESTS], cwd=root, env=env, capture_output=True, text=True, timeout=600)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    # every test ran (the leak test at its four scales) and passed; none skipped
    assert "4 passed" in out and "skipped" not in out and "failed" not in out, out[-2000:]
