"""Where two-level SAS still differs from the 64-spp grid, by the kind of quadrant it comes from (no new rays).

A two-level `SampleCache` holds, for every quadrant, its four level-1 records (colour, ObjectID, shadow bits) and
the means of its sixteen level-2 rays: the 64-spp grid's rays. So for one setting, every part of the image falls
in one class, and the setting's error against the grid splits over the classes. Quadrants not flagged at level 1
show the centre colour:

  - ``geometry``: a level-1 ray of the quadrant hit another object than the centre ray (geometry the tests did not
    see: a test that compares samples cannot flag what the centre missed);
  - ``shadow``: the objects agree, a level-1 ray's shadow bits differ from the centre's (a shadow edge unseen);
  - ``agree``: the level-1 records agree (colour under the threshold, or what only the level-2 rays see).

Flagged quadrants show their sub-cells: the level-2 mean where a sub-cell is flagged (the grid's rays: no error)
and its level-1 ray where not, so their error is the ``refined`` class: the sub-cells level 2 left.

With the level-2 rays' records (`SampleCache.level2_records`: they are traced again), ``agree`` splits further by
what its level-2 rays hit (``geometry, level 2 only``, ``shadow, level 2 only``: what no level-1 ray saw, the
case of object-space coverage tests), and ``refined`` by what each unrefined sub-cell's four level-2 rays hit
against its level-1 ray (``refined: geometry``, ``refined: shadow``, ``refined: agree``).

Each class's share bounds what a test aimed at it can gain: with the class given the grid's colours (what a test
that flags it, at both levels, would give), the image's error is the ``fixed`` figure.
"""

from __future__ import annotations

import numpy as np

from jaxss.metrics import ssim
from jaxss.render import display

ERROR_CLASSES = ("geometry", "shadow", "agree", "refined")
ERROR_CLASSES_LEVEL2 = (
    "geometry",
    "geometry, level 2 only",
    "shadow",
    "shadow, level 2 only",
    "agree",
    "refined: geometry",
    "refined: shadow",
    "refined: agree",
)


def quadrant_classes(view: dict, centre_obj, centre_shadow) -> np.ndarray:
    """The level-1 class of every quadrant (indices into `ERROR_CLASSES`).

    Args:
        view: `SampleCache.quadrants` of the setting (its ``flags``, ``obj`` and ``shadow_mask``).
        centre_obj, centre_shadow: [H, W] the centre rays' ObjectID and shadow bits (pass 1).

    Returns:
        int8 [H, W, 4].
    """
    c_obj = np.asarray(centre_obj)[:, :, None, None]
    c_shadow = np.asarray(centre_shadow)[:, :, None, None]
    geometry = (view["obj"] != c_obj).any(-1)
    shadowed = (view["shadow_mask"] != c_shadow).any(-1)
    cls = np.where(geometry, 0, np.where(shadowed, 1, 2))
    return np.where(view["flags"], 3, cls).astype(np.int8)


def _disp(x):
    return np.asarray(display(np.asarray(x, np.float32)))


def error_classes(cache, setting, records: dict | None = None) -> dict:
    """Split `setting`'s error against the cache's 64-spp grid by class (see the module docstring).

    Errors are in display values. Per class: its parts (quadrants, or unrefined sub-cells for the ``refined``
    classes) and their fraction of the image's area, its share of the area-weighted error (mean over RGB of
    |display(SAS colour) - display(grid colour)| per quadrant, or per sub-cell against its four level-2 rays), and
    the image's 1 - SSIM and mean absolute error against the grid with that class given the grid's colours
    (``fixed``).

    Args:
        cache: a two-level `jaxss.sampling.sas.SampleCache`.
        setting: an SAS setting (two levels) whose samples are the cache's.
        records: optional `SampleCache.level2_records()`: split the classes by what the level-2 rays hit.

    Returns:
        A JSON-ready dict: ``one_minus_ssim`` and ``mean_abs_error`` of the setting against the grid, ``quadrants``,
        ``classes`` {name: {parts, area, error_share, fixed: {one_minus_ssim, mean_abs_error}}} (names:
        `ERROR_CLASSES`, or with `records` `ERROR_CLASSES_LEVEL2`).

    Raises:
        ValueError: a one-level cache.
    """
    v = cache.quadrants(setting)
    cls = quadrant_classes(v, cache.p1.obj, cache.p1.shadow_mask)
    flags, sub = v["flags"], v["subflags"]
    centre = np.asarray(cache.p1.linear)[:, :, None, :]
    l1, l2 = v["level1"], v["level2"]  # [H, W, 4, 4, 3]
    grid_img = _disp(v["grid"].mean(axis=2))
    # area-weighted errors: an unflagged quadrant (1/4 pixel) against its 16 level-2 rays; an unrefined sub-cell of
    # a flagged quadrant (1/16 pixel) against its four
    e_quad = np.abs(_disp(v["sas"]) - _disp(v["grid"])).mean(-1) / 4
    e_sub = np.abs(_disp(l1) - _disp(l2)).mean(-1) / 16
    unrefined = flags[..., None] & ~sub  # [H, W, 4, 4]
    total = float(e_quad[~flags].sum() + e_sub[unrefined].sum())

    def against_grid(quad_fix, sub_fix):
        """The image with the quadrants in quad_fix [H, W, 4] and sub-cells in sub_fix [H, W, 4, 4] at the grid's
        colours (the rest as the blend gives them)."""
        cells = np.where((sub | sub_fix)[..., None], l2, l1).mean(axis=3)
        q = np.where(flags[..., None], cells, centre)
        q = np.where(quad_fix[..., None], v["grid"], q)
        img = _disp(q.mean(axis=2))
        return {"one_minus_ssim": 1.0 - ssim(img, grid_img), "mean_abs_error": float(np.abs(img - grid_img).mean())}

    none_q, none_s = np.zeros(flags.shape, bool), np.zeros(sub.shape, bool)
    parts = {}  # name: (quadrants to fix, sub-cells to fix)
    if records is None:
        for k, name in enumerate(ERROR_CLASSES[:3]):
            parts[name] = (cls == k, none_s)
        parts["refined"] = (none_q, unrefined)
    else:
        c_obj = np.asarray(cache.p1.obj)[:, :, None, None, None]
        c_sh = np.asarray(cache.p1.shadow_mask)[:, :, None, None, None]
        geo2 = (records["obj"] != c_obj).any(axis=(-1, -2))  # a level-2 ray of the quadrant off the centre's object
        sh2 = (records["shadow_mask"] != c_sh).any(axis=(-1, -2))
        agree = cls == 2
        parts["geometry"] = (cls == 0, none_s)
        parts["geometry, level 2 only"] = (agree & geo2, none_s)
        parts["shadow"] = (cls == 1, none_s)
        parts["shadow, level 2 only"] = (agree & ~geo2 & sh2, none_s)
        parts["agree"] = (agree & ~geo2 & ~sh2, none_s)
        s_geo = (records["obj"] != v["obj"][..., None]).any(-1)  # a sub-cell's level-2 rays against its level-1 ray
        s_sh = (records["shadow_mask"] != v["shadow_mask"][..., None]).any(-1)
        parts["refined: geometry"] = (none_q, unrefined & s_geo)
        parts["refined: shadow"] = (none_q, unrefined & ~s_geo & s_sh)
        parts["refined: agree"] = (none_q, unrefined & ~s_geo & ~s_sh)
    out = {**against_grid(none_q, none_s), "quadrants": int(flags.size), "classes": {}}
    for name, (qf, sf) in parts.items():
        err = float(e_quad[qf].sum() + e_sub[sf].sum())
        out["classes"][name] = {
            "parts": int(qf.sum() + sf.sum()),
            "area": float(qf.sum() / flags.size + sf.sum() / sub.size),
            "error_share": err / total if total > 0 else 0.0,
            "fixed": against_grid(qf, sf),
        }
    return out
