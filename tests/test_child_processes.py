"""Child processes started as the suite starts them (`sys.executable`, the environment passed on, as in
`tests/render/test_precision.py` and `tests/render/test_devices.py`) check NaNs when the suite does:
`make test-nans` sets ``JAXSS_DEBUG_NANS=1``, and importing jaxss turns on `jax_debug_nans`.
"""

from __future__ import annotations

import os
import subprocess
import sys

import jax
import pytest

CHILD = r"""
import jax
import jax.numpy as jnp
import jaxss
try:
    jax.jit(jnp.log)(-1.0)  # a NaN
    raised = False
except FloatingPointError:
    raised = True
print("RESULT", jax.config.jax_debug_nans, raised)
"""


@pytest.mark.parametrize("value", ["1", None], ids=["JAXSS_DEBUG_NANS=1", "unset"])
def test_a_child_process_checks_nans_when_the_suite_does(monkeypatch, value):
    if value is None:
        monkeypatch.delenv("JAXSS_DEBUG_NANS", raising=False)
    else:
        monkeypatch.setenv("JAXSS_DEBUG_NANS", value)
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    proc = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT "))
    on = value == "1"
    assert line == f"RESULT {on} {on}"  # the flag, and a NaN from a jitted program raises


def test_the_suite_checks_nans_under_make_test_nans():
    if os.environ.get("JAXSS_DEBUG_NANS") == "1":
        assert jax.config.jax_debug_nans
