"""Sweeps on Ray: a study's runs as Ray tasks, one per scene and size, rows streamed back to the driver.

`RayOptions` asks `jaxss.study.sweep` to run on Ray: a local instance over this machine's cores, or an existing
cluster (``auto`` or ``ray://HOST:PORT``). The sweep's driver stays the only writer of the results, so resuming,
atomic writes and the rows' form are those of a serial sweep. What runs where:

1. **References**, quality-only work, as concurrent tasks (one per scene and size), before anything is timed.
2. **Runs**, one streaming task per scene and size (`execute` for each run in turn, so the prepared scene, its
   sample cache and the compiled programs serve all of them); each row comes back as soon as it is made, with
   the image files it wrote (workers need no shared file system). A task whose runs are timed holds one unit of
   the node's ``jaxss_timer`` resource: a node times one task at a time by default, so no two timed tasks share
   its cores. Every row names the host, process, Ray node and device that timed it (``timed_on``).
3. **Retiming** of each scene's headline pairs, interleaved on one worker (`time_settings`), also under the timer.

A worker that dies, or a run that raises, fails that run only: it is tried once more (alone), and after a
second failure recorded in ``failed.json`` with its error, for a resumed sweep to try again. A row made by a
worker whose run hash differs from the driver's (other jaxss sources, scene files or decoder versions) is
refused the same way. A sample-cache mismatch (`CacheMismatch`) is no failure of one run but of the code: the
sweep stops with the setting named, as a serial sweep does.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import tempfile
import traceback
import typing
import warnings
from dataclasses import dataclass
from pathlib import Path

from jaxss.io import InputError, atomic, provenance
from jaxss.render import prepare
from jaxss.sampling import load_methods, reference
from jaxss.scene import get_scene
from jaxss.study._config import run_hash
from jaxss.study._execute import CacheMismatch, execute, scene_key, scene_state
from jaxss.study._retime import retime, time_settings

TIMER = "jaxss_timer"  # the Ray resource a timed task holds: nodes offer 1 by default (one timed task at a time)
INSTALL = "pip install -e '.[cluster]'"


class ClusterError(InputError):
    """Ray is missing, unreachable, or its cluster cannot time runs; the message says what to do."""


@dataclass(frozen=True)
class RayOptions:
    """How a sweep runs on Ray.

    Attributes:
        address: None starts a local Ray instance; ``"auto"`` or ``"ray://HOST:PORT"`` joins a running cluster
            (its nodes started with ``--resources='{"jaxss_timer": 1}'``, see ``experiments/cluster/``).
        workers: concurrent tasks of a local instance (its CPUs); None: every core.
        timers: timed tasks a local instance runs at once (its ``jaxss_timer``); more than 1 lets timed runs share
            cores, and every row then says so (``timed_on.timers_per_node``).
        retries: further tries of a failed run before it is recorded as failed.
        kill: run hashes whose worker exits in the middle of them (rendered, nothing written), on their first
            ``kill[hash]`` tries (fault injection, for testing that a dead worker loses nothing).
    """

    address: str | None = None
    workers: int | None = None
    timers: int = 1
    retries: int = 1
    kill: tuple = ()

    def kills(self, h: str, tried: int) -> bool:
        """Whether run `h`'s worker is to die on the try after `tried` failed ones."""
        return any(k == h and tried < n for k, n in self.kill)


def import_ray():
    """The `ray` module, or a `ClusterError` that says how to install it in one line."""
    try:
        import ray
    except ImportError:
        raise ClusterError(f"--ray needs Ray, an optional extra: {INSTALL}") from None
    return ray


def _where(timers) -> dict:
    ray = import_ray()
    return {**provenance.where(), "ray_node": ray.get_runtime_context().get_node_id(), "timers_per_node": timers}


def _compile_cache() -> tuple | None:
    """The driver's persistent compilation cache (folder, least compile seconds kept), for its workers to share."""
    import jax

    folder = jax.config.jax_compilation_cache_dir
    return (folder, jax.config.jax_persistent_cache_min_compile_time_secs) if folder else None


def _use_compile_cache(cache: tuple | None):
    """On a worker: keep compiled programs where the driver keeps them (a worker would otherwise compile all)."""
    import jax

    if cache and not jax.config.jax_compilation_cache_dir:
        jax.config.update("jax_compilation_cache_dir", cache[0])
        jax.config.update("jax_persistent_cache_min_compile_time_secs", cache[1])


def _reference(key: tuple, cache=None):
    """Task: a scene's reference (cached on the worker's disk), for the runs of its scene to share."""
    _use_compile_cache(cache)
    load_methods()
    scene, w, h, ref_spp = key
    return reference(prepare(get_scene(scene), w, h), spp=ref_spp)


@typing.no_type_check  # Ray runs a generator function as a streaming task: a checking wrapper would hide that
def _runs(runs: list[dict], ref, timers, kill: list[str], cache=None):
    """Streaming task: `execute` each run in turn; yields each row with its files, or the run's error."""
    _use_compile_cache(cache)
    load_methods()  # the methods JAXSS_METHODS registers, as in the driver
    tmp = Path(tempfile.mkdtemp(prefix="jaxss-ray-"))
    cache: dict = {}
    try:
        for run in runs:
            h = run_hash(run)
            die = (lambda: os._exit(70)) if h in kill else None  # fault injection: the worker dies mid-run
            where = _where(timers)
            try:
                scene_state(run, tmp, cache, ref)
                done = execute(run, tmp, cache, after_render=die)
                row = {"hash": h, "run": run, **provenance.record(), **done, "timed_on": where}
                names = [row["image"], row["reference_image"], *row["maps"]]
                yield {"row": row, "files": {n: (tmp / n).read_bytes() for n in names}}
            except Exception as exc:  # a run that raises fails alone; the task goes on with the next
                yield {
                    "hash": h,
                    "error": f"{type(exc).__name__}: {exc}",
                    "traceback": traceback.format_exc(),
                    "where": where,
                    "stop": isinstance(exc, CacheMismatch),  # a fault of the code: the driver stops the sweep
                }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _retime_job(job, frames: int, timers, cache=None):
    """Task: one scene's headline settings timed interleaved on this worker (`time_settings`)."""
    _use_compile_cache(cache)
    load_methods()
    (scene, w, h, _), chosen = job
    entry = time_settings(prepare(get_scene(scene), w, h), chosen, frames, progress=False)
    return {**entry, "timed_on": _where(timers)}


def judge(item: dict, run: dict, digest: str) -> tuple[str, str | None]:
    """What the driver does with what a worker sent for `run`: ``("row", None)`` to keep the row, or ``("fail",
    why)`` to fail the run (it is retried, then recorded); a sample-cache mismatch stops the sweep.

    A row is refused when its hash is not the driver's for the same run, or its sources' digest is not `digest`:
    the worker ran other jaxss code, read other scene files or decoded them with other package versions.

    Raises:
        CacheMismatch: the worker found the sample cache's image unequal to the real run's (as a serial sweep
            does, the sweep stops with the setting named; nothing is retried).
    """
    if item.get("stop"):
        raise CacheMismatch(item["error"])
    if "error" in item:
        return "fail", item["error"]
    row = item["row"]
    if row["hash"] != run_hash(run) or row.get("source_digest") != digest:
        return "fail", (
            f"the worker's jaxss sources, scene files or decoders differ (run hash {row['hash']}, sources "
            f"{row.get('source_digest')}; driver {run_hash(run)}, {digest}): install the same code and scenes on "
            "every node"
        )
    return "row", None


class _Session:
    """A connected Ray driver: runs a sweep's runs and its retiming as tasks."""

    def __init__(self, ray, options: RayOptions):
        self.ray, self.options = ray, options
        self.digest = provenance.source_digest()
        self.cache = _compile_cache()
        self.timers = options.timers if options.address is None else None  # per node; unknown on a cluster
        self.remote_ref = ray.remote(num_cpus=1, max_retries=1)(_reference)
        self.remote_runs = ray.remote(num_cpus=1, max_retries=0)(_runs)
        self.remote_retime = ray.remote(num_cpus=1, max_retries=1, resources={TIMER: 1})(_retime_job)

    def _check_timer(self):
        if self.ray.cluster_resources().get(TIMER, 0) < 1:
            raise ClusterError(
                f"the Ray cluster at {self.options.address} has no {TIMER!r} resource, so no node may time runs: "
                f"start each node with `ray start ... --resources='{{\"{TIMER}\": 1}}'` "
                "(see experiments/cluster/slurm_sweep.sh)"
            )

    def run(self, todo: list[dict], out: Path, book) -> None:
        """Run `todo` (runs of `expand`), handing each row to ``book.add`` and each failure to ``book.fail``."""
        if not todo:
            return
        ray, opts = self.ray, self.options
        timed = any(r["repeats"] > 0 for r in todo)
        if timed:
            self._check_timer()
        groups: dict[tuple, list[dict]] = {}
        for r in todo:
            groups.setdefault(scene_key(r), []).append(r)
        refs = {k: self.remote_ref.remote(k, self.cache) for k in groups}  # quality-only, concurrent, before any timing
        ready = {}
        for k, ref in refs.items():
            try:
                ready[k] = ray.get(ref)
            except Exception as exc:  # the scene cannot be made: each of its runs fails with that error
                for run in groups.pop(k):
                    book.fail(run, f"reference: {type(exc).__name__}: {exc}", 1, None)
        tried: dict[str, int] = {}
        pending: dict = {}

        def submit(runs):
            kill = [run_hash(r) for r in runs if opts.kills(run_hash(r), tried.get(run_hash(r), 0))]
            task = self.remote_runs.options(resources={TIMER: 1} if timed else {})
            pending[task.remote(runs, ready[scene_key(runs[0])], self.timers, kill, self.cache)] = list(runs)

        def failed(run, error, where):
            h = run_hash(run)
            tried[h] = tried.get(h, 0) + 1
            if tried[h] <= opts.retries:
                submit([run])  # once more, alone
            else:
                book.fail(run, error, tried[h], where)

        for runs in groups.values():
            submit(runs)
        while pending:
            (gen,), _ = ray.wait(list(pending), num_returns=1)
            rest = pending[gen]
            try:
                item = ray.get(next(gen))
            except StopIteration:
                del pending[gen]
                continue
            except ray.exceptions.RayError as exc:  # the worker died: its current run fails, the rest go on
                del pending[gen]
                failed(rest[0], f"worker died: {type(exc).__name__}: {str(exc).splitlines()[0]}", None)
                if rest[1:]:
                    submit(rest[1:])
                continue
            run = rest.pop(0)
            verdict, what = judge(item, run, self.digest)
            if verdict == "fail":
                failed(run, what, item.get("where") or item.get("row", {}).get("timed_on"))
            else:
                for name, data in item["files"].items():
                    atomic.write_bytes(Path(out) / name, data)
                book.add(item["row"])

    def retime(self, rows: list[dict], out: Path, frames: int, progress=True) -> Path:
        """`jaxss.study.retime` with each scene's job a Ray task under the timer, all scenes at once."""

        def timer(jobs):
            if jobs:
                self._check_timer()
            tasks = [self.remote_retime.remote(j, frames, self.timers, self.cache) for j in jobs]
            for (key, chosen), t in zip(jobs, tasks, strict=True):
                if progress:
                    names = ", ".join(r["hash"][:8] for r in chosen)
                    sys.stderr.write(f"retiming {key[0]} {key[1]}x{key[2]} on Ray, interleaved x{frames}: {names}\n")
                yield self.ray.get(t)

        return retime(rows, out, {}, frames, progress=progress, timer=timer)


@contextlib.contextmanager
def ray_session(options: RayOptions):
    """Connect to Ray as `options` say (starting a local instance if asked), yield a session, then disconnect.

    Raises:
        ClusterError: Ray is not installed, or the cluster cannot be reached.
    """
    ray = import_ray()
    started = not ray.is_initialized()
    if started:
        try:
            with warnings.catch_warnings():
                # Ray starts its processes with subprocess (fork, then exec at once), which JAX's fork warning flags
                warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)
                if options.address is None:
                    ray.init(
                        num_cpus=options.workers or os.cpu_count(),
                        resources={TIMER: options.timers},
                        include_dashboard=False,
                        log_to_driver=False,
                        configure_logging=False,
                    )
                else:  # a cluster's workers do not inherit this process's environment: pass the NaN checks and
                    # the method modules on
                    pass_on = {k: os.environ[k] for k in ("JAXSS_DEBUG_NANS", "JAXSS_METHODS") if os.environ.get(k)}
                    env = {"runtime_env": {"env_vars": pass_on}} if pass_on else {}
                    ray.init(address=options.address, log_to_driver=False, **env)
        except (ConnectionError, RuntimeError) as exc:
            raise ClusterError(f"--ray {options.address or ''}: cannot start or reach Ray ({exc})".strip()) from None
    try:
        yield _Session(ray, options)
    finally:
        if started:
            ray.shutdown()
