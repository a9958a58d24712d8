"""One run of a study: rendered, scored against its scene's reference, its images written; returns its row.

`execute` is what a sweep does per run, in this process (`jaxss.study.sweep`) or in a Ray worker
(`jaxss.study.RayOptions`); `scene_state` keeps one prepared scene and its reference between runs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxss import metrics
from jaxss.io import atomic, checkpoint, provenance, samples_progress
from jaxss.render import prepare, to_uint8
from jaxss.sampling import get_method, reference, render_method
from jaxss.scene import get_scene
from jaxss.study._config import run_hash
from jaxss.study._maps import write_maps
from jaxss.study._retime import run_params
from jaxss.study._roles import method_meta
from jaxss.study._rows import scene_stem
from jaxss.study._timing import timing
from jaxss.trace import status_names


class CacheMismatch(RuntimeError):
    """The image a run's quality numbers come from (SAS: its sample cache, `jaxss.sampling.Method.quality`)
    differs from the real run's: the quality numbers would not be the run's.

    This is a fault of the code, not of one run: a sweep stops on it (here or on Ray) with the setting named.
    """


def _timing_record(seconds) -> dict | None:
    return timing(seconds, f"sweep: {len(seconds)} frame(s) after a warm-up, alone").record() if seconds else None


def scene_key(run: dict) -> tuple:
    """What runs that share a prepared scene and a reference have in common: (scene, width, height, ref_spp)."""
    return (run["scene"], run["width"], run["height"], run["ref_spp"])


def scene_state(run: dict, out_dir: Path, cache: dict, ref=None, progress: bool = False) -> None:
    """Make `cache` hold the prepared scene and reference of `run`'s scene (one scene at a time in memory).

    Args:
        run: one run of `expand`.
        out_dir: the study's output folder (the reference PNG goes to ``references/``).
        cache: the sweep's cache, filled in place (kept when it already holds this scene).
        ref: the scene's `Reference` when it was rendered elsewhere (by another process); None renders or reads it.
        progress: show the reference's rendering on stderr (`jaxss.io.Progress`; nothing when it is cached).
    """
    key = scene_key(run)
    if cache.get("key") == key:
        return
    cache.clear()
    prep = prepare(get_scene(run["scene"]), run["width"], run["height"])
    if ref is None:
        what = f"reference {run['scene']} {run['width']}x{run['height']}, jittered {run['ref_spp']} spp"
        shown, close = samples_progress(what, enabled=progress)
        ref = reference(prep, spp=run["ref_spp"], progress=shown)
        close()
    ref_png = Path(out_dir) / "references" / f"{scene_stem(run['scene'])}_{run['width']}x{run['height']}.png"
    if not ref_png.exists():
        atomic.write_png(ref_png, to_uint8(ref.image))
    cache.update(key=key, prep=prep, ref=ref, ref_png=ref_png)


def execute(run: dict, out_dir: Path, cache: dict, after_render=None) -> dict:
    """Render and score one run; returns its row (without the bookkeeping fields).

    Args:
        run: one run of `expand`.
        out_dir: the study's output folder (images, maps and references go beneath it).
        cache: kept between calls: the prepared scene, its reference and sample caches (one scene at a time).
        after_render: called once the run is rendered, before anything of it is written (fault injection: a Ray
            worker that dies mid-run).

    Times always come from the real run (its median frame after a warm-up); ``timed_on`` names the host, process
    and device that timed it. For SAS, the quality numbers come
    from the scene's `SampleCache` (pass 1 and the sixteen sub-pixel samples traced once per scene; at two
    adaptive levels also the 64 of the 8 x 8 grid), and the
    cached image and flags are checked bit-equal to the real run's: a mismatch raises `CacheMismatch`.

    Raises:
        CacheMismatch: the sample cache's image or flags differ from the real run's.
        jaxss.metrics.NonFiniteError: the run's image or a score is not finite (the run fails; nothing is written).
    """
    scene_state(run, out_dir, cache)
    prep, ref = cache["prep"], cache["ref"]
    params = run_params(run)
    res = render_method(prep, run["method"], repeats=run["repeats"], **params)
    checkpoint("run")
    if after_render is not None:
        after_render()
    image, extra = res.image, {}
    method = get_method(run["method"])
    if method.quality is not None:  # quality numbers from the method's own source (SAS: its sample cache)
        cached, extra = method.quality(prep, params, cache)
        image = cached.image
        same = bool(np.array_equal(cached.image, res.image) and np.array_equal(cached.flags, res.flags))
        if not same:  # the quality numbers would not be the real run's: never a silent mismatch
            raise CacheMismatch(
                f"run {run_hash(run)} ({run['scene']}, {run['method']} {params}): the image its quality numbers "
                f"come from ({extra.get('quality_from')}) differs from the real run's; they cannot stand for the run"
            )
    for name, a in (("image", res.image), ("linear image", res.linear)):
        if not np.all(np.isfinite(a)):
            raise metrics.NonFiniteError(
                f"run {run_hash(run)} ({run['scene']}, {run['method']} {params}): its {name} holds NaN or Inf"
            )
    sc = metrics.score(image, ref.image, ref.obj)
    img = out_dir / "images" / f"{run_hash(run)}.png"
    atomic.write_png(img, to_uint8(image))
    maps = [str(p.relative_to(out_dir)) for p in write_maps(img, res)] if res.flags is not None else []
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
        "timed_on": provenance.where(),
        "method_meta": method_meta(method),
        **extra,
    }
