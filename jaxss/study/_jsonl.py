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
    atomic.write_text(path, "".join(atomic.dumps(r, sort_keys=True) + "\n" for r in rows))


STALE = "results.stale.jsonl"


def move_stale(results: Path, rows: list[dict], current: set[str]) -> tuple[list[dict], int]:
    """Keep in `results` exactly the rows of the `current` run hashes; move the others to ``results.stale.jsonl``.

    A row is stale when its hash is no current run's (made by other code, another scene file or another
    config) or when a later row has the same hash. Stale rows are appended to the file beside `results`
    (kept, never read by curves, matches, reports or retiming; a row already there is not written twice)
    before `results` is rewritten, so a kill between the two writes loses no row.

    Args:
        results: the ``results.jsonl``.
        rows: its rows, in file order.
        current: the hashes of the current runs.

    Returns:
        (the current rows in file order, how many rows moved).
    """
    keep, stale, seen = [], [], set()
    for r in reversed(rows):  # of a repeated hash, the last row written stays
        if r["hash"] in current and r["hash"] not in seen:
            seen.add(r["hash"])
            keep.append(r)
        else:
            stale.append(r)
    keep.reverse()
    stale.reverse()
    if stale:
        path = Path(results).with_name(STALE)
        old, _ = read_rows(path)
        have = {atomic.dumps(r, sort_keys=True) for r in old}
        new = [r for r in stale if atomic.dumps(r, sort_keys=True) not in have]
        _write_rows(path, old + new)
        _write_rows(Path(results), keep)
    return keep, len(stale)


def count_stale(folder) -> int:
    """How many rows a study folder keeps aside as stale (``results.stale.jsonl``; see `move_stale`)."""
    return len(read_rows(Path(folder) / STALE)[0])


def row_status_names(row: dict) -> list[str]:
    """The status names of a row: its run's, and its reference's and sample cache's, prefixed.

    Args:
        row: a result row (rows written before names were recorded hold the status word as an int).

    Returns:
        For example ``["step_limit", "reference: stack_overflow"]``; ``[]`` when every ray was answered exactly.
        A row that dropped ray-tree branches (``dropped_branches`` > 0) has ``stream_limit`` whether or not its
        status word holds the bit.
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
    if (row.get("dropped_branches") or 0) > 0 and "stream_limit" not in out:  # rows made before the bit existed
        out.append("stream_limit")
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


def clean_partial(folder) -> list[Path]:
    """Remove the temporary files a killed writer left in a study folder (`jaxss.io.atomic`'s ``.NAME.*.tmp``).

    A write is whole or absent: its temporary file is never read, and a process killed mid-write leaves it
    behind. Each one removed is named on stderr.

    Returns:
        The paths removed.
    """
    folder = Path(folder)
    gone = sorted(folder.rglob(".*.tmp")) if folder.is_dir() else []
    for p in gone:
        p.unlink(missing_ok=True)
        sys.stderr.write(f"jaxss: removed {p}, a file a killed writer left unfinished\n")
    return gone
