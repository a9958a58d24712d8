"""A sweep killed with SIGKILL (no handler runs, no file is closed) resumes to the rows of an uninterrupted one.

Each kill is a real `jaxss sweep` process that sends itself SIGKILL at a named point (`jaxss.io.checkpoint`,
``JAXSS_KILL_AT``); the next process resumes where it died. The study is the smoke `paper` study's scene, size
and reference (fence, 32 x 32, 4 spp), so every process reads the suite's compiled programs from the persistent
cache. A Ray worker killed mid-run is tested with the Ray sweep (`tests/study/test_study.py`, `check_ray_sweep`).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest
from test_study import comparable

from jaxss.study import TIMINGS, read_rows, sweep

CONFIG = (
    'name = "k"\n[fixed]\nwidth = 32\nheight = 32\nrepeats = 1\nref_spp = 4\n[study]\nscenes = ["fence"]\n'
    '[[study.methods]]\nname = "grid"\nspp = [1, 4, 9]\n[[study.methods]]\nname = "sas"\nvariant = ["both"]\n'
    "tau = [0.02]\n"
)
# In order, each in a new process resuming the last: during the 2nd run (rendered, nothing written); in an
# atomic write (its temporary file written, not renamed: the next run's image); between a run's image and its
# row; during the retiming (frames measured, timings.json not written).
KILLS = ("run:2", "write:1", "row:1", "retime:1")


@pytest.mark.slow
def test_a_sweep_killed_at_any_point_resumes_to_the_rows_of_an_uninterrupted_one(tmp_path, monkeypatch):
    monkeypatch.setenv("JAXSS_CACHE", str(tmp_path / "cache"))
    cfg = tmp_path / "k.toml"
    cfg.write_text(CONFIG)
    out, whole = tmp_path / "killed", tmp_path / "whole"
    env = {**os.environ, "JAXSS_CACHE": str(tmp_path / "cache")}
    left = []
    for kill in KILLS:
        proc = subprocess.run(
            [sys.executable, "-m", "jaxss.cli", "sweep", str(cfg), "--out", str(out), "--quiet"],
            env={**env, "JAXSS_KILL_AT": kill},
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert proc.returncode == -signal.SIGKILL, (kill, proc.returncode, proc.stderr[-2000:])
        left.append(sorted(p.name for p in out.rglob(".*.tmp")))
    assert left[1], "the kill inside a write left its temporary file"
    sweep(cfg, out, progress=False)  # resumes, here, to the end
    sweep(cfg, whole, progress=False)  # the same study, never killed
    assert not list(out.rglob(".*.tmp")), "a resumed sweep leaves no half-written file"
    got, problems = read_rows(out / "results.jsonl")
    want, _ = read_rows(whole / "results.jsonl")
    assert not problems and len(got) == len(want) == 4
    want = {r["hash"]: r for r in want}
    for r in got:  # every field but the times and who measured them
        assert comparable(r) == comparable(want[r["hash"]]), r["hash"]
        assert (out / r["image"]).read_bytes() == (whole / r["image"]).read_bytes()
        for m in r["maps"]:
            assert (out / m).read_bytes() == (whole / m).read_bytes()
    t_got, t_want = (json.loads((d / TIMINGS).read_text()) for d in (out, whole))
    assert {k: v["hashes"] for k, v in t_got.items()} == {k: v["hashes"] for k, v in t_want.items()}
    assert all(v["settings"] for v in t_got.values())
