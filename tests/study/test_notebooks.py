"""The notebooks run top to bottom in smoke mode and import only jaxss and the project's listed packages."""

from __future__ import annotations

import ast
import json
import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
ALLOWED = {"jaxss", "numpy", "matplotlib", "trimesh", "skimage", "colour", "os", "pathlib", "json", "math"}
ALLOWED |= {"IPython"}  # the kernel a notebook runs in (its `display`; the notebooks fall back to print without it)


def code_cells(path: Path) -> list[str]:
    nb = json.loads(path.read_text())
    return ["".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code"]


def test_the_tour_and_the_analysis_notebooks_exist():
    assert {p.stem for p in NOTEBOOKS} >= {"tour", "analysis"}


def run_notebook(path: Path, tmp_path: Path, monkeypatch, env: dict[str, str]) -> dict:
    """Run the code cells of `path` in order in one namespace (with `env` set, in `tmp_path`); the namespace."""
    cells = code_cells(path)
    imported = set()
    for src in cells:
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                imported.add(node.module.split(".")[0])
    assert imported <= ALLOWED, f"{path.name} imports {sorted(imported - ALLOWED)}"
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for key, value in env.items():
        monkeypatch.setenv(key, value)
    monkeypatch.chdir(tmp_path)
    ns: dict = {"__name__": "__main__"}
    try:
        for i, src in enumerate(cells):
            try:
                exec(compile(src, f"{path.name}[cell {i}]", "exec"), ns)
            except Exception as exc:  # name the cell that failed
                raise AssertionError(f"{path.name}: code cell {i} failed: {exc!r}") from exc
    finally:
        plt.close("all")
    return ns


def file_rows(path: Path) -> list[dict]:
    """The rows of a results file, one JSON object per non-blank line."""
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def check_analysis(ns: dict, results: Path):
    """The analysis notebook read every row of `results`, in order, and named its scenes."""
    assert Path(ns["results"]) == results
    expected = file_rows(results)
    assert expected and not ns["problems"]
    assert [r["hash"] for r in ns["rows"]] == [r["hash"] for r in expected]
    assert ns["scenes"] == sorted({r["run"]["scene"] for r in expected})
    assert all("equal_quality" in r for r in ns["rows"])


def check_tour(ns: dict):
    """The tour's renders have the size it asked for, finite values and the rays their methods trace."""
    size = ns["SIZE"]
    assert size == 32  # smoke mode
    renders = {**ns["runs"], **{f"levels {n}": r for n, r in ns["levels"].items()}, **ns["settings"]}
    for name, r in renders.items():
        assert r.image.shape == r.linear.shape == (size, size, 3), name
        assert np.all(np.isfinite(r.linear)) and r.image.min() >= 0.0 and r.image.max() <= 1.0, name
        assert r.density.shape == (size, size) and r.rays_per_pixel == pytest.approx(r.density.mean()), name
        assert r.status == 0, name
    runs = ns["runs"]
    assert runs["grid 1 spp"].rays_per_pixel == 1.0 and np.all(runs["grid 1 spp"].density == 1)
    assert runs["grid 16 spp"].rays_per_pixel == 16.0
    for name in ("SAS both", "SAS features"):
        r = runs[name]
        flagged = int(r.maps["flags"].sum())
        assert r.rays_per_pixel == pytest.approx(1 + 4 * flagged / size**2), name
        assert 1.0 < r.rays_per_pixel < 5.0, name  # some quadrants flagged, far fewer rays than 16 spp
    ref = ns["ref"]  # rendered afresh into the test's cache
    assert ref.image.shape == (size, size, 3) and np.all(np.isfinite(ref.linear)) and ref.status == 0
    assert not ref.cached and Path(ref.path).is_relative_to(Path(os.environ["JAXSS_CACHE"]))
    b = ns["b"]  # the 2-rays-per-pixel budget: reachable exactly when the tau-independent floor fits
    assert b.reachable == (b.floor <= 2.0)
    assert b.rays_per_pixel <= 2.0 if b.reachable else b.rays_per_pixel == b.floor
    assert 1.0 < b.floor <= runs["SAS both"].rays_per_pixel  # the default tau flags at least the floor
    dens = ns["levels"][2].maps["level_density"]
    assert dens.shape == (3, size, size) and np.all(dens[0] == 1)
    np.testing.assert_allclose(dens.sum(0), ns["levels"][2].density)


SMOKE_ENV = {"JAXSS_SMOKE": "1", "JAXSS_CONFIGS": str(ROOT / "experiments" / "configs")}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_in_smoke_mode(path, tmp_path, monkeypatch):
    results = tmp_path / "study" / "results.jsonl"  # not in the repository: the smoke sweep writes it
    env = {**SMOKE_ENV, "JAXSS_CACHE": str(tmp_path / "cache"), "JAXSS_RESULTS": str(results)}
    ns = run_notebook(path, tmp_path, monkeypatch, env)
    if path.stem == "analysis":
        check_analysis(ns, results)
    if path.stem == "tour":
        check_tour(ns)


def test_the_analysis_notebook_reads_the_committed_paper_results(tmp_path, monkeypatch):
    results = ROOT / "experiments" / "results" / "paper" / "results.jsonl"
    env = {"JAXSS_SMOKE": "0", "JAXSS_CACHE": str(tmp_path / "cache"), "JAXSS_RESULTS": str(results)}
    ns = run_notebook(ROOT / "notebooks" / "analysis.ipynb", tmp_path, monkeypatch, env)
    check_analysis(ns, results)
    assert len(ns["rows"]) == sum(1 for line in results.read_text().splitlines() if line.strip())
