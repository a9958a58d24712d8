"""What a row's method is to a study: its role and cost parameter, from the registry (`jaxss.sampling.METHODS`).

Rows of a method that is not registered in this process (one a researcher registered in the process that swept
it) carry the role and cost their sweep recorded (``method_meta``), so a report from a fresh process still puts
them where they belong.
"""

from __future__ import annotations

from jaxss.sampling import METHODS

# The grid whose quality the headline ratios and the matches are taken at (its `cost` parameter's values).
TARGET_METHOD = "grid"


def method_of(run: dict):
    """The registered `jaxss.sampling.Method` of a run record, or None (rows of a method not registered here)."""
    return METHODS.get(run["method"])


def method_meta(method) -> dict:
    """What a row records of its method for reports in other processes: ``{"role", "cost"}``."""
    return {"role": method.role, "cost": method.cost}


def role(row: dict) -> str:
    """A row's method's role (`jaxss.sampling.ROLES`).

    Args:
        row: a result row.

    Returns:
        The registry's role of its method, else the one its row recorded (``method_meta``), else ``baseline``.
    """
    m = method_of(row["run"])
    if m is not None:
        return m.role
    return (row.get("method_meta") or {}).get("role", "baseline")


def cost_param(row: dict) -> str | None:
    """A row's method's cost parameter (`jaxss.sampling.Method.cost`), from the registry or the row's record."""
    m = method_of(row["run"])
    if m is not None:
        return m.cost
    return (row.get("method_meta") or {}).get("cost")


def cost_value(row: dict):
    """The value of a row's cost parameter (None: its method has none, or the run does not set it)."""
    c = cost_param(row)
    return row["run"].get(c) if c is not None else None


def of_role(rows: list[dict], *roles: str) -> list[dict]:
    """The rows whose method has one of `roles`."""
    return [r for r in rows if role(r) in roles]


def methods_in(rows: list[dict], *roles: str) -> list[str]:
    """The names of the methods of `roles` that `rows` hold: registered ones in registry order, then the others."""
    names = list(dict.fromkeys(r["run"]["method"] for r in of_role(rows, *roles)))
    known = [n for n in METHODS if n in names]
    return known + [n for n in names if n not in known]


def target_rows(rows: list[dict], value) -> list[dict]:
    """The rows of the target grid (`TARGET_METHOD`) at cost `value` (its spp)."""
    return [r for r in rows if r["run"]["method"] == TARGET_METHOD and cost_value(r) == value]
