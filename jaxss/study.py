"""Studies: experiment configs as data, expanded into flat runs, swept into one JSONL row per run.

A config (TOML, see `experiments/configs/`) says what is fixed (`[fixed]`: resolution, repeats, reference
samples, seeds, colour measure), what is under study (`[study]`: scenes and a list of methods, each with lists
of parameter values to cross) and a `[smoke]` table of overrides that makes the whole study run in seconds.
`expand` turns it into a list of flat dicts, one per run; `sweep` renders each run, scores it against the
scene's cached reference and appends a row. Rows are keyed by a hash of the run, so an interrupted sweep
resumes where it stopped; the results file is rewritten atomically after each row, so a row is there whole
or not at all. A results file whose lines are corrupt or cut off is reported, its good rows kept.

This module knows methods and metrics through their registries; it knows nothing of rays.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import sys
import time
import tomllib
from pathlib import Path

from jaxss import atomic, provenance

_TOP_KEYS = {"name", "description", "command", "expected_minutes", "under_study", "fixed", "study", "smoke"}
_FIXED_KEYS = {"width", "height", "repeats", "ref_spp", "seeds", "measure"}
_SMOKE_KEYS = _FIXED_KEYS | {"scenes", "tau", "spp"}
_METHOD_KEYS = {
    "grid": {"name", "spp"},
    "jittered": {"name", "spp"},
    "sas": {"name", "variant", "tau", "measure"},
}


class ConfigError(ValueError):
    """A study config is invalid; the message names the file and the key."""


def load_config(path) -> dict:
    path = Path(path)
    try:
        cfg = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read config ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    _validate(cfg, path)
    cfg["_path"] = str(path)
    return cfg


def _validate(cfg: dict, path: Path):
    def err(key, msg):
        return ConfigError(f"{path}: {key}: {msg}")

    for k in cfg:
        if k not in _TOP_KEYS:
            raise err(k, f"unknown key (known: {', '.join(sorted(_TOP_KEYS))})")
    for k in ("name", "fixed", "study"):
        if k not in cfg:
            raise err(k, "missing")
    for k in cfg["fixed"]:
        if k not in _FIXED_KEYS:
            raise err(f"fixed.{k}", f"unknown key (known: {', '.join(sorted(_FIXED_KEYS))})")
    for k in cfg.get("smoke", {}):
        if k not in _SMOKE_KEYS:
            raise err(f"smoke.{k}", f"unknown key (known: {', '.join(sorted(_SMOKE_KEYS))})")
    for table in ("fixed", "smoke"):
        t = cfg.get(table, {})
        for k in ("width", "height", "repeats", "ref_spp"):
            if k in t and (not isinstance(t[k], int) or isinstance(t[k], bool) or t[k] < (0 if k == "repeats" else 1)):
                raise err(f"{table}.{k}", f"expected a positive integer, got {t[k]!r}")
        for k in ("width", "height"):
            if k in t and t[k] < 16:
                raise err(f"{table}.{k}", f"must be at least 16 (SSIM uses an 11 x 11 window), got {t[k]!r}")
    study = cfg["study"]
    from jaxss.builtins import BUILTIN_SCENES

    scenes = study.get("scenes")
    if not isinstance(scenes, list) or not scenes:
        raise err("study.scenes", "expected a non-empty list of scene names")
    for s in scenes + cfg.get("smoke", {}).get("scenes", []):
        if s not in BUILTIN_SCENES and not str(s).endswith(".toml"):
            raise err("study.scenes", f"unknown scene {s!r} (known: {', '.join(BUILTIN_SCENES)})")
    methods = study.get("methods")
    if not isinstance(methods, list) or not methods:
        raise err("study.methods", "expected a non-empty list of [[study.methods]] tables")
    for i, m in enumerate(methods):
        name = m.get("name")
        if name not in _METHOD_KEYS:
            raise err(f"study.methods[{i}].name", f"unknown method {name!r} (known: {', '.join(_METHOD_KEYS)})")
        for k, v in m.items():
            if k not in _METHOD_KEYS[name]:
                raise err(
                    f"study.methods[{i}].{k}",
                    f"unknown key for {name} (known: {', '.join(sorted(_METHOD_KEYS[name]))})",
                )
            if k != "name" and not isinstance(v, list):
                raise err(f"study.methods[{i}].{k}", f"expected a list of values, got {v!r}")
        for t in m.get("tau", []):
            if not isinstance(t, (int, float)) or t < 0:
                raise err(f"study.methods[{i}].tau", f"thresholds must be numbers >= 0, got {t!r}")


def expand(cfg: dict, smoke: bool = False, scenes: list[str] | None = None) -> list[dict]:
    """The runs of a study as flat dicts (scene, method and its parameters, resolution, seed, ...).

    `scenes` replaces the study's (or the smoke mode's) list of scenes.
    """
    fixed = dict(cfg["fixed"])
    study = cfg["study"]
    over = cfg.get("smoke", {}) if smoke else {}
    fixed.update({k: v for k, v in over.items() if k in _FIXED_KEYS})
    scenes = scenes or over.get("scenes", study["scenes"])
    runs = []
    for scene in scenes:
        for m in study["methods"]:
            axes = {k: v for k, v in m.items() if k != "name"}
            if smoke and "tau" in axes and "tau" in over:
                axes["tau"] = over["tau"]
            if smoke and "spp" in axes and "spp" in over:
                axes["spp"] = over["spp"]
            keys = sorted(axes)
            for seed in fixed.get("seeds", [0]):
                for values in itertools.product(*(axes[k] for k in keys)):
                    run = {
                        "study": cfg["name"],
                        "scene": scene,
                        "method": m["name"],
                        **dict(zip(keys, values, strict=True)),
                    }
                    if m["name"] == "sas":
                        run.setdefault("measure", fixed.get("measure", "max_channel"))
                        if "tau" in run and not _uses_tau(run.get("variant", "both")):
                            run["tau"] = None  # the threshold does nothing here: one run, not one per tau
                            run.pop("measure")
                    if m["name"] != "grid":
                        run["seed"] = seed
                    run.update({k: fixed[k] for k in ("width", "height", "repeats", "ref_spp") if k in fixed})
                    run["smoke"] = smoke
                    runs.append(run)
    # grid runs do not depend on the seed: keep one of each
    seen, out = set(), []
    for r in runs:
        h = run_hash(r)
        if h not in seen:
            seen.add(h)
            out.append(r)
    return out


def _uses_tau(variant: str) -> bool:
    from jaxss.sas import VARIANTS

    return "color" in VARIANTS.get(variant, ("color",))


def run_hash(run: dict) -> str:
    return hashlib.sha256(json.dumps(run, sort_keys=True).encode()).hexdigest()[:16]


def read_rows(path) -> tuple[list[dict], list[str]]:
    """Rows of a results file, and a problem line for each corrupt or cut-off line (which is skipped)."""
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


def execute(run: dict, out_dir: Path, cache: dict) -> dict:
    """Render and score one run; returns its row (without the bookkeeping fields).

    Times always come from the real run (its median frame after a warm-up). For SAS, the quality numbers come
    from the scene's `SampleCache` (pass 1 and the sixteen sub-pixel samples traced once per scene), and the
    row records whether that cached image is bit-equal to the real run's (`cache_equals_run`).
    """
    import numpy as np

    from jaxss import metrics
    from jaxss.builtins import get_scene
    from jaxss.color import to_uint8
    from jaxss.maps import write_maps
    from jaxss.render import prepare
    from jaxss.sampling import reference, render_method

    key = (run["scene"], run["width"], run["height"], run["ref_spp"])
    if cache.get("key") != key:
        cache.clear()  # one scene at a time in memory
        prep = prepare(get_scene(run["scene"]), run["width"], run["height"])
        ref = reference(prep, spp=run["ref_spp"])
        ref_png = out_dir / "references" / f"{run['scene']}_{run['width']}x{run['height']}.png"
        if not ref_png.exists():
            atomic.write_png(ref_png, to_uint8(ref["image"]))
        cache.update(key=key, prep=prep, ref=ref, ref_png=ref_png)
    prep, ref = cache["prep"], cache["ref"]
    params = {k: run[k] for k in ("spp", "seed", "variant", "tau", "measure") if run.get(k) is not None}
    if run["method"] == "grid":
        params.pop("seed", None)
    res = render_method(prep, run["method"], repeats=run["repeats"], **params)
    image, extra = res.image, {}
    if run["method"] == "sas":
        from jaxss.sas_cache import SampleCache

        if "samples" not in cache:
            cache["samples"] = SampleCache(prep)
        cached = cache["samples"].render(run["variant"], run.get("tau"), run.get("measure"))
        image = cached.image
        extra = {
            "quality_from": "sample_cache",
            "cache_equals_run": bool(
                np.array_equal(cached.image, res.image) and np.array_equal(cached.flags, res.maps["flags"])
            ),
            "cache_build_seconds": cache["samples"].build_seconds,
        }
    sc = metrics.score(image, ref["image"], ref["obj"])
    img = out_dir / "images" / f"{run_hash(run)}.png"
    atomic.write_png(img, to_uint8(image))
    maps = [str(p.relative_to(out_dir)) for p in write_maps(img, res)] if run["method"] == "sas" else []
    return {
        "compile_seconds": res.compile_seconds,
        "run_seconds": res.run_seconds,
        "stage_seconds": res.stage_seconds,
        "rays_per_pixel": res.rays_per_pixel,
        "rays": res.rays,
        "flagged_fraction": res.extra.get("flagged_fraction"),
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
        "status": res.status,
        "density_mean": float(np.mean(res.density)),
        **extra,
    }


def sweep(config_path, out_dir=None, smoke: bool = False, progress: bool = True, scenes=None) -> Path:
    """Run every run of a study that has no row yet in `<out_dir>/results.jsonl`; returns that path.

    `scenes` (a list of scene names) replaces the study's scenes.
    """
    cfg = load_config(config_path)
    if scenes:
        from jaxss.builtins import BUILTIN_SCENES

        for s in scenes:
            if s not in BUILTIN_SCENES and not str(s).endswith(".toml"):
                raise ConfigError(f"scenes: unknown scene {s!r} (known: {', '.join(BUILTIN_SCENES)})")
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
        _write_rows(results, rows)
        if progress:
            _progress(len(rows), len(runs), t0, first)
    if progress:
        sys.stderr.write("\n")
    return results
