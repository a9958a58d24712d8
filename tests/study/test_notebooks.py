"""The notebooks run top to bottom in smoke mode and import only jaxss and the project's listed packages."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
ALLOWED = {"jaxss", "numpy", "matplotlib", "trimesh", "skimage", "colour", "os", "pathlib", "json", "math"}


def code_cells(path: Path) -> list[str]:
    nb = json.loads(path.read_text())
    return ["".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code"]


def test_the_tour_and_the_analysis_notebooks_exist():
    assert {p.stem for p in NOTEBOOKS} >= {"tour", "analysis"}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_in_smoke_mode(path, tmp_path, monkeypatch):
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

    monkeypatch.setenv("JAXSS_SMOKE", "1")
    monkeypatch.setenv("JAXSS_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("JAXSS_CONFIGS", str(ROOT / "experiments" / "configs"))
    monkeypatch.setenv("JAXSS_RESULTS", str(tmp_path / "study" / "results.jsonl"))  # not in the repository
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
    if path.stem == "analysis":
        assert ns["rows"] and not ns["problems"] and ns["scenes"]
    if path.stem == "tour":
        assert set(ns["runs"]) >= {"grid 1 spp", "SAS both"}
