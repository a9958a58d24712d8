"""A scene's uniform curves measured directly (outside a study), cached on disk, for single renders' records.

`jaxss render` gives every record its equivalent spp and its cost against the cheapest uniform sampler of the
same quality. That needs the scene's uniform curves at its size: `measured_curves` renders the grid and the
jittered sampler at `CURVE_SPP`, scores them against the reference and caches the rows beside the references,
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
from jaxss.sampling import Reference, cache_dir, render_method, scene_key
from jaxss.study._equal import UNIFORM, Curve, uniform_curve

CURVE_SPP = (1, 4, 9, 16, 25, 36, 64)
# The code a cached curve depends on: what makes and scores its images, what times them, and this module.
CURVE_SOURCES = provenance.RUN_SOURCES + ("study/_timing.py", "study/_curves.py")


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
        same = data.get("code") == code and data.get("spp") == list(CURVE_SPP)
        if same and data.get("host") == where["host"] and data.get("device") == where["device"]:
            return list(data["rows"])
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, AttributeError):
        print(f"jaxss: warning: {path}: unreadable cached curve; measuring it anew", file=sys.stderr)
    return None


def measured_curves(prep: Prepared, ref: Reference, ref_spp: int, repeats: int = 1, progress=True) -> dict:
    """The grid's and the jittered sampler's curves at `CURVE_SPP` for `prep`, scored against `ref`.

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
        settings = [(m, spp) for m in UNIFORM for spp in CURVE_SPP]
        with Progress(f"uniform curves {where_}", total=len(settings), unit="setting", enabled=progress) as bar:
            for method, spp in settings:
                res = render_method(prep, method, repeats=repeats, spp=spp)
                sc = metrics.score(res.image, ref.image, ref.obj)
                run = {"method": method, "spp": spp, "width": prep.width, "height": prep.height}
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
                bar.step(note=f"{method} {spp} spp")
        rec = {"code": code, "spp": list(CURVE_SPP), "rows": rows, **provenance.record(), "host": where["host"]}
        atomic.write_json(path, rec)
    flagged = [r for r in rows if r.get("status")]
    for r in flagged:  # a curve point whose rays were not all answered exactly is left out, and said so
        print(
            f"jaxss: warning: uniform curve {r['run']['method']} {r['run']['spp']} spp: status "
            f"{', '.join(r['status'])}; left out of the curve",
            file=sys.stderr,
        )
    clean = [r for r in rows if not r.get("status")]
    curves: list[Curve] = [uniform_curve(clean, m) for m in UNIFORM]
    return {"curves": curves, "rows": rows, "cache": str(path), "cached": cached, "commit": commit}
