"""Sweeps: every run of a study rendered, scored and written as one JSONL row.

`sweep` renders each run of `jaxss.study.expand`, scores it against the
scene's cached reference and appends a row. Rows are keyed by a hash of the run, so an interrupted sweep
resumes where it stopped; the results file is rewritten atomically after each row, so a row is there whole
or not at all. A results file whose lines are corrupt or cut off is reported, its good rows kept.

This module knows methods and metrics through their registries; it knows nothing of rays.
"""

from __future__ import annotations

import hashlib
import sys
import time
from pathlib import Path

import numpy as np

from jaxss import metrics
from jaxss.io import atomic, provenance
from jaxss.render import prepare, to_uint8
from jaxss.sampling import get_method, reference, render_method
from jaxss.sampling.sas import SampleCache, SASConfig
from jaxss.scene import get_scene
from jaxss.study._config import check_scenes, expand, load_config, run_hash
from jaxss.study._equal import annotate
from jaxss.study._jsonl import _write_rows, read_rows, row_status_names
from jaxss.study._maps import write_maps
from jaxss.study._retime import retime, run_params
from jaxss.study._timing import FRAMES, timing
from jaxss.trace import status_names


def _progress(done, total, t0, first_done):
    elapsed = time.perf_counter() - t0
    new = done - first_done
    eta = (elapsed / new) * (total - done) if new > 0 else float("nan")
    width = 30
    fill = int(width * done / max(total, 1))
    sys.stderr.write(
        f"\r[{'#' * fill}{'.' * (width - fill)}] {done}/{total} runs, {elapsed:6.0f} s elapsed, "
        f"{'?' if eta != eta else f'{eta:.0f}'} s left   "
    )
    sys.stderr.flush()


def _timing_record(seconds) -> dict | None:
    return timing(seconds, f"sweep: {len(seconds)} frame(s) after a warm-up, alone").record() if seconds else None


def execute(run: dict, out_dir: Path, cache: dict) -> dict:
    """Render and score one run; returns its row (without the bookkeeping fields).

    Args:
        run: one run of `expand`.
        out_dir: the study's output folder (images, maps and references go beneath it).
        cache: kept between calls: the prepared scene, its reference and sample caches (one scene at a time).

    Times always come from the real run (its median frame after a warm-up). For SAS, the quality numbers come
    from the scene's `SampleCache` (pass 1 and the sixteen sub-pixel samples traced once per scene), and the
    row records whether that cached image is bit-equal to the real run's (`cache_equals_run`).
    """
    key = (run["scene"], run["width"], run["height"], run["ref_spp"])
    if cache.get("key") != key:
        cache.clear()  # one scene at a time in memory
        prep = prepare(get_scene(run["scene"]), run["width"], run["height"])
        ref = reference(prep, spp=run["ref_spp"])
        ref_png = out_dir / "references" / f"{run['scene']}_{run['width']}x{run['height']}.png"
        if not ref_png.exists():
            atomic.write_png(ref_png, to_uint8(ref.image))
        cache.update(key=key, prep=prep, ref=ref, ref_png=ref_png)
    prep, ref = cache["prep"], cache["ref"]
    method = get_method(run["method"])
    params = run_params(run)
    res = render_method(prep, run["method"], repeats=run["repeats"], **params)
    image, extra = res.image, {}
    if run["method"] == "sas":
        p = method.parse(params)
        seed = p["seed"] if p["jitter"] else 0  # without jitter the seed moves no sample: one cache serves all
        key = ("samples", p["jitter"], seed)
        if key not in cache:
            cache[key] = SampleCache(prep, SASConfig(jitter=p["jitter"], seed=seed))
        samples = cache[key]
        cached = samples.render(p["variant"], p["tau"], p["measure"], p["normal_angle_deg"], p["tests"])
        image = cached.image
        same = bool(np.array_equal(cached.image, res.image) and np.array_equal(cached.flags, res.flags))
        if not same:  # the quality numbers would not be the real run's: never a silent mismatch
            raise RuntimeError(
                f"run {run_hash(run)} ({run['scene']}, sas {params}): the sample cache's image differs from the real "
                "run's; its quality numbers cannot stand for the run"
            )
        extra = {
            "quality_from": "sample_cache",
            "cache_equals_run": same,
            "cache_build_seconds": samples.build_seconds,
            "cache_status": status_names(samples.status),
        }
    sc = metrics.score(image, ref.image, ref.obj)
    img = out_dir / "images" / f"{run_hash(run)}.png"
    atomic.write_png(img, to_uint8(image))
    maps = [str(p.relative_to(out_dir)) for p in write_maps(img, res)] if run["method"] == "sas" else []
    return {
        "compile_seconds": res.compile_seconds,
        "run_seconds": res.run_seconds,
        "run_seconds_all": res.run_seconds_all,
        "timing": _timing_record(res.run_seconds_all),
        "lanes": res.extra.get("lanes"),
        "stage_seconds": res.stage_seconds,
        "rays_per_pixel": res.rays_per_pixel,
        "rays": res.rays,
        "flagged_fraction": res.extra.get("flagged_fraction"),
        "dropped_branches": res.extra.get("dropped_branches"),
        "dropped_weight_per_ray": res.extra.get("dropped_weight_per_ray"),
        "ssim": sc["ssim"],
        "psnr": sc["psnr"],
        "psnr_capped": sc["psnr_capped"],
        "ssim_edges": sc["ssim_edges"],
        "psnr_edges": sc["psnr_edges"],
        "flip": sc["flip"],
        "ssim_settings": sc["ssim_settings"],
        "image": str(img.relative_to(out_dir)),
        "maps": maps,
        "reference_image": str(cache["ref_png"].relative_to(out_dir)),
        "status": status_names(res.status),
        "reference_status": None if ref.status is None else status_names(ref.status),
        "density_mean": float(np.mean(res.density)),
        **extra,
    }


def sweep(
    config_path, out_dir=None, smoke: bool = False, progress: bool = True, scenes=None, retime_frames: int = FRAMES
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
        progress: show a progress bar with the time left on stderr.
        scenes: scene names that replace the study's.
        retime_frames: frames per setting in the interleaved retiming (0: none).

    Returns:
        The path of the results file.

    Raises:
        ConfigError: an invalid config or scene name.
    """
    cfg = load_config(config_path)
    if scenes:
        check_scenes(scenes, "scenes")
    runs = expand(cfg, smoke, scenes)
    out = Path(out_dir or Path("out") / "studies" / (cfg["name"] + ("-smoke" if smoke else "")))
    results = out / "results.jsonl"
    rows, problems = read_rows(results)
    for p in problems:
        print(p, file=sys.stderr)
    done = {r["hash"] for r in rows}
    todo = [r for r in runs if run_hash(r) not in done]
    if problems:  # rewrite without the broken lines, keeping every good row
        _write_rows(results, rows)
    cache: dict = {}
    t0 = time.perf_counter()
    first = len(runs) - len(todo)
    config_hash = hashlib.sha256(Path(config_path).read_bytes()).hexdigest()[:16]
    if progress:
        _progress(first, len(runs), t0, first)
    for run in todo:
        row = {"hash": run_hash(run), "config_hash": config_hash, "run": run, **provenance.record()}
        row.update(execute(run, out, cache))
        rows.append(row)
        bad = row_status_names(row)
        if bad:
            what = f"run {row['hash']} ({run['scene']}, {run['method']})"
            sys.stderr.write(f"\njaxss: warning: {what}: rays not answered exactly: {', '.join(bad)}\n")
        _write_rows(results, rows)
        if progress:
            _progress(len(rows), len(runs), t0, first)
    if progress:
        sys.stderr.write("\n")
    annotate(rows)
    _write_rows(results, rows)
    if retime_frames:
        retime(rows, out, cache, retime_frames, progress=progress)
    return results
