"""The headline settings timed again after they were chosen: interleaved, in one process, with their spread.

A sweep times each setting alone, a few frames each, minutes apart; choosing the cheapest of many such noisy
times biases it low. So once a sweep has its rows, `retime` takes per scene the settings the headline ratios
compare (the cheapest SAS and uniform settings at each target grid's quality, `jaxss.study.headline`) and times
them again, interleaved (A B A B ...), into ``timings.json``; the report's headline ratios use those times.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from jaxss.io import atomic, checkpoint, provenance
from jaxss.render import prepare
from jaxss.sampling import get_method, method_frames
from jaxss.scene import get_scene
from jaxss.study._equal import MATCH_RATIO, TARGET_SPP, headline
from jaxss.study._rows import label
from jaxss.study._timing import interleaved

TIMINGS = "timings.json"


def run_params(run: dict) -> dict:
    """The method parameters of a run record (those set), as the registry takes them.

    Args:
        run: a row's ``run`` record.

    Returns:
        {parameter: value} for `jaxss.sampling.render_method` and `method_frames`.
    """
    return get_method(run["method"]).run_params(run)


TIMING_SOURCES = ("study/_timing.py", "study/_retime.py")  # the code that times a setting (rows' hashes hold the rest)


def _key() -> dict:
    """What an entry of ``timings.json`` is valid for beside its rows' hashes: the timing code, host and device."""
    w = provenance.where()
    return {"timing_code": provenance.source_digest(TIMING_SOURCES), "host": w["host"], "device": w["device"]}


def timings_current(entry: dict, chosen: list[dict]) -> bool:
    """Whether a ``timings.json`` entry may stand for `chosen` rows here: timed for exactly those rows (whose hashes
    cover the code, scene and settings that made them), by the same timing code, on this host and device.

    Args:
        entry: one scene's entry of ``timings.json``.
        chosen: the rows the headline ratios compare now (`chosen_rows`).
    """
    key = _key()
    return entry.get("hashes") == [r["hash"] for r in chosen] and all(entry.get(k) == v for k, v in key.items())


def read_timings_file(path: Path) -> dict:
    """The entries of a ``timings.json`` ({} when absent).

    A file that cannot be read is reported on stderr and kept aside as ``timings.json.corrupt`` (its scenes are
    retimed), never dropped without a word.

    Args:
        path: the ``timings.json``.
    """
    path = Path(path)
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text())
        if not isinstance(data, dict):
            raise ValueError("not a JSON object")
        return data
    except (json.JSONDecodeError, UnicodeDecodeError, ValueError) as exc:
        kept = path.with_name(path.name + ".corrupt")
        os.replace(path, kept)
        sys.stderr.write(f"jaxss: warning: {path}: unreadable ({exc}); moved to {kept}, every scene is retimed\n")
        return {}


def chosen_rows(rows: list[dict], ratio: float = MATCH_RATIO) -> list[dict]:
    """The distinct rows the headline ratios of one scene compare, in target order (the method under study, then
    the baseline).

    A target where no setting under study (or no baseline) matches has no ratio, so nothing of it is retimed.
    """
    out = []
    for spp in TARGET_SPP:
        h = headline(rows, ratio, spp)
        pair = (h["adaptive"], h["baseline"]) if h and h["adaptive"] is not None and h["baseline"] is not None else ()
        for r in pair:
            if r is not None and all(r["hash"] != c["hash"] for c in out):
                out.append(r)
    return out


def time_settings(prep, chosen: list[dict], frames: int, progress=True) -> dict:
    """Time the settings of `chosen` rows on `prep` interleaved, `frames` frames each, in this process.

    Args:
        prep: the rows' prepared scene.
        chosen: rows of one scene (`chosen_rows`).
        frames: frames per setting.
        progress: one line on stderr naming the settings.

    Returns:
        The ``timings.json`` entry: ``{"hashes", "device", "jax", "commit", "source_digest", "timed_on", "frames",
        "settings": {row hash: Timing record with its "label"}}``.
    """
    names = {}
    for r in chosen:
        name = label(r["run"])
        names[name if name not in names else f"{name} [{r['hash'][:8]}]"] = r
    if progress:
        where = f"{prep.scene.name} {prep.width}x{prep.height}"
        sys.stderr.write(f"retiming {where}, interleaved x{frames}: {', '.join(names)}\n")
    fns = {n: method_frames(prep, r["run"]["method"], **run_params(r["run"])) for n, r in names.items()}
    times = interleaved(fns, frames)
    return {
        "hashes": [r["hash"] for r in chosen],
        **provenance.record(),
        **_key(),
        "timed_on": provenance.where(),
        "frames": frames,
        "settings": {r["hash"]: {**times[n].record(), "label": n} for n, r in names.items()},
    }


def retime(
    rows: list[dict], out: Path, cache: dict, frames: int, ratio: float = MATCH_RATIO, progress=True, timer=None
) -> Path:
    """Time each scene's headline settings interleaved, `frames` frames each, into ``<out>/timings.json``.

    A scene's entry is kept when it was timed for the same chosen rows (by hash: code, scene and settings), by
    the same timing code, on this host and device (`timings_current`); a corrupt file is reported and retimed.

    Args:
        rows: every row of the sweep.
        out: the study folder.
        cache: the sweep's scene cache (a prepared scene of the same key is reused).
        frames: frames per setting.
        ratio: the matching rule's factor.
        progress: one line per scene on stderr.
        timer: ``timer(jobs) -> entries``, where each job is ``(scene key (scene, W, H, ref_spp), chosen rows)``
            and each entry is `time_settings`'s; it may time the jobs elsewhere (Ray workers). None: here, one
            scene after another.

    Returns:
        The path of ``timings.json``: ``{"<scene> <W>x<H>": entry}`` with the entries of `time_settings`.
    """
    path = Path(out) / TIMINGS
    data = read_timings_file(path)
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        run = r["run"]
        groups.setdefault((run["scene"], run["width"], run["height"], run["ref_spp"]), []).append(r)
    prov = provenance.record()
    jobs = []
    for key, rs in groups.items():
        chosen = chosen_rows(rs, ratio)
        name = f"{key[0]} {key[1]}x{key[2]}"
        if timings_current(data.get(name, {}), chosen):
            continue
        if not chosen:
            data[name] = {"hashes": [], **prov, **_key(), "frames": frames, "settings": {}}
            data[name]["note"] = "no target grid has both a matching setting under study and a matching baseline"
            atomic.write_json(path, data)
            continue
        jobs.append((key, chosen))

    def here(jobs):
        for (scene, w, h, ref_spp), chosen in jobs:
            if cache.get("key") != (scene, w, h, ref_spp):
                cache.clear()
                cache.update(key=(scene, w, h, ref_spp), prep=prepare(get_scene(scene), w, h))
            yield time_settings(cache["prep"], chosen, frames, progress)

    for (key, _), entry in zip(jobs, (timer or here)(jobs), strict=True):
        checkpoint("retime")
        data[f"{key[0]} {key[1]}x{key[2]}"] = entry
        atomic.write_json(path, data)
    return path
