"""Reading sweep rows for reports: validation, labels, status names, the Pareto front and the matches."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxss.io import InputError
from jaxss.sampling import METHODS, methods_of
from jaxss.study._equal import MATCH_RATIO, cheapest_match
from jaxss.study._jsonl import read_rows, row_status_names
from jaxss.study._roles import method_of, of_role, target_rows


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


def scene_stem(scene: str) -> str:
    """A scene's name for file names: a built-in's name, or a scene file's stem (``scenes/a.toml`` -> ``a``)."""
    return Path(scene).stem if str(scene).endswith(".toml") else str(scene)


def _other_params(run: dict) -> str:
    from jaxss.sampling import RUN_KEYS

    parts = [f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}" for k, v in sorted(run.items()) if k not in RUN_KEYS]
    return f" [{', '.join(parts)}]" if parts else ""


def setting_extras(run: dict) -> str:
    """The run's method parameters off their defaults that its label does not name (`Method.extras`), as
    `` [jitter, normal_angle_deg 20]``; ``""`` when every other parameter has its default."""
    m = method_of(run)
    return m.extras(run) if m is not None else _other_params(run)


def series_name(run: dict) -> str:
    """The name of the curve a run belongs to (`Method.series`): ``grid (uniform)``, ``SAS both``, ..."""
    m = method_of(run)
    return m.series(run) if m is not None else run["method"] + _other_params(run)


def label(run: dict) -> str:
    """A short name of a run's setting (`Method.label`): ``grid 16 spp``, ``SAS both tau=0.1``, ``SAS geometry``.

    Args:
        run: a row's ``run`` record: ``method`` and its parameters.

    Returns:
        The name; a method not registered here is named with every parameter of the record.
    """
    m = method_of(run)
    return m.label(run) if m is not None else run["method"] + _other_params(run)


def series_key(run: dict) -> tuple:
    """A sort key of settings and series: the method's place in the registry, then its `Method.order`."""
    from jaxss.sampling import METHODS as methods

    names = list(methods)
    m = method_of(run)
    if m is None:
        return (len(names), run["method"], ())
    return (names.index(m.name), m.name, m.order(run))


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
    """Per series of the methods under study (role ``adaptive``), the fastest run whose error matches the
    16-spp grid's (or None).

    A run matches when its 1 - SSIM is at most `ratio` times the grid's (`match_threshold`): a relative rule,
    as tight at SSIM 0.9999 as at 0.99. Rows whose status has a bit set are left out.

    Args:
        rows: result rows of one scene and resolution.
        ratio: how many times the 16-spp grid's 1 - SSIM a match may have.

    Returns:
        {'grid16': row or None, 'variants': {series: row or None}, 'best': row or None}: the (first) 16-spp
        grid row; per series of an adaptive method (`series_name`: an SAS variant with its measure and its
        other parameters off their defaults), in `series_key` order, its fastest matching row (least
        ``run_seconds``); and the fastest of those. Without a 16-spp grid row, 'variants' is empty and 'best'
        None.
    """
    rows = [r for r in rows if not row_status_names(r)]  # a run with a status bit set matches nothing
    g16 = target_rows(rows, 16)
    grid16 = g16[0] if g16 else None
    out = {"grid16": grid16, "variants": {}, "best": None}
    if grid16 is None:
        return out
    under = of_role(rows, "adaptive")
    first: dict[str, dict] = {}
    for r in under:
        first.setdefault(series_name(r["run"]), r["run"])
    for name in sorted(first, key=lambda n: (series_key(first[n]), n)):
        pick = [r for r in under if series_name(r["run"]) == name]
        out["variants"][name] = cheapest_match(pick, grid16["ssim"], ratio)
    found = [r for r in out["variants"].values() if r is not None]
    out["best"] = min(found, key=lambda r: r["run_seconds"]) if found else None
    return out


def find_setting(rows: list[dict], method: str, params: dict) -> dict | None:
    """The first row among `rows` of `method` at the setting `params` (every other parameter at its default).

    Rows and `params` are compared by the parameters as they decide the image (`Method.canonical_params`: for
    SAS a threshold of None is the measure's default), seeds aside.

    Args:
        rows: result rows of one scene and size.
        method: a registered method's name.
        params: the setting's parameters off their defaults.

    Returns:
        The row, or None.
    """
    m = METHODS.get(method)
    if m is None:
        return None
    want = m.canonical_params({"method": method, **params})
    for r in rows:
        if r["run"]["method"] == method and m.canonical_params(r["run"]) == want:
            return r
    return None


def default_setting(rows: list[dict], **params) -> dict | None:
    """The row of the first method under study (role ``adaptive``: SAS) at its default setting, or at a setting.

    Args:
        rows: result rows of one scene and size.
        **params: the setting's parameters off their defaults (say ``variant="footprint", levels=2``).

    Returns:
        The first such row (`find_setting`), or None.
    """
    under = methods_of("adaptive")
    return find_setting(rows, under[0].name, params) if under else None


def default_rows(rows: list[dict]) -> list[tuple[str, dict | None]]:
    """(label, row) of each method's highlighted settings (`jaxss.sampling.Method.highlights`).

    Args:
        rows: result rows of one scene and size.

    Returns:
        The first highlight of the first method under study (SAS: the paper's default setting; its row None
        when absent), then where rows hold them the other highlights of the methods under study, then those of
        the other methods (the filtered-texture grid at 1 spp).
    """
    under = methods_of("adaptive")
    ordered = list(under) + [m for m in METHODS.values() if m.role != "adaptive"]
    out = []
    for m in ordered:
        for i, (text, params) in enumerate(m.highlights):
            r = find_setting(rows, m.name, params)
            if r is not None or (m is ordered[0] and i == 0 and under):
                out.append((text, r))
    return out
