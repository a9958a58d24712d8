"""Results files: one JSON row per run, read tolerantly (corrupt lines reported) and written atomically."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from jaxss.io import atomic
from jaxss.trace import status_names


def read_rows(path) -> tuple[list[dict], list[str]]:
    """The rows of a results file.

    Args:
        path: a ``results.jsonl``.

    Returns:
        (rows, problems): the good rows, and one line naming the file and line number for each corrupt or
        cut-off line (which is skipped). No file: ([], []).
    """
    path = Path(path)
    if not path.exists():
        return [], []
    rows, problems = [], []
    for i, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
            if not isinstance(row, dict) or "hash" not in row:
                raise ValueError("not a result row")
            rows.append(row)
        except (json.JSONDecodeError, ValueError) as exc:
            problems.append(f"{path}:{i}: skipped a corrupt or cut-off row ({exc})")
    return rows, problems


def _write_rows(path: Path, rows: list[dict]):
    atomic.write_text(path, "".join(json.dumps(r, sort_keys=True) + "\n" for r in rows))


def row_status_names(row: dict) -> list[str]:
    """The status names of a row: its run's, and its reference's and sample cache's, prefixed.

    Args:
        row: a result row (rows written before names were recorded hold the status word as an int).

    Returns:
        For example ``["step_limit", "reference: stack_overflow"]``; ``[]`` when every ray was answered exactly.
        A status word with bits no `jaxss.trace.Status` names is reported as such, never dropped.
    """

    def names(st):
        if isinstance(st, int):
            try:
                return status_names(st)
            except ValueError:
                return [f"unknown status word {st}"]
        return [str(x) for x in st or []]

    out = names(row.get("status"))
    out += [f"reference: {n}" for n in names(row.get("reference_status"))]
    out += [f"sample cache: {n}" for n in names(row.get("cache_status"))]
    return out


FAILED = "failed.json"


def read_failures(out) -> dict:
    """The runs of study folder `out` that failed their last try: ``{hash: {"run", "error", "attempts", "where"}}``."""
    path = Path(out) / FAILED
    try:
        return json.loads(path.read_text()) if path.exists() else {}
    except json.JSONDecodeError as exc:
        sys.stderr.write(f"{path}: unreadable ({exc}); its runs are tried again\n")
        return {}
