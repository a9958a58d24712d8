"""The notebooks run top to bottom in smoke mode and import only jaxss and the project's listed packages; the
committed ones hold their outputs, figures included, made by the code and the inputs as they are now
(`experiments/run_notebooks.py` executes them, `make notebooks`)."""

from __future__ import annotations

import ast
import contextlib
import io
import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
ALLOWED = {"jaxss", "numpy", "matplotlib", "trimesh", "skimage", "colour", "os", "pathlib", "json", "math"}
ALLOWED |= {"IPython"}  # the kernel a notebook runs in (its `display`; the notebooks fall back to print without it)


def code_cells(path: Path) -> list[str]:
    """The Python of each code cell of `path`, its IPython magics (``%matplotlib inline``) left out."""
    nb = json.loads(path.read_text())
    cells = ["".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code"]
    return ["".join(line for line in src.splitlines(keepends=True) if not line.startswith("%")) for src in cells]


def test_the_tour_and_the_analysis_notebooks_exist():
    assert {p.stem for p in NOTEBOOKS} >= {"tour", "analysis"}


def run_notebook(path: Path, tmp_path: Path, monkeypatch, env: dict[str, str]) -> dict:
    """Run the code cells of `path` in order in one namespace (with `env` set, in `tmp_path`); the namespace, whose
    ``__stdout__`` holds what each code cell printed."""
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
    printed = []
    try:
        for i, src in enumerate(cells):
            out = io.StringIO()
            try:
                with contextlib.redirect_stdout(out):
                    exec(compile(src, f"{path.name}[cell {i}]", "exec"), ns)
            except Exception as exc:  # name the cell that failed
                raise AssertionError(f"{path.name}: code cell {i} failed: {exc!r}") from exc
            printed.append(out.getvalue())
    finally:
        plt.close("all")
    ns["__stdout__"] = printed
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
    # the motion study's committed rows, every one, each scene's settings with their TE ratios
    motion = ROOT / "experiments" / "results" / "beyond_motion"
    assert [r["hash"] for r in ns["m_rows"]] == [r["hash"] for r in file_rows(motion / "results.jsonl")]
    assert not ns["m_problems"] and set(ns["m_scenes"]) == {r["run"]["scene"] for r in ns["m_rows"]}
    assert all(np.isfinite(r["te_ratio_grid64"]) and r["te_ratio_grid64"] > 0 for r in ns["m_rows"])
    assert {f.name for f in ns["figures"]} == {p.name for p in (motion / "report").glob("*.png")} != set()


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


@pytest.mark.parametrize(
    "path",
    [pytest.param(p, marks=pytest.mark.slow(seconds=40)) if p.stem == "tour" else p for p in NOTEBOOKS],
    ids=[p.stem for p in NOTEBOOKS],
)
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
    # re-executed on the committed rows, it prints what the committed notebook shows, to the character (every
    # number there comes from the committed rows and timings); outside a kernel `display` prints each figure's
    # repr (and each image's, the motion report's figures), which a kernel shows as the image instead
    committed = [stream_text(c) for c in committed_cells(ROOT / "notebooks" / "analysis.ipynb")]
    figure = re.compile(r"^(Figure\(\d+x\d+\)|<IPython\.core\.display\.Image object>)\n", re.MULTILINE)
    assert [figure.sub("", out) for out in ns["__stdout__"]] == committed


def committed_cells(path: Path) -> list[dict]:
    """The code cells of the committed notebook `path`, outputs included."""
    return [c for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "code"]


def stream_text(cell: dict) -> str:
    """What a committed code cell printed (its stdout streams, joined)."""
    return "".join(
        "".join(o["text"]) for o in cell.get("outputs", []) if o["output_type"] == "stream" and o["name"] == "stdout"
    )


def figures_expected(stem: str) -> int:
    """The figures a notebook shows at least, in full mode: the tour's five figure cells; in the analysis, the
    error-against-time front and the trade-off plot of each scene of the committed rows."""
    if stem == "tour":
        return 5
    return 2 * len({r["run"]["scene"] for r in file_rows(ROOT / "experiments" / "results" / "paper" / "results.jsonl")})


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_the_committed_notebooks_hold_their_outputs_made_by_the_committed_code(path):
    from jaxss.io import provenance

    nb = json.loads(path.read_text())
    cells = committed_cells(path)
    stamp = nb["metadata"].get("jaxss")
    assert stamp, f"{path.name} is not executed: run `make notebooks`"
    assert stamp["mode"] == "full"
    inputs = tuple(ROOT / p for p in stamp["inputs"])
    motion = ROOT / "experiments" / "results" / "beyond_motion"
    analysis = (
        ROOT / "experiments" / "results" / "paper" / "results.jsonl",
        motion / "results.jsonl",
        motion / "scenes.json",
        *sorted((motion / "report").glob("*.png")),
    )
    assert inputs == (analysis if path.stem == "analysis" else ())
    digest = provenance.notebook_digest(["".join(c["source"]) for c in cells], inputs)
    assert stamp["digest"] == digest, (
        f"{path.name} was executed by other code or on other inputs than these: run `make notebooks`"
    )
    for i, c in enumerate(cells):
        kinds = [o["output_type"] for o in c.get("outputs", [])]
        assert kinds, f"{path.name}: code cell {i} has no output"
        assert "error" not in kinds, f"{path.name}: code cell {i} failed when executed"
        for o in c["outputs"]:
            if o["output_type"] == "stream":
                assert o["name"] == "stdout", f"{path.name}: code cell {i} wrote to stderr: {''.join(o['text'])[:300]}"
    images = [
        o["data"]["image/png"]
        for c in cells
        for o in c["outputs"]
        if o["output_type"] in ("display_data", "execute_result") and "image/png" in o.get("data", {})
    ]
    assert len(images) >= figures_expected(path.stem), f"{path.name} shows {len(images)} figures"
    import base64

    for png in images:
        assert base64.b64decode("".join(png) if isinstance(png, list) else png)[:8] == b"\x89PNG\r\n\x1a\n"
