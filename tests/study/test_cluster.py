"""Sweeps on Ray: the same rows as a serial sweep, and a worker that dies loses nothing."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from jaxss.cli import main
from jaxss.study import FAILED, TIMER, RayOptions, read_failures, read_rows, sweep, write_report

# Ray starts its processes with subprocess (fork, then exec at once), which JAX's fork warning flags
pytestmark = pytest.mark.filterwarnings("ignore:os.fork:RuntimeWarning")
PAPER = Path(__file__).resolve().parents[2] / "experiments" / "configs" / "paper.toml"
# what differs between two sweeps of the same runs: the times, and who measured them
TIMES = {"compile_seconds", "run_seconds", "run_seconds_all", "timing", "stage_seconds", "cache_build_seconds"}
WHO = {"timed_on"}


def comparable(row: dict) -> dict:
    """A row without its times and hosts; of `equal_quality`, the equivalent spp (read off SSIM alone)."""
    out = {k: v for k, v in row.items() if k not in TIMES | WHO}
    out["equal_quality"] = row["equal_quality"]["equivalent_spp"]
    return out


@pytest.mark.slow
def test_a_ray_sweep_gives_the_serial_rows_and_a_dead_worker_loses_nothing(tmp_path, monkeypatch):
    ray = pytest.importorskip("ray", reason="Ray is the cluster extra, which `make test` installs")
    monkeypatch.setenv("JAXSS_CACHE", str(tmp_path / "cache"))
    serial = sweep(PAPER, tmp_path / "serial", smoke=True, progress=False, retime_frames=0)
    rows = {r["hash"]: r for r in read_rows(serial)[0]}
    hashes = list(rows)  # in run order: uniform runs first, SAS last
    once, twice = hashes[1], hashes[-2]
    ray.init(num_cpus=2, resources={TIMER: 1}, include_dashboard=False, log_to_driver=False)
    try:
        # one run's worker dies on its first try (retried, alone), another's on both tries (recorded as failed)
        opts = RayOptions(kill=((once, 1), (twice, 2)))
        out = tmp_path / "ray"
        results = sweep(PAPER, out, smoke=True, progress=False, retime_frames=0, ray=opts)
        got = {r["hash"]: r for r in read_rows(results)[0]}
        assert set(got) == set(hashes) - {twice}
        failed = read_failures(out)
        assert set(failed) == {twice} and failed[twice]["attempts"] == 2
        assert "worker died" in failed[twice]["error"] and failed[twice]["run"] == rows[twice]["run"]
        assert "**1 runs failed and have no row**" in write_report(out).read_text()  # and the report says so
        # the resumed sweep runs only the failed run, and clears the record of its failure
        before = {h: r["run_seconds"] for h, r in got.items()}
        results = sweep(PAPER, out, smoke=True, progress=False, retime_frames=0, ray=RayOptions())
        got = {r["hash"]: r for r in read_rows(results)[0]}
        assert not (out / FAILED).exists() and set(got) == set(hashes)
        assert all(got[h]["run_seconds"] == s for h, s in before.items())
    finally:
        ray.shutdown()
    for h in hashes:  # every field but the times and who measured them, equal to the serial sweep's
        assert comparable(got[h]) == comparable(rows[h]), h
        assert (out / got[h]["image"]).read_bytes() == (tmp_path / "serial" / rows[h]["image"]).read_bytes()
        where = got[h]["timed_on"]
        assert where["ray_node"] and where["timers_per_node"] == 1 and where["pid"] != rows[h]["timed_on"]["pid"]
        assert "ray_node" not in rows[h]["timed_on"]  # the serial sweep timed it in its own process


def test_ray_missing_is_one_line_saying_how_to_install_it(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    code = main(["sweep", str(PAPER), "--smoke", "--quiet", "--ray", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0 and "pip install -e '.[cluster]'" in err
    assert not (tmp_path / "o" / "results.jsonl").exists()


def test_a_cluster_without_the_timer_resource_is_refused_before_any_run(tmp_path, monkeypatch, capsys):
    ray = pytest.importorskip("ray", reason="Ray is the cluster extra, which `make test` installs")
    monkeypatch.setenv("JAXSS_CACHE", str(tmp_path / "cache"))
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)  # no jaxss_timer: no node may time
    try:
        code = main(["sweep", str(PAPER), "--smoke", "--quiet", "--ray", "auto", "--out", str(tmp_path / "o")])
    finally:
        ray.shutdown()
    err = capsys.readouterr().err
    assert code == 2 and TIMER in err and "--resources" in err
    assert read_rows(tmp_path / "o" / "results.jsonl") == ([], [])
