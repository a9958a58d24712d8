"""Motion studies: every method of a config rendered on every frame of a camera path, scored for flicker.

`motion_sweep` runs a config with a ``[motion]`` table (`jaxss.study.parse_motion`): per scene and frame it bins the
moved camera (`jaxss.render.bin_camera`, inside every timed frame too), renders two independent references (the
reference seed and the next one, cached on disk), traces the pixel centres for the reprojection, then renders each
setting once untimed and `repeats` times timed, the settings' order rotated from frame to frame so that none is
always first. Per setting it records the temporal error (`jaxss.metrics.temporal_error`, plain and
motion-compensated through the centre hits, disocclusions left out and counted), the floor between the two
references, the ratio to the 64-spp grid's, the grid-equivalent spp on the grid's TE curve, the per-frame 1 - SSIM,
rays and lanes per frame, the frame times (median and quartiles over the frames) and, for SAS, the flag churn.
"""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from jaxss import metrics
from jaxss.io import Progress, atomic, checkpoint, provenance
from jaxss.render import bin_camera, prepare
from jaxss.sampling import REFERENCE_SEED, reference, render_method
from jaxss.scene import get_scene
from jaxss.study._config import expand, load_config
from jaxss.study._jsonl import STALE, move_stale, read_rows
from jaxss.study._paths import MotionConfigError, parse_motion, path_cameras
from jaxss.study._retime import run_params
from jaxss.study._rows import label, scene_stem
from jaxss.study._temporal import (
    GRID_TOP,
    centre_surface,
    flag_churn,
    image_motion,
    reprojection,
    temporal_equivalent_spp,
    visible_from,
)
from jaxss.trace import status_names

# The modules whose code decides a motion row, beside the run code (`jaxss.io.provenance.run_digest`).
MOTION_SOURCES = (
    "study/_motion.py",
    "study/_temporal.py",
    "study/_paths.py",
    "study/_equal.py",
    "study/_retime.py",
    "study/_rows.py",
    "study/_roles.py",
)


def motion_digest() -> str:
    """16 hex digits over the run code and the motion study's own modules."""
    h = hashlib.sha256(provenance.run_digest().encode())
    h.update(provenance.source_digest(MOTION_SOURCES).encode())
    return h.hexdigest()[:16]


def motion_hash(run: dict, frames: int, path) -> str:
    """A motion row's key: its run, its frame count, its camera path, the scene's content and the code's digest."""
    from jaxss.scene import scene_digest

    key = {
        "run": run,
        "frames": frames,
        "path": repr(path),
        "code": motion_digest(),
        "scene": scene_digest(run["scene"]),
    }
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def motion_config(config_path) -> tuple[dict, object]:
    """A study config with a ``[motion]`` table: (the config, its `Motion`).

    Args:
        config_path: the TOML file.

    Raises:
        ConfigError, MotionConfigError: an invalid config (the message names the file and the key).
    """
    cfg = load_config(config_path)
    if "motion" not in cfg:
        raise MotionConfigError(f"{config_path}: motion: missing (a motion study needs a [motion] table)")
    scenes = list(cfg["study"]["scenes"]) + list(cfg.get("smoke", {}).get("scenes", []))
    return cfg, parse_motion(cfg["motion"], config_path, scenes)


def _frame_record(res) -> dict:
    lanes = res.extra.get("lanes") or {}
    return {
        "seconds": float(res.run_seconds),
        "binning": float((res.stage_seconds or {}).get("binning", float("nan"))),
        "rays_per_pixel": float(res.rays_per_pixel),
        "all_rays_per_pixel": res.rays["total"] / res.image.shape[0] / res.image.shape[1],
        "lanes": {k: int(v) for k, v in lanes.items() if isinstance(v, (int, np.integer))},
        "status": int(res.status),
        "dropped": int(res.extra.get("dropped_branches") or 0),
    }


def _render_scene(scene, runs, cams, fixed, progress):
    """Every frame of one scene's path: references, surfaces and each run's images, flags and frame records."""
    w, h, n = fixed["width"], fixed["height"], len(cams)
    prep0 = prepare(get_scene(scene), w, h)
    refs = np.zeros((2, n, h, w, 3), np.float32)
    ref_status = 0
    surfaces, visible, images, flags, records = [], [], {}, {}, {}
    for k in range(len(runs)):
        images[k] = np.zeros((n, h, w, 3), np.float32)
        records[k] = []
    for t, cam in enumerate(cams):
        prep = bin_camera(prep0._replace(scene=replace(prep0.scene, camera=cam)))
        if prep.tile_stats.n_dropped:
            raise RuntimeError(f"{scene} frame {t}: {prep.tile_stats.n_dropped} triangles cannot be binned")
        for i, seed in enumerate((REFERENCE_SEED, REFERENCE_SEED + 1)):
            ref = reference(prep, spp=fixed["ref_spp"], seed=seed)
            refs[i, t] = ref.image
            ref_status |= int(ref.status or 0)
        surfaces.append(centre_surface(prep))
        # whether each surface was seen from the previous camera (disocclusions): of the reprojection
        visible.append(visible_from(prep, cams[t - 1], surfaces[-1]) if t else None)
        order = [(t + j) % len(runs) for j in range(len(runs))]  # no setting is always first
        for k in order:
            run = runs[k]
            res = render_method(prep, run["method"], repeats=fixed["repeats"], **run_params(run))
            checkpoint("run")
            for name, a in (("image", res.image), ("linear image", res.linear)):
                if not np.all(np.isfinite(a)):
                    raise metrics.NonFiniteError(f"{scene} frame {t}, {label(run)}: its {name} holds NaN or Inf")
            images[k][t] = res.image
            if res.flags is not None:
                flags.setdefault(k, np.zeros((n, h, w, 4), bool))[t] = res.flags
            records[k].append(_frame_record(res))
        progress.step(1, f"{scene} frame {t + 1}/{n}")
    return refs, ref_status, surfaces, visible, images, flags, records


def _quartiles(values) -> list[float]:
    return [float(v) for v in np.percentile(np.asarray(values, float), [25, 50, 75])]


def _scene_rows(scene, runs, cams, fixed, motion_frames, path, progress):
    refs, ref_status, surfaces, visible, images, flags, records = _render_scene(scene, runs, cams, fixed, progress)
    n, h, w = refs.shape[1:4]
    motions, valids = np.zeros((n, h, w, 2)), np.zeros((n, h, w), bool)
    for t in range(1, n):
        motions[t], valids[t] = reprojection(surfaces[t - 1], surfaces[t], visible[t])
    moved = [image_motion(motions[t], valids[t] & (surfaces[t].obj >= 0)) for t in range(1, n)]
    floor = metrics.temporal_error(refs[1], refs[0])
    floor_mc = metrics.temporal_error(refs[1], refs[0], motions, valids)
    scene_info = {
        "scene": scene,
        "frames": n,
        "path": {k: v for k, v in vars(path).items() if v is not None},
        "image_motion_px": float(np.nanmedian(moved)),
        "valid_share": float(valids[1:].mean()),
        "floor_te": floor["te"],
        "floor_te_mc": floor_mc["te"],
        "floor_ssim_error_mean": float(np.mean([1 - metrics.ssim(refs[1, t], refs[0, t]) for t in range(n)])),
        "reference_status": status_names(ref_status),
        "profile_row": _profile_row(surfaces[0].obj),
    }
    rows = []
    for k, run in enumerate(runs):
        te = metrics.temporal_error(images[k], refs[0])
        te_mc = metrics.temporal_error(images[k], refs[0], motions, valids)
        err = [1.0 - metrics.ssim(images[k][t], refs[0, t]) for t in range(n)]
        rec = records[k]
        status = 0
        for r in rec:
            status |= r["status"]
        lanes = {}
        for r in rec:
            for name, v in r["lanes"].items():
                lanes[name] = lanes.get(name, 0) + v / len(rec)
        row = {
            "hash": motion_hash(run, motion_frames, path),
            "run": run,
            "label": label(run),
            "frames": n,
            "te": te["te"],
            "te_mc": te_mc["te"],
            "te_mc_pixels": te_mc["pixels"],
            "te_mc_left_out": te_mc["left_out"],
            "ssim_error_mean": float(np.mean(err)),
            "ssim_error_max": float(np.max(err)),
            "rays_per_pixel": float(np.mean([r["rays_per_pixel"] for r in rec])),
            "all_rays_per_pixel": float(np.mean([r["all_rays_per_pixel"] for r in rec])),
            "lanes_per_frame": lanes,
            "frame_seconds_quartiles": _quartiles([r["seconds"] for r in rec]),
            "binning_seconds_median": float(np.nanmedian([r["binning"] for r in rec])),
            "frame_seconds_all": [r["seconds"] for r in rec],
            "status": status_names(status),
            "dropped_branches": int(sum(r["dropped"] for r in rec)),
        }
        if k in flags:
            row["flag_churn"] = flag_churn(flags[k])
            row["flag_churn_mc"] = flag_churn(flags[k], motions, valids)
            row["flagged_fraction_mean"] = float(flags[k].mean())
        rows.append(row)
    _annotate(rows, scene_info)
    row = scene_info["profile_row"]
    profiles = {"reference": refs[0][:, row]} | {r["hash"]: images[k][:, row] for k, r in enumerate(rows)}
    profiles = {k: np.round(np.clip(v, 0, 1) * 255).astype(np.uint8) for k, v in profiles.items()}
    return rows, scene_info, profiles


def _profile_row(obj: np.ndarray) -> int:
    """The scanline of the first frame that crosses the most object boundaries (the fence's wires)."""
    return int(np.argmax((obj[:, 1:] != obj[:, :-1]).sum(axis=1)))


def _annotate(rows: list[dict], scene_info: dict) -> None:
    """Ratios to the 64-spp grid's TE and the grid-equivalent spp of every row of one scene."""
    grid = [r for r in rows if r["run"]["method"] == "grid"]
    top = next((r for r in grid if r["run"].get("spp") == GRID_TOP), None)
    for key in ("te", "te_mc"):
        curve = [(r["run"]["spp"], r[key]) for r in grid]
        for r in rows:
            r[f"{key}_ratio_grid{GRID_TOP}"] = r[key] / top[key] if top is not None and top[key] > 0 else None
            r[f"{key}_floor_ratio"] = r[key] / scene_info[f"floor_{key}"] if scene_info[f"floor_{key}"] > 0 else None
            spp, text = temporal_equivalent_spp(r[key], curve) if curve else (None, "-")
            r[f"{key}_equivalent_spp"], r[f"{key}_equivalent_text"] = spp, text


def _kept(s: str, want: set[str], old: list[dict], infos: dict, out: Path) -> list[dict] | None:
    """The current rows of scene `s` when they, its record and its profiles are all of this study's runs."""
    have = [r for r in old if r["run"]["scene"] == s and r.get("hash") in want]
    info = infos.get(s) or {}
    if {r["hash"] for r in have} != want or len(have) != len(want) or sorted(want) != info.get("hashes"):
        return None
    npz = out / "profiles" / f"{scene_stem(s)}.npz"
    try:
        with np.load(npz) as z:
            complete = want <= set(z.files) and "reference" in z.files
    except (OSError, ValueError):
        complete = False
    return have if complete else None


def motion_sweep(config_path, out_dir=None, smoke: bool = False, progress: bool = True) -> Path:
    """Run a motion study: rows per scene and setting in ``results.jsonl``, ``scenes.json`` and the report.

    A scene whose rows, record (``scenes.json``) and profiles (``profiles/``) are all of the current runs (same
    settings, path, frames, scene content and code) is kept, not rendered again; any other scene is rendered whole.
    Rows that are no current run's are moved to ``results.stale.jsonl`` (kept, never read) and said so on stderr.
    A scene's files are written profiles first, rows last, each whole or not at all, so a killed study keeps no row
    without its record.

    Args:
        config_path: a study config with a ``[motion]`` table.
        out_dir: the output folder (default ``out/studies/NAME`` or ``NAME-smoke``).
        smoke: the config's smoke mode (its ``[smoke]`` overrides and ``motion.smoke_frames``).
        progress: show the frames' progress on stderr.

    Returns:
        The path of the results file.

    Raises:
        ConfigError, MotionConfigError: an invalid config.
        jaxss.metrics.NonFiniteError: an image of a run holds NaN or Inf (nothing of that scene is written).
    """
    from jaxss.study._motion_report import write_motion_report

    cfg, motion = motion_config(config_path)
    runs = expand(cfg, smoke)
    n = motion.n_frames(smoke)
    fixed = {k: runs[0][k] for k in ("width", "height", "repeats", "ref_spp")}
    if fixed["repeats"] < 1:
        raise MotionConfigError(f"{config_path}: fixed.repeats: a motion study times every frame: at least 1")
    out = Path(out_dir or Path("out") / "studies" / (cfg["name"] + ("-smoke" if smoke else "")))
    results, info_path = out / "results.jsonl", out / "scenes.json"
    old, problems = read_rows(results) if results.exists() else ([], [])
    for p in problems:
        print(p, file=sys.stderr)
    try:
        infos = json.loads(info_path.read_text()) if info_path.exists() else {}
    except (OSError, ValueError) as exc:
        print(f"{info_path}: unreadable ({exc}); its scenes are rendered anew", file=sys.stderr)
        infos = {}
    scenes = list(dict.fromkeys(r["scene"] for r in runs))
    want = {s: {motion_hash(r, n, motion.paths[s]) for r in runs if r["scene"] == s} for s in scenes}
    current = set().union(*want.values())
    old, moved = move_stale(results, old, current) if results.exists() else (old, 0)
    if moved:
        print(f"{results}: moved {moved} row(s) of other code, scenes or settings to {STALE}", file=sys.stderr)
    by_scene = {}
    for s in scenes:
        kept = _kept(s, want[s], old, infos, out)
        if kept is not None:
            by_scene[s] = kept
        elif any(r["run"]["scene"] == s for r in old):
            print(f"{out}: {s}: its rows, record or profiles are incomplete; rendering it anew", file=sys.stderr)
    todo = [s for s in scenes if s not in by_scene]
    with Progress(f"motion {cfg['name']}", total=n * len(todo), unit="frame", enabled=progress) as bar:
        for s in todo:
            scene_runs = [r for r in runs if r["scene"] == s]
            cams = path_cameras(motion, s, get_scene(s).camera, n, str(config_path))
            rows, info, profiles = _scene_rows(s, scene_runs, cams, fixed, n, motion.paths[s], bar)
            record = {**provenance.record(), "motion_digest": motion_digest()}
            by_scene[s] = [{**r, **record} for r in rows]
            infos[s] = {**info, **record, "hashes": sorted(want[s])}
            atomic.write_npz(out / "profiles" / f"{scene_stem(s)}.npz", **profiles)
            atomic.write_text(info_path, atomic.dumps({k: infos[k] for k in scenes if k in infos}, indent=1) + "\n")
            done = [r for sc in scenes if sc in by_scene for r in by_scene[sc]]
            atomic.write_text(results, "".join(atomic.dumps(r) + "\n" for r in done))
    all_rows = [r for s in scenes for r in by_scene[s]]
    write_motion_report(out, all_rows, {s: infos[s] for s in scenes}, motion, cfg["name"])
    return results
