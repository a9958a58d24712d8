"""Sweeps: every run of a study rendered, scored and written as one JSONL row.

`sweep` renders each run of `jaxss.study.expand` (`jaxss.study.execute`), here or as Ray tasks
(`jaxss.study.RayOptions`), and appends its row. Rows are keyed by a hash of the run, so an interrupted sweep
resumes where it stopped; the results file is rewritten atomically after each row, so a row is there whole
or not at all. A results file whose lines are corrupt or cut off is reported, its good rows kept. Runs that
fail on Ray (twice) are kept in ``failed.json`` beside the rows, and tried again by a resumed sweep.

This module knows methods and metrics through their registries; it knows nothing of rays.
"""

from __future__ import annotations

import contextlib
import hashlib
import sys
from pathlib import Path

from jaxss.io import Progress, atomic, checkpoint, provenance
from jaxss.metrics import NonFiniteError
from jaxss.sampling import BUILTIN_METHODS, loaded_methods
from jaxss.study._cluster import ClusterError, RayOptions, ray_session
from jaxss.study._config import ConfigError, check_scenes, expand, load_config, run_hash
from jaxss.study._equal import annotate
from jaxss.study._execute import execute, scene_state
from jaxss.study._jsonl import (
    FAILED,
    STALE,
    _write_rows,
    clean_partial,
    move_stale,
    read_failures,
    read_rows,
    row_status_names,
)
from jaxss.study._retime import retime
from jaxss.study._rows import label
from jaxss.study._timing import FRAMES


class _Book:
    """The driver's record of a sweep: rows and failures, each written atomically as it arrives."""

    def __init__(self, out: Path, rows: list[dict], total: int, config_hash: str, progress: bool):
        self.out, self.rows, self.total, self.config_hash = out, rows, total, config_hash
        self.results = out / "results.jsonl"
        self.failed = read_failures(out)
        self.progress = Progress(f"sweep {out.name}", total=total, unit="run", enabled=progress, initial=len(rows))

    def add(self, row: dict):
        """A finished run's row: kept, warned about when its status has a bit set, and written."""
        row["config_hash"] = self.config_hash
        self.rows.append(row)
        bad = row_status_names(row)
        if bad:
            what = f"run {row['hash']} ({row['run']['scene']}, {row['run']['method']})"
            self.progress.write(f"jaxss: warning: {what}: rays not answered exactly: {', '.join(bad)}")
        _write_rows(self.results, self.rows)
        if self.failed.pop(row["hash"], None) is not None:
            self._write_failures()
        self.progress.step(note=f"{row['run']['scene']} {label(row['run'])}")

    def fail(self, run: dict, error: str, attempts: int, where: dict | None):
        """A run that failed its last try: recorded in ``failed.json`` (a resumed sweep tries it again)."""
        h = run_hash(run)
        self.failed[h] = {"run": run, "error": error, "attempts": attempts, "where": where}
        self._write_failures()
        self.progress.write(f"jaxss: warning: run {h} ({run['scene']}, {run['method']}) failed {attempts}x: {error}")

    def _write_failures(self):
        path = self.out / FAILED
        if self.failed:
            atomic.write_json(path, self.failed)
        elif path.exists():
            path.unlink()


def sweep(
    config_path,
    out_dir=None,
    smoke: bool = False,
    progress: bool = True,
    scenes=None,
    retime_frames: int = FRAMES,
    ray: RayOptions | None = None,
) -> Path:
    """Run every run of a study that has no row yet in ``<out_dir>/results.jsonl``, then retime the headlines.

    Each row gets its `equal_quality` record (equivalent spp and the ratios against the uniform curves of its
    scene), recomputed over all rows when the sweep ends. Then, per scene, the settings a report's headline
    ratios compare (`jaxss.study.headline` at each `TARGET_SPP`) are timed again, interleaved, `retime_frames`
    frames each, into ``timings.json`` (kept while the chosen settings and the code are unchanged).

    Args:
        config_path: the study config.
        out_dir: the output folder (default ``out/studies/NAME`` or ``NAME-smoke``).
        smoke: the config's smoke mode.
        progress: show the sweep's progress on stderr (`jaxss.io.Progress`: a bar on a terminal, a line per run
            in a log).
        scenes: scene names that replace the study's.
        retime_frames: frames per setting in the interleaved retiming (0: none).
        ray: run on Ray (`jaxss.study.RayOptions`: a local instance or a cluster) instead of in this process.
            Runs that fail there twice are recorded in ``failed.json`` and left for a resumed sweep.

    Returns:
        The path of the results file.

    Raises:
        ConfigError: an invalid config or scene name.
        ClusterError: `ray` is asked for and Ray is missing, or the cluster cannot time runs, or a method of the
            study was registered in this process and not by a module of ``JAXSS_METHODS`` (Ray workers lack it).
    """
    cfg = load_config(config_path)
    if "motion" in cfg:  # a camera path per scene: every frame of it, scored for flicker
        if ray is not None or scenes:
            raise ConfigError(
                f"{config_path}: motion: a motion study runs whole, in this process (no --ray, no scenes)"
            )
        from jaxss.study._motion import motion_sweep

        return motion_sweep(config_path, out_dir, smoke=smoke, progress=progress)
    if scenes:
        check_scenes(scenes, "scenes")
    runs = expand(cfg, smoke, scenes)
    if ray is not None:  # Ray workers import jaxss afresh: the built-ins, and the methods JAXSS_METHODS registers
        added = sorted({r["method"] for r in runs} - set(BUILTIN_METHODS) - set(loaded_methods()))
        if added:
            raise ClusterError(
                f"{config_path}: method(s) {', '.join(added)} were registered in this process (register_method); "
                "Ray workers import jaxss afresh without them: name the module that registers them in "
                "JAXSS_METHODS, or run this sweep in this process (no --ray)"
            )
    out = Path(out_dir or Path("out") / "studies" / (cfg["name"] + ("-smoke" if smoke else "")))
    results = out / "results.jsonl"
    clean_partial(out)
    rows, problems = read_rows(results)
    for p in problems:
        print(p, file=sys.stderr)
    if problems:  # rewrite without the broken lines, keeping every good row
        _write_rows(results, rows)
    # Only the rows of the study's current runs stay (rows of other scenes of the study too, when `scenes` picks
    # some): a row of other code, scene content or settings moves aside and is never read again.
    current = {run_hash(r) for r in runs} | ({run_hash(r) for r in expand(cfg, smoke)} if scenes else set())
    rows, moved = move_stale(results, rows, current)
    if moved:
        print(
            f"{results}: moved {moved} row(s) that are no current run of this study (other code, scene files or "
            f"settings) to {results.with_name(STALE)}; they are kept there and not read",
            file=sys.stderr,
        )
    done = {r["hash"] for r in rows}
    todo = [r for r in runs if run_hash(r) not in done]
    config_hash = hashlib.sha256(Path(config_path).read_bytes()).hexdigest()[:16]
    book = _Book(out, rows, len(runs), config_hash, progress)
    gone = [h for h in book.failed if h not in current]
    for h in gone:  # a failure of a run the study no longer has says nothing about this study
        del book.failed[h]
    if gone:
        book._write_failures()
    cache: dict = {}
    with ray_session(ray) if ray is not None else contextlib.nullcontext() as session:
        if session is not None:
            session.run(todo, out, book)
        else:
            for run in todo:
                row = {"hash": run_hash(run), "run": run, **provenance.record()}
                try:
                    scene_state(run, out, cache, progress=progress)  # the reference, shown when it is rendered
                    row.update(execute(run, out, cache))
                except NonFiniteError as exc:  # this run's numbers cannot stand: it fails, the sweep goes on
                    book.fail(run, f"{type(exc).__name__}: {exc}", 1, provenance.where())
                    continue
                checkpoint("row")
                book.add(row)
        book.progress.close()
        annotate(rows)
        _write_rows(results, rows)
        if retime_frames and session is not None:
            session.retime(rows, out, retime_frames, progress=progress)
        elif retime_frames:
            retime(rows, out, cache, retime_frames, progress=progress)
    return results
