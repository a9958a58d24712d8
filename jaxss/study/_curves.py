"""A scene's uniform curves measured directly (outside a study), cached on disk, for single renders' records.

`jaxss render` gives every record its equivalent spp and its cost against the cheapest uniform sampler of the
same quality. That needs the scene's uniform curves at its size: `measured_curves` renders each uniform method
(role ``uniform``: the grid and the jittered sampler) at the values of its curve (`jaxss.sampling.Method.curve`,
`curve_settings`), scores them against the reference and caches the rows beside the references,
keyed by the scene and the reference (whose key holds the image-making sources' digest) and by the digest of
those sources with the metrics (a cache made by other code is measured anew; the record says whether it was read).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from jaxss import metrics
from jaxss.io import Progress, atomic, provenance
from jaxss.render import Prepared
from jaxss.sampling import Reference, cache_dir, methods_of, render_method, scene_key
from jaxss.study._equal import Curve, uniform_curve
from jaxss.study._rows import label


def curve_settings() -> list[tuple[str, str, object]]:
    """(method, cost parameter, value) of every setting a scene's uniform curves are measured at: each uniform
    method of the registry at each value of its `jaxss.sampling.Method.curve`."""
    return [(m.name, m.cost, v) for m in methods_of("uniform") for v in m.curve]


def curve_text() -> str:
    """The settings of `curve_settings` in words: ``grid at 1, 4, ..., 64 spp; jittered at ...``."""
    by: dict[tuple, list] = {}
    for m, cost, v in curve_settings():
        by.setdefault((m, cost), []).append(v)
    return "; ".join(f"{m} at {', '.join(map(str, vs))} {cost}" for (m, cost), vs in by.items())


# The code a cached curve depends on: what makes and scores its images, what times them, and this module.
CURVE_SOURCES = provenance.RUN_SOURCES + ("study/_timing.py", "study/_curves.py")


def _settings_record() -> list:
    """The curve settings as the cache records them; a uniform method registered from outside jaxss adds the
    digest of its module (`jaxss.sampling.Method.source_digest`), so a cached curve of older code is not read."""
    from jaxss.sampling import METHODS

    out = []
    for m, cost, v in curve_settings():
        digest = METHODS[m].source_digest() if m in METHODS else ""
        out.append([m, cost, v, digest] if digest else [m, cost, v])
    return out


def cached_curve_rows(path, code: str, where: dict) -> list[dict] | None:
    """The rows of a cached curve file if they may be reused here, else None (an unreadable file is reported).

    Args:
        path: the cache file.
        code: the digest of `CURVE_SOURCES` now.
        where: `jaxss.io.provenance.where()` now: its times were measured on one host and device, and are never
            reused on another.
    """
    path = Path(path)
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
        same = data.get("code") == code and data.get("settings") == _settings_record()
        if same and data.get("host") == where["host"] and data.get("device") == where["device"]:
            return list(data["rows"])
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, AttributeError):
        print(f"jaxss: warning: {path}: unreadable cached curve; measuring it anew", file=sys.stderr)
    return None


def measured_curves(prep: Prepared, ref: Reference, ref_spp: int, repeats: int = 1, progress=True) -> dict:
    """The uniform methods' curves at `curve_settings` for `prep`, scored against `ref`.

    Args:
        prep: the prepared scene.
        ref: its reference (`jaxss.sampling.reference`).
        ref_spp: the reference's samples per pixel (part of the cache key).
        repeats: timed frames per setting after its warm-up.
        progress: show the measuring on stderr (`jaxss.io.Progress`).

    Returns:
        ``{"curves": [Curve], "rows": [row], "cache": path, "cached": bool, "commit": str}`` (the commit of
        the process that asks).
    """
    code = provenance.source_digest(CURVE_SOURCES)
    commit = provenance.commit()
    where = provenance.where()
    path = cache_dir() / "curves" / f"curve-{prep.scene.name}-{scene_key(prep)}-ref{ref_spp}.json"
    rows = cached_curve_rows(path, code, where)
    cached = rows is not None
    if rows is None:
        rows = []
        where_ = f"{prep.scene.name} {prep.width}x{prep.height}"
        settings = curve_settings()
        with Progress(f"uniform curves {where_}", total=len(settings), unit="setting", enabled=progress) as bar:
            for method, cost, value in settings:
                res = render_method(prep, method, repeats=repeats, **{cost: value})
                sc = metrics.score(res.image, ref.image, ref.obj)
                run = {"method": method, cost: value, "width": prep.width, "height": prep.height}
                rows.append(
                    {
                        "run": run,
                        "ssim": sc["ssim"],
                        "run_seconds": res.run_seconds,
                        "rays_per_pixel": res.rays_per_pixel,
                        "rays": res.rays,
                        "status": res.status_names,
                    }
                )
                bar.step(note=f"{method} {value} {cost}")
        rec = {"code": code, "settings": _settings_record(), "rows": rows, **provenance.record()}
        rec["host"] = where["host"]
        atomic.write_json(path, rec)
    flagged = [r for r in rows if r.get("status")]
    for r in flagged:  # a curve point whose rays were not all answered exactly is left out, and said so
        print(
            f"jaxss: warning: uniform curve {label(r['run'])}: status {', '.join(r['status'])}; left out of the curve",
            file=sys.stderr,
        )
    clean = [r for r in rows if not r.get("status")]
    curves: list[Curve] = [uniform_curve(clean, m.name) for m in methods_of("uniform")]
    return {"curves": curves, "rows": rows, "cache": str(path), "cached": cached, "commit": commit}
