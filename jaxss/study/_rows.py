"""Reading sweep rows for reports: validation, labels, status names, the Pareto front and the matches."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxss.io import InputError
from jaxss.sampling import METHODS
from jaxss.sampling.sas import COLOR_MEASURES
from jaxss.study._equal import MATCH_RATIO, cheapest_match
from jaxss.study._jsonl import read_rows, row_status_names

VARIANT_ORDER = ("geometry", "color", "both", "features")


class ReportError(InputError):
    """The results cannot be reported (missing file, no usable rows); the message names the file."""


def _rows(results: Path) -> tuple[list[dict], list[str]]:
    if results.is_dir():
        results = results / "results.jsonl"
    if not results.exists():
        raise ReportError(f"{results}: no such results file")
    rows, problems = read_rows(results)
    good = []
    for r in rows:
        run = r.get("run")
        if not (
            isinstance(run, dict)
            and all(k in run for k in ("scene", "method", "width", "height"))
            and all(isinstance(r.get(k), (int, float)) for k in ("ssim", "run_seconds", "rays_per_pixel"))
        ):
            problems.append(f"{results}: row {r.get('hash')} lacks the run, SSIM, time or rays; skipped")
            continue
        if not (np.isfinite(r["run_seconds"]) and r["run_seconds"] > 0):
            problems.append(f"{results}: row {r.get('hash')} has no measured time (repeats = 0?); skipped")
            continue
        good.append(r)
    if not good:
        raise ReportError(f"{results}: no result rows to report")
    return good, problems


def row_status(row: dict) -> list[str]:
    """The status names of a row (see `row_status_names`): its run's, its reference's and its sample cache's."""
    return row_status_names(row)


def split_status(rows: list[dict]) -> tuple[list[dict], list[dict]]:
    """(rows whose status is clear, rows with a status bit set): the latter stay out of fronts, matches and ratios."""
    flagged = [r for r in rows if row_status_names(r)]
    return [r for r in rows if not row_status_names(r)], flagged


# Parameters the labels name anyway (or that do not change a setting's curve: seeds are crossed, not plotted).
_NAMED = ("spp", "variant", "tau", "measure", "seed")


def scene_stem(scene: str) -> str:
    """A scene's name for file names: a built-in's name, or a scene file's stem (``scenes/a.toml`` -> ``a``)."""
    return Path(scene).stem if str(scene).endswith(".toml") else str(scene)


def setting_extras(run: dict) -> str:
    """The run's other method parameters that differ from their defaults, as `` [jitter, normal_angle_deg 20]``.

    Args:
        run: a row's ``run`` record.

    Returns:
        ``""`` when every other parameter has its default (or the method is unknown).
    """
    method = METHODS.get(run["method"])
    if method is None:
        return ""
    parts = []
    for p in method.params:
        v = run.get(p.name)
        if p.name in _NAMED or v is None or v == p.default:
            continue
        if p.kind is bool:
            parts.append(p.name if v else f"no {p.name}")
        elif p.kind is tuple:
            parts.append(f"{p.name} {'+'.join(v)}")
        else:
            parts.append(f"{p.name} {v:g}" if isinstance(v, (int, float)) else f"{p.name} {v}")
    return f" [{', '.join(parts)}]" if parts else ""


def series_name(run: dict) -> str:
    """The name of the curve a run belongs to: its method, SAS variant and measure, and `setting_extras`."""
    if run["method"] == "sas":
        meas = run.get("measure") or "max_channel"
        return f"SAS {run['variant']}" + (f" ({meas})" if meas != "max_channel" else "") + setting_extras(run)
    return f"{run['method']} (uniform)"


def label(run: dict) -> str:
    """A short name of a run's setting: ``grid 16 spp``, ``SAS both tau=0.1``, ``SAS geometry``.

    Args:
        run: a row's ``run`` record: ``method``, and ``spp`` for uniform methods or ``variant`` (with ``tau``
            and ``measure`` where set) for SAS.

    Returns:
        The name; a SAS variant without the colour test (``tau`` None) has no threshold in it, and a colour
        measure other than ``max_channel`` is named in parentheses.
    """
    if run["method"] == "sas":
        if run.get("tau") is None:  # a variant without the colour test: the threshold plays no part
            return f"SAS {run['variant']}" + setting_extras(run)
        return (
            f"SAS {run['variant']} tau={run['tau']:g}"
            + (f" ({run['measure']})" if run.get("measure", "max_channel") != "max_channel" else "")
            + setting_extras(run)
        )
    return f"{run['method']} {run['spp']} spp" + setting_extras(run)


def pareto(points: list[tuple[float, float]]) -> list[int]:
    """Indices of the points (cost, quality) on the Pareto front: those that no other point beats.

    A point beats another when it is cheaper or as cheap, and better or as good, one of them strictly. Of
    points equal in both, only the one of lowest index is listed.

    Args:
        points: (cost, quality) pairs, e.g. (seconds per frame, SSIM).

    Returns:
        The indices of the front, sorted by cost (cheapest first).
    """
    idx = sorted(range(len(points)), key=lambda i: (points[i][0], -points[i][1]))
    front, best = [], -np.inf
    for i in idx:
        if points[i][1] > best:
            front.append(i)
            best = points[i][1]
    return front


def cheapest_matches(rows: list[dict], ratio: float = MATCH_RATIO) -> dict:
    """Per SAS variant, the fastest run whose error matches the 16-spp grid's (or None).

    A run matches when its 1 - SSIM is at most `ratio` times the grid's (`match_threshold`): a relative rule,
    as tight at SSIM 0.9999 as at 0.99. Rows whose status has a bit set are left out.

    Args:
        rows: result rows of one scene and resolution.
        ratio: how many times the 16-spp grid's 1 - SSIM a match may have.

    Returns:
        {'grid16': row or None, 'variants': {variant: row or None}, 'best': row or None}: the (first) 16-spp
        grid row; per SAS variant (with its `setting_extras`), in `VARIANT_ORDER`, its fastest matching row
        (least ``run_seconds``); and the fastest of those. Without a 16-spp grid row, 'variants' is empty and
        'best' None.
    """
    rows = [r for r in rows if not row_status_names(r)]  # a run with a status bit set matches nothing
    g16 = [r for r in rows if r["run"]["method"] == "grid" and r["run"].get("spp") == 16]
    grid16 = g16[0] if g16 else None
    out = {"grid16": grid16, "variants": {}, "best": None}
    if grid16 is None:
        return out
    sas = [r for r in rows if r["run"]["method"] == "sas"]
    # a variant with other parameters off their defaults (normal angle, jitter, tests) is a variant of its own
    for v in sorted({_variant_name(r["run"]) for r in sas}, key=_variant_key):
        out["variants"][v] = cheapest_match([r for r in sas if _variant_name(r["run"]) == v], grid16["ssim"], ratio)
    found = [r for r in out["variants"].values() if r is not None]
    out["best"] = min(found, key=lambda r: r["run_seconds"]) if found else None
    return out


def _variant_name(run: dict) -> str:
    return run["variant"] + setting_extras(run)


def _variant_key(v):
    base = v.split(" [")[0]
    return (VARIANT_ORDER.index(base) if base in VARIANT_ORDER else len(VARIANT_ORDER), v)


def default_setting(rows: list[dict], variant: str = "both", levels: int = 1) -> dict | None:
    """The SAS row among `rows` of a variant at its default setting: the default tau, all else default.

    Args:
        rows: result rows of one scene and size.
        variant: the SAS variant (``both``: the paper's default setting).
        levels: the adaptive levels (2: the only parameter off its default).

    Returns:
        The first such row, or None.
    """
    tau = COLOR_MEASURES["max_channel"].default_tau
    extras = "" if levels == 1 else f" [levels {levels}]"
    for r in rows:
        run = r["run"]
        if (
            run["method"] == "sas"
            and run["variant"] == variant
            and run.get("measure", "max_channel") == "max_channel"
            and run.get("tau") in (None, tau)  # None: the measure's default
            and setting_extras(run) == extras
        ):
            return r
    return None


# Beside the paper's default setting, the summary lists the settings beyond the paper where the rows hold them.
_BEYOND = (("footprint", 1), ("both", 2), ("footprint", 2))


def default_rows(rows: list[dict]) -> list[tuple[str, dict | None]]:
    """(label, row) of the paper's default setting (row None when absent) and of each default beyond it.

    Args:
        rows: result rows of one scene and size.

    Returns:
        The paper's default SAS setting, then where present the footprint variant and two levels at their
        defaults and the 1-spp filtered-texture grid.
    """
    out = [("SAS both (the paper)", default_setting(rows))]
    for variant, levels in _BEYOND:
        r = default_setting(rows, variant, levels)
        if r is not None:
            out.append((f"SAS {variant}" + (", 2 levels" if levels == 2 else ""), r))
    filtered = [r for r in rows if r["run"]["method"] == "filtered" and r["run"].get("spp") == 1]
    if filtered:
        out.append(("filtered textures, 1 spp", filtered[0]))
    return out
