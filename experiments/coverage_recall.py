"""Recall and precision of the coverage and thin-shadow tests at level 1, against dense points through the BVH.

Usage:  python experiments/coverage_recall.py [--size 512] [--crop 64] [--points 16]
                                              [--json experiments/results/coverage_recall.json]
                                              [--out experiments/results/coverage_recall.txt]

Per scene (`fence`, `shadows`, `bunny` at size x size): pass 1, the paper's tests (`both`) and the coverage bits
of every quadrant (`jaxss.sampling.sas.quadrant_coverage`, the camera-tile path). In a crop x crop window, each
quadrant is shot with points x points stratified rays through the BVH (`jaxss.trace.closest_hit`, a path
independent of the tiles). A quadrant is mixed when one of its points, clear of every edge (smallest barycentric
above 1e-5; the others are counted and excused), hits another object than its pixel-centre sample, or misses
where that hit. Printed per scene: the mixed quadrants, how many of them the coverage tests and the paper's
geometry test flag (recall), what share of each one's flags are mixed (precision), and the quadrants the
coverage tests flag that nothing else does. The window is the one holding the most quadrants the paper's
geometry test flags (a choice made without the coverage tests).

The thin-shadow tests the same way, in the window holding the most quadrants the paper's colour test flags: each
dense point and each pixel centre also sends a shadow ray to every shadow-casting light through the BVH
(`jaxss.trace.closest_hit`, not the light cells) from the point offset off its triangle as the renderer's shadow
rays start (the point from barycentrics, `offset_origin`). A ray that leaves the lit side of its triangle and first
hits it (the renderer's shadow rays skip it; the BVH query cannot) is answered again exactly, by float64
ray-triangle tests against every triangle of the scene (`exact_blocked`), and counted. A quadrant is shadow-mixed
when one of its points, clear of every edge, lies on the centre's object, faces the light as the centre does
(geometric normals), and is blocked where the centre is not, or the other way; only centres on lit materials count.
Printed: the shadow-mixed quadrants, how many the thin-shadow tests flag (recall; the misses are counted, not
excused: a surface curving away from its triangle's plane is a known miss) and their precision. Quality of the flags
only: nothing is timed.
"""

from __future__ import annotations

import argparse
import sys

import jax.numpy as jnp
import numpy as np

from jaxss.io import atomic, provenance
from jaxss.render import prepare
from jaxss.sampling.sas import TESTS, SASSetting, flag_quadrants, pass1, quadrant_coverage
from jaxss.scene import get_scene
from jaxss.trace import closest_hit, offset_magnitude, offset_origin, ray_directions

SCENES = ("fence", "shadows", "bunny")
CLEAR = 1e-5  # smallest barycentric of a dense point's hit for it to count (else excused: on an edge)


def window(flags: np.ndarray, crop: int) -> tuple[int, int]:
    """(y0, x0) of the crop x crop window holding the most flagged quadrants (flags [H, W, 4])."""
    per_px = flags.sum(-1).astype(np.int64)
    s = np.pad(per_px.cumsum(0).cumsum(1), ((1, 0), (1, 0)))
    h, w = per_px.shape
    c = min(crop, h, w)
    tot = s[c:, c:] - s[:-c, c:] - s[c:, :-c] + s[:-c, :-c]
    y0, x0 = np.unravel_index(np.argmax(tot), tot.shape)
    return int(y0), int(x0)


def dense_points(y0: int, x0: int, crop: int, m: int):
    """m x m stratified points per quadrant of the window, [crop * crop * 4 * m * m, 2] float32 (pixel, quadrant,
    row, column order), and the window's pixel coordinates (ys, xs) [crop, crop]."""
    u = (np.arange(m) + 0.5) / (2 * m)
    qx = np.array([0.0, 0.5, 0.0, 0.5])[:, None, None] + u[None, None, :]
    qy = np.array([0.0, 0.0, 0.5, 0.5])[:, None, None] + u[None, :, None]
    ys, xs = np.mgrid[y0 : y0 + crop, x0 : x0 + crop]
    px = xs[:, :, None, None, None] + np.broadcast_to(qx, (4, m, m))
    py = ys[:, :, None, None, None] + np.broadcast_to(qy, (4, m, m))
    xy = np.stack([px, py], -1).reshape(-1, 2).astype(np.float32)
    return xy, ys, xs


def dense_objects(prep, y0: int, x0: int, crop: int, m: int):
    """ObjectIDs [crop, crop, 4, m * m] of m x m stratified points per quadrant (BVH), and whether each is clear."""
    xy, _, _ = dense_points(y0, x0, crop, m)
    obj, clear = [], []
    step = 1 << 18
    geom = prep.dev.geom
    for s in range(0, len(xy), step):
        d = ray_directions(prep.frame, jnp.asarray(xy[s : s + step]))
        o = jnp.broadcast_to(prep.frame.origin, d.shape)
        hit = closest_hit(geom, o, d)
        b0 = 1.0 - hit.b1 - hit.b2
        margin = jnp.minimum(jnp.minimum(hit.b1, hit.b2), b0)
        obj.append(np.asarray(hit.obj))
        clear.append(np.asarray((hit.tri < 0) | (margin > CLEAR)))
    shape = (crop, crop, 4, m * m)
    return np.concatenate(obj).reshape(shape), np.concatenate(clear).reshape(shape)


def exact_blocked(tv: np.ndarray, o: np.ndarray, d: np.ndarray, t_max: np.ndarray, chunk: int = 128) -> np.ndarray:
    """[R] bool: ray o + t d [R, 3] meets some triangle of tv [T, 3, 3] at t in (0, t_max) [R], by the
    Moller-Trumbore test in float64 (edges and corners count; a triangle parallel to the ray or degenerate never)."""
    a, e1, e2 = tv[:, 0], tv[:, 1] - tv[:, 0], tv[:, 2] - tv[:, 0]  # [T, 3]
    out = np.zeros(len(o), bool)
    for s in range(0, len(o), chunk):
        oo, dd, tm = (np.asarray(x[s : s + chunk], np.float64) for x in (o, d, t_max))
        p = np.cross(dd[:, None, :], e2[None])  # [R, T, 3]
        det = np.sum(p * e1[None], -1)
        ok = det != 0
        inv = 1.0 / np.where(ok, det, 1.0)
        w = oo[:, None, :] - a[None]
        u = np.sum(w * p, -1) * inv
        q = np.cross(w, e1[None])
        v = np.sum(dd[:, None, :] * q, -1) * inv
        t = np.sum(e2[None] * q, -1) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < tm[:, None])
        out[s : s + chunk] = hit.any(-1)
    return out


def _visibility(prep, xy):
    """Per point xy [N, 2] (pixels): object, clear of every edge, per shadow-casting light whether the geometric
    normal faces it and whether a shadow ray is blocked ([N, L] each), through the BVH, whether its material is
    lit, and per light whether the ray's first hit was its own triangle and answered again in float64 ([N, L])."""
    geom = prep.dev.geom
    tv64 = np.asarray(geom.tri_verts, np.float64)
    d = ray_directions(prep.frame, jnp.asarray(xy))
    o = jnp.broadcast_to(prep.frame.origin, d.shape)
    hit = closest_hit(geom, o, d)
    tv = geom.tri_verts[jnp.maximum(hit.tri, 0)]
    n = jnp.cross(tv[:, 1] - tv[:, 0], tv[:, 2] - tv[:, 0])
    n = jnp.where(jnp.sum(n * d, -1, keepdims=True) > 0, -n, n)
    # the point from barycentrics, as the renderer's (`o + t d` errs by ulps of the camera distance, enough to put
    # a point behind a long, thin triangle's plane that the offset then does not clear)
    b0 = 1.0 - hit.b1 - hit.b2
    p = tv[:, 0] * b0[:, None] + tv[:, 1] * hit.b1[:, None] + tv[:, 2] * hit.b2[:, None]
    origin = offset_origin(p, n, offset_magnitude(tv))
    facing, blocked, self_hits = [], [], []
    for i, light in enumerate(prep.scene.lights):
        if prep.dev.beam_tiles[i] is None:
            continue
        if light.position is not None:
            to, t_max = jnp.asarray(light.position, jnp.float32) - origin, 1.0 - 1e-5
        else:
            to, t_max = jnp.broadcast_to(-jnp.asarray(light.direction, jnp.float32), origin.shape), jnp.inf
        tm = jnp.full(origin.shape[:1], t_max, jnp.float32)
        first = closest_hit(geom, origin, to, tm, hit.tri >= 0)
        faces = jnp.sum(n * to, -1) > 0
        own = np.asarray((first.tri >= 0) & (first.tri == hit.tri) & faces)
        b = np.array(first.tri >= 0)
        k = np.nonzero(own)[0]
        if len(k):
            b[k] = exact_blocked(tv64, np.asarray(origin)[k], np.asarray(to)[k], np.asarray(tm)[k])
        self_hits.append(np.asarray(own))
        facing.append(np.asarray(faces))
        blocked.append(b)
    clear = (hit.tri < 0) | (jnp.minimum(jnp.minimum(hit.b1, hit.b2), b0) > CLEAR)
    obj = np.asarray(hit.obj)
    mat = np.asarray(prep.dev.mat_kind[prep.dev.obj_material[jnp.maximum(hit.obj, 0)]])
    lit = (obj >= 0) & (mat != 0)
    return obj, np.asarray(clear), np.stack(facing, -1), np.stack(blocked, -1), lit, np.stack(self_hits, -1)


def shadow_mixed(prep, y0: int, x0: int, crop: int, m: int):
    """[crop, crop, 4] shadow-mixed quadrants (module docstring) of the window, the points excused, and the shadow
    rays whose first hit was their own triangle, answered again in float64."""
    xy, ys, xs = dense_points(y0, x0, crop, m)
    parts = [_visibility(prep, xy[s : s + (1 << 17)]) for s in range(0, len(xy), 1 << 17)]
    obj, clear, facing, blocked, _, stepped = (np.concatenate([p[k] for p in parts]) for k in range(6))
    centre = np.stack([xs + 0.5, ys + 0.5], -1).reshape(-1, 2).astype(np.float32)
    c_obj, _, c_face, c_block, c_lit, c_stepped = _visibility(prep, centre)
    shape = (crop, crop, 4, m * m)
    obj, clear = obj.reshape(shape), clear.reshape(shape)
    facing, blocked = facing.reshape(shape + (-1,)), blocked.reshape(shape + (-1,))
    cs = (crop, crop, 1, 1)
    c_obj, c_lit = c_obj.reshape(cs), c_lit.reshape(cs)
    c_face, c_block = c_face.reshape(cs + (-1,)), c_block.reshape(cs + (-1,))
    same = (obj == c_obj) & clear & c_lit
    differs = (facing & c_face & (blocked != c_block)).any(-1)
    return (same & differs).any(-1), int((~clear).sum()), int(stepped.sum() + c_stepped.sum())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--crop", type=int, default=64)
    ap.add_argument("--points", type=int, default=16, help="points per quadrant side")
    ap.add_argument("--scenes", nargs="*", default=list(SCENES))
    ap.add_argument("--json", default=None)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    lines = [
        f"# Coverage tests at level 1 against {args.points}x{args.points} BVH points per quadrant, "
        f"{args.crop}x{args.crop} windows of {args.size}x{args.size}",
        f"# {provenance.banner()}",
        "",
    ]
    rec = {"provenance": provenance.record(), "size": args.size, "crop": args.crop, "points": args.points}
    rec["scenes"] = {}
    cov_idx = [TESTS.index("coverage"), TESTS.index("silhouette")]
    sh_idx = [TESTS.index("shadow_beam"), TESTS.index("light_silhouette")]
    for name in args.scenes:
        print(f"{name}: pass 1, tests and coverage", file=sys.stderr, flush=True)
        prep = prepare(get_scene(name), args.size, args.size)
        p1 = pass1(prep)
        setting = SASSetting(variant="coverage_shadows")
        bits = quadrant_coverage(prep, p1, setting.enabled)
        _, tests = flag_quadrants(p1, *setting.thresholds, bits, measure=setting.measure)
        tests = np.asarray(tests)
        geometry = tests[TESTS.index("geometry")]
        y0, x0 = window(geometry, args.crop)
        sl = (slice(y0, y0 + args.crop), slice(x0, x0 + args.crop))
        print(f"{name}: dense points in the window at ({x0}, {y0})", file=sys.stderr, flush=True)
        obj, clear = dense_objects(prep, y0, x0, args.crop, args.points)
        centre = np.asarray(p1.obj)[sl][:, :, None, None]
        mixed = ((obj != centre) & clear).any(-1)
        cover = tests[cov_idx].any(0)[sl]
        geo = geometry[sl]
        paper = tests[:2].any(0)[sl]  # both: geometry and colour

        def share(a, b):
            return float(a.sum() / max(int(b.sum()), 1))

        r = {
            "window": [x0, y0],
            "quadrants": int(mixed.size),
            "mixed": int(mixed.sum()),
            "excused_points": int((~clear).sum()),
            "coverage_flags": int(cover.sum()),
            "coverage_recall": share(mixed & cover, mixed),
            "coverage_precision": share(mixed & cover, cover),
            "coverage_missed": int((mixed & ~cover).sum()),
            "geometry_flags": int(geo.sum()),
            "geometry_recall": share(mixed & geo, mixed),
            "geometry_precision": share(mixed & geo, geo),
            "paper_recall": share(mixed & paper, mixed),
            "coverage_only": int((cover & ~paper).sum()),
            "coverage_only_mixed": int((cover & ~paper & mixed).sum()),
            "image_coverage_fraction": float(tests[cov_idx].any(0).mean()),
        }
        rec["scenes"][name] = r
        lines += [
            f"## {name}: window at ({x0}, {y0}); {r['mixed']} of {r['quadrants']} quadrants mixed "
            f"({r['excused_points']} points on edges excused)",
            f"coverage tests: {r['coverage_flags']} flags, recall {r['coverage_recall']:.4f} "
            f"({r['coverage_missed']} missed), precision {r['coverage_precision']:.3f}",
            f"paper's geometry test: {r['geometry_flags']} flags, recall {r['geometry_recall']:.4f}, "
            f"precision {r['geometry_precision']:.3f}; geometry or colour: recall {r['paper_recall']:.4f}",
            f"flagged by the coverage tests alone: {r['coverage_only']} quadrants, {r['coverage_only_mixed']} of them "
            f"mixed; the coverage tests flag {100 * r['image_coverage_fraction']:.1f}% of the image's quadrants",
            "",
        ]
        if any(bt is not None for bt in prep.dev.beam_tiles):
            sy0, sx0 = window(tests[TESTS.index("color")], args.crop)
            ssl = (slice(sy0, sy0 + args.crop), slice(sx0, sx0 + args.crop))
            print(f"{name}: dense shadow rays in the window at ({sx0}, {sy0})", file=sys.stderr, flush=True)
            smixed, s_excused, s_stepped = shadow_mixed(prep, sy0, sx0, args.crop, args.points)
            sflag = tests[sh_idx].any(0)[ssl]
            s = {
                "window": [sx0, sy0],
                "mixed": int(smixed.sum()),
                "excused_points": s_excused,
                "own_triangle_hits_rechecked_float64": s_stepped,
                "flags": int(sflag.sum()),
                "recall": share(smixed & sflag, smixed),
                "precision": share(smixed & sflag, sflag),
                "missed": int((smixed & ~sflag).sum()),
                "colour_recall": share(smixed & tests[TESTS.index("color")][ssl], smixed),
                "image_fraction": float(tests[sh_idx].any(0).mean()),
            }
            r["shadow"] = s
            lines += [
                f"thin-shadow tests, window at ({sx0}, {sy0}): {s['mixed']} of {smixed.size} quadrants shadow-mixed; "
                f"{s['flags']} flags, recall {s['recall']:.4f} ({s['missed']} missed), precision "
                f"{s['precision']:.3f}; the paper's colour test: recall {s['colour_recall']:.4f}; the thin-shadow "
                f"tests flag {100 * s['image_fraction']:.1f}% of the image's quadrants; {s_stepped} shadow rays that "
                "first met their own triangle answered again in float64",
                "",
            ]
        print("\n".join(lines[-7:]), file=sys.stderr, flush=True)
    text = "\n".join(lines).rstrip() + "\n"
    print(text, end="")
    if args.out:
        atomic.write_text(args.out, text)
    if args.json:
        atomic.write_json(args.json, rec)
    return 0


if __name__ == "__main__":
    sys.exit(main())
