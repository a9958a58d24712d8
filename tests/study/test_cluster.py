"""Sweeps on Ray: the same rows as a serial sweep, and a worker that dies loses nothing.

The Ray sweep of the smoke `paper` study runs inside that study's smoke test (`tests/study/test_study.py`,
`check_ray_sweep`), beside the serial sweep whose rows it is compared with.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from conftest import require

from jaxss.cli import main
from jaxss.study import TIMER, read_rows

# Ray starts its processes with subprocess (fork, then exec at once), which JAX's fork warning flags
pytestmark = pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")
PAPER = Path(__file__).resolve().parents[2] / "experiments" / "configs" / "paper.toml"


def test_ray_missing_is_one_line_saying_how_to_install_it(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    code = main(["sweep", str(PAPER), "--smoke", "--quiet", "--ray", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0 and "pip install -e '.[cluster]'" in err
    assert not (tmp_path / "o" / "results.jsonl").exists()


def test_a_cluster_without_the_timer_resource_is_refused_before_any_run(tmp_path, monkeypatch, capsys):
    ray = require("ray")
    monkeypatch.setenv("JAXSS_CACHE", str(tmp_path / "cache"))
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)  # no jaxss_timer: no node may time
    try:
        code = main(["sweep", str(PAPER), "--smoke", "--quiet", "--ray", "auto", "--out", str(tmp_path / "o")])
    finally:
        ray.shutdown()
    err = capsys.readouterr().err
    assert code == 2 and TIMER in err and "--resources" in err
    assert read_rows(tmp_path / "o" / "results.jsonl") == ([], [])
