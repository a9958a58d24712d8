"""Execute the notebooks in place, in full mode, and stamp each with the code and inputs that made its outputs.

    python experiments/run_notebooks.py [notebooks/tour.ipynb notebooks/analysis.ipynb]

Each notebook runs top to bottom in a fresh Jupyter kernel (the figures inline, as a reader sees them): the
analysis notebook on the committed `experiments/results/paper` rows, the tour on the built-in scenes. Its
``metadata.jaxss`` records `jaxss.io.provenance.notebook_digest` of its code cells, the jaxss sources and its
input files, with the device, the JAX version and the commit; `tests/study/test_notebooks.py` fails when the
committed outputs were made by other code or inputs. A notebook that fails is left as it was (it is written to a
temporary name, then renamed).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient

from jaxss.io import atomic, provenance

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = (ROOT / "notebooks" / "tour.ipynb", ROOT / "notebooks" / "analysis.ipynb")
PAPER_ROWS = ROOT / "experiments" / "results" / "paper" / "results.jsonl"
MOTION = ROOT / "experiments" / "results" / "beyond_motion"


def inputs(path: Path) -> tuple[Path, ...]:
    """The data files a notebook reads (for the analysis the committed paper rows, and the motion study's rows,
    scene records and report figures; none for the tour)."""
    if path.stem != "analysis":
        return ()
    return (PAPER_ROWS, MOTION / "results.jsonl", MOTION / "scenes.json", *sorted((MOTION / "report").glob("*.png")))


def code_cells(nb) -> list[str]:
    """The sources of a notebook's code cells, in order."""
    return [c.source for c in nb.cells if c.cell_type == "code"]


def execute(path: Path, timeout: int) -> float:
    """Run `path` in a fresh kernel, stamp it and write it in place; the seconds it took."""
    nb = nbformat.read(path, as_version=4)
    env = {"JAXSS_SMOKE": "0"}
    if path.stem == "analysis":
        env["JAXSS_RESULTS"] = str(PAPER_ROWS)
        env["JAXSS_MOTION"] = str(MOTION)
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)  # the kernel inherits this process's environment
    t = time.perf_counter()
    try:
        NotebookClient(
            nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": str(ROOT)}}
        ).execute()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    seconds = time.perf_counter() - t
    nb.metadata["jaxss"] = {
        "digest": provenance.notebook_digest(code_cells(nb), inputs(path)),
        "inputs": [str(p.relative_to(ROOT)) for p in inputs(path)],
        "mode": "full",
        "seconds": round(seconds, 1),
        **provenance.record(),
    }
    atomic.write_text(path, nbformat.writes(nb) + "\n")
    return seconds


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("notebooks", nargs="*", type=Path, default=list(NOTEBOOKS))
    ap.add_argument("--timeout", type=int, default=1800, help="seconds a cell may run")
    args = ap.parse_args(argv)
    print(provenance.banner(), flush=True)
    for path in args.notebooks:
        print(f"{path.name}: running", flush=True)
        seconds = execute(path.resolve(), args.timeout)
        print(f"{path.name}: executed in {seconds:.0f} s, written", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
