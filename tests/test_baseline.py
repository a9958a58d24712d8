"""`experiments/_baseline.py`: an earlier commit's jaxss imported beside this one, sharing nothing but JAX."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
from _baseline import baseline, resolve  # noqa: E402

import jaxss.trace  # noqa: E402


def test_a_commit_imports_as_its_own_package():
    mod, full = baseline("HEAD", name="jaxss_head_copy")
    assert len(full) == 40 and full == resolve("HEAD")
    import jaxss_head_copy.trace as t  # noqa: F401  (its modules import each other by the new name)

    assert mod.trace.closest_hit is not jaxss.trace.closest_hit
    assert Path(mod.__file__).parent.name == "jaxss_head_copy"
    q = sys.modules["jaxss_head_copy.trace._queries"]
    assert q._traverse.__module__ == "jaxss_head_copy.trace._traverse"  # not this checkout's traversal
    assert q.Geometry is mod.trace.Geometry and q.Geometry is not jaxss.trace.Geometry
    with pytest.raises(RuntimeError, match="already imported"):
        baseline("HEAD", name="jaxss_head_copy")


def test_an_unknown_commit_is_named_in_the_error():
    with pytest.raises(ValueError, match="no-such-commit"):
        resolve("no-such-commit")
