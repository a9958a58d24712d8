"""`require`, the one way a test imports a peer (Mitsuba 3, Ray, FLIP): a missing peer skips its tests, except
under CI (``CI=true``) or with ``JAXSS_REQUIRE_PEERS=1``, where it fails them.

Each case runs in a child process whose import of every peer is made to fail (a finder first on `sys.meta_path`);
the child imports `tests/conftest.py` and neither JAX nor jaxss.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import PEERS, require

TESTS = Path(__file__).resolve().parent

CHILD = r"""
import importlib.abc, json, sys

class Missing(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in PEERS:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None

PEERS = json.loads(sys.argv[2])
sys.meta_path.insert(0, Missing())
sys.path.insert(0, sys.argv[1])
import pytest
from conftest import require

out = {}
for module in PEERS:
    try:
        require(module)
        out[module] = ["imported", ""]
    except pytest.fail.Exception as exc:
        out[module] = ["failed", str(exc)]
    except pytest.skip.Exception as exc:
        out[module] = ["skipped", str(exc)]
out["jax or jaxss imported"] = ["jax" in sys.modules or "jaxss" in sys.modules, ""]
print(json.dumps(out))
"""


def _child(**env) -> dict:
    """What `require` did for each peer in a child process where none imports, with `env` over the environment
    less its CI variables."""
    base = {k: v for k, v in os.environ.items() if k not in ("CI", "JAXSS_REQUIRE_PEERS")}
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(TESTS), json.dumps(list(PEERS))],
        env={**base, **env},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.splitlines()[-1])
    assert out.pop("jax or jaxss imported") == [False, ""]  # the helper is cheap: no JAX
    return out


@pytest.mark.parametrize("env", [{"CI": "true"}, {"JAXSS_REQUIRE_PEERS": "1"}], ids=["CI", "JAXSS_REQUIRE_PEERS"])
def test_a_missing_peer_fails_under_ci(env):
    got = _child(**env)
    assert set(got) == set(PEERS)
    for module, (outcome, message) in got.items():
        _, package, extra = PEERS[module]
        assert outcome == "failed", (module, outcome, message)
        assert package in message and f"pip install -e '.[{extra}]'" in message, message
        assert "{}={} requires it".format(*next(iter(env.items()))) in message, message  # and says why


def test_a_missing_peer_skips_elsewhere():
    got = _child(CI="false")
    assert set(got) == set(PEERS)
    for module, (outcome, message) in got.items():
        _, package, extra = PEERS[module]
        assert outcome == "skipped", (module, outcome, message)
        assert package in message and f"pip install -e '.[{extra}]'" in message, message


def test_an_installed_peer_is_returned(monkeypatch):
    monkeypatch.setitem(PEERS, "json", ("the JSON module", "json", "test"))
    monkeypatch.setenv("CI", "true")
    assert require("json") is json
