"""What a moving camera pays before any ray is traced: the camera binning, lever by lever, against the previous code.

Usage:  python experiments/bench_binning.py [--scene bunny] [--size 512] [--frames 30]
                                            [--json experiments/results/bench_binning.json]
                                            [--out experiments/results/bench_binning.txt]

Every variant bins the same camera into the same 8 x 8-pixel tiles and is checked to give the same lists
(`cell_start` and `item_tris` equal to the current code's, bit for bit); each of the middle five changes one
lever of ``before``:
  - ``before``: the previous binning: entries found by a search of every slot in the ranges' ends, the entry
    capacity (the expansion's and the sort's length) a power of two, the triangle setup on [T, 3, 3] rows over
    every padded row (kept here as the baseline);
  - ``repeat``: entries expanded by `jnp.repeat` (a cumulative scatter) instead of the search;
  - ``fine capacity``: the expansion and the sort over a capacity in eighth-octave steps
    (`jaxss.trace._pad.fine_bucket`), the item table still a power of two;
  - ``real rows only``: the triangle setup over the scene's triangles (their count rounded up in fine steps)
    instead of every padded row (the triangle arrays are padded to a power of two);
  - ``written-out setup``: the triangle setup's [T, 3, 3] @ [3] products and size-3 min/max reductions written
    out per vertex (not kept: it did not pay);
  - ``now``: repeat, fine capacity and real rows, as `jaxss.trace.camera_tiles` bins (what
    `jaxss.render.bin_camera` runs every frame), and that call itself.
Each is the whole binning as a frame runs it (setup, the count read back, the binning, the stats read back),
timed interleaved in one process (A B C ... A B C ...), `--frames` times each: median and quartiles in ms, and
the ratio of medians against ``before``. Performance claims are ratios from one run on one machine; the header
names device, JAX version and commit.
"""

from __future__ import annotations

import argparse
import sys
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxss.io import atomic, provenance
from jaxss.render import prepare
from jaxss.scene import get_scene
from jaxss.study import interleaved
from jaxss.trace import _camera_bins as cam
from jaxss.trace._bundle import ITEM, Bins, _ranges_count, bin_ranges, canonical_edge_normal, count_entries, sort_packed
from jaxss.trace._pad import bucket, fine_bucket
from jaxss.trace._status import Status
from jaxss.trace._tiles import _MARGIN_PX, TILE


@jax.jit
def _ranges_written(tri_verts, frame):
    """The triangle setup of `jaxss.trace._camera_bins._camera_ranges` with its [T, 3, 3] @ [3] products and size-3
    min/max reductions written out per vertex (measured here, not kept: it did not pay)."""
    width, height = frame.size[0], frame.size[1]
    ntx = jnp.ceil(width / TILE).astype(jnp.int32)
    nty = jnp.ceil(height / TILE).astype(jnp.int32)
    v = tri_verts
    rel = v - frame.origin
    a, b, c = rel[:, 0], rel[:, 1], rel[:, 2]
    wa, wb, wc = v[:, 0], v[:, 1], v[:, 2]
    n_bc = canonical_edge_normal(b, c, wb, wc)
    n_ca = canonical_edge_normal(c, a, wc, wa)
    n_ab = canonical_edge_normal(a, b, wa, wb)
    e1, e2 = wb - wa, wc - wa
    nrm = jnp.stack(
        [e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1],
         e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2],
         e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]],
        axis=-1,
    )  # fmt: skip
    vol = a[:, 0] * nrm[:, 0] + a[:, 1] * nrm[:, 1] + a[:, 2] * nrm[:, 2]
    ok = (vol != 0) & jnp.isfinite(vol)
    inv = jnp.where(ok, 1.0 / jnp.where(ok, vol, 1.0), 0.0)
    bad = ~jnp.isfinite(inv) | (inv == 0) | ~jnp.all(jnp.isfinite(jnp.concatenate([n_bc, n_ca, n_ab], -1)), -1)
    planes = jnp.concatenate([n_bc, n_ca, n_ab, inv[:, None]], -1)
    planes = jnp.where(bad[:, None], 0.0, planes)
    planes = jnp.concatenate([planes, jnp.zeros((1, 10), planes.dtype)], 0)
    k2r = frame.right[0] ** 2 + frame.right[1] ** 2 + frame.right[2] ** 2
    k2u = frame.up[0] ** 2 + frame.up[1] ** 2 + frame.up[2] ** 2

    def dot(u, f):
        return u[..., 0] * f[0] + u[..., 1] * f[1] + u[..., 2] * f[2]

    z = dot(rel, frame.forward)  # [T, 3]
    zs = jnp.where(z > 0, z, 1.0)
    x = (dot(rel, frame.right) / (zs * k2r) + 1.0) * 0.5 * width
    y = (1.0 - dot(rel, frame.up) / (zs * k2u)) * 0.5 * height
    front = (z[:, 0] > 0) & (z[:, 1] > 0) & (z[:, 2] > 0)
    behind = (z[:, 0] <= 0) & (z[:, 1] <= 0) & (z[:, 2] <= 0)
    keep = ~behind & ~bad
    inf = jnp.inf

    def lo(u):
        return jnp.minimum(jnp.minimum(u[:, 0], u[:, 1]), u[:, 2])

    def hi(u):
        return jnp.maximum(jnp.maximum(u[:, 0], u[:, 1]), u[:, 2])

    xmin = jnp.where(front, lo(x), -inf)
    xmax = jnp.where(front, hi(x), inf)
    ymin = jnp.where(front, lo(y), -inf)
    ymax = jnp.where(front, hi(y), inf)
    keep &= (xmax >= -_MARGIN_PX) & (xmin <= width + _MARGIN_PX)
    keep &= (ymax >= -_MARGIN_PX) & (ymin <= height + _MARGIN_PX)
    cell = lambda u, n: jnp.clip(jnp.floor(u / TILE), 0, n - 1).astype(jnp.int32)  # noqa: E731
    x0, x1 = cell(xmin - _MARGIN_PX, ntx), cell(xmax + _MARGIN_PX, ntx)
    y0, y1 = cell(ymin - _MARGIN_PX, nty), cell(ymax + _MARGIN_PX, nty)
    t = tri_verts.shape[0]
    lost = jnp.sum(bad & (vol != 0), dtype=jnp.int32)
    return planes, (jnp.zeros((t,), jnp.int32), x0, x1, y0, y1, jnp.arange(t, dtype=jnp.int32), keep), lost


@partial(jax.jit, static_argnames=("n_rows",))
def _ranges_rows(tri_verts, frame, n_rows: int | None = None):
    """The previous triangle setup (kept here as the baseline): [T, 3, 3] rows, [T, 3] @ [3] products."""
    # The image size is traced (frame.size): one program serves every resolution. Only the first `n_rows`
    # triangle rows are set up and binned (None: all): the rest are padding, degenerate, never listed, and their
    # planes are zero rows.
    width, height = frame.size[0], frame.size[1]
    ntx = jnp.ceil(width / TILE).astype(jnp.int32)
    nty = jnp.ceil(height / TILE).astype(jnp.int32)
    n_all = tri_verts.shape[0]
    v = tri_verts if n_rows is None else tri_verts[:n_rows]  # [T, 3, 3] world space
    rel = v - frame.origin
    a, b, c = rel[:, 0], rel[:, 1], rel[:, 2]
    wa, wb, wc = v[:, 0], v[:, 1], v[:, 2]
    n_bc = canonical_edge_normal(b, c, wb, wc)
    n_ca = canonical_edge_normal(c, a, wc, wa)
    n_ab = canonical_edge_normal(a, b, wa, wb)
    e1, e2 = wb - wa, wc - wa
    nrm = jnp.stack(
        [e1[:, 1] * e2[:, 2] - e1[:, 2] * e2[:, 1],
         e1[:, 2] * e2[:, 0] - e1[:, 0] * e2[:, 2],
         e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]],
        axis=-1,
    )  # fmt: skip
    vol = a[:, 0] * nrm[:, 0] + a[:, 1] * nrm[:, 1] + a[:, 2] * nrm[:, 2]
    ok = (vol != 0) & jnp.isfinite(vol)
    inv = jnp.where(ok, 1.0 / jnp.where(ok, vol, 1.0), 0.0)
    bad = ~jnp.isfinite(inv) | (inv == 0) | ~jnp.all(jnp.isfinite(jnp.concatenate([n_bc, n_ca, n_ab], -1)), -1)
    planes = jnp.concatenate([n_bc, n_ca, n_ab, inv[:, None]], -1)
    planes = jnp.where(bad[:, None], 0.0, planes)
    planes = jnp.concatenate([planes, jnp.zeros((n_all - v.shape[0] + 1, 10), planes.dtype)], 0)
    # Screen bounding boxes; a triangle crossing the camera plane covers the whole screen.
    k2r = frame.right[0] ** 2 + frame.right[1] ** 2 + frame.right[2] ** 2
    k2u = frame.up[0] ** 2 + frame.up[1] ** 2 + frame.up[2] ** 2

    z = rel @ frame.forward
    zs = jnp.where(z > 0, z, 1.0)
    x = ((rel @ frame.right) / (zs * k2r) + 1.0) * 0.5 * width
    y = (1.0 - (rel @ frame.up) / (zs * k2u)) * 0.5 * height
    front = jnp.all(z > 0, -1)
    behind = jnp.all(z <= 0, -1)
    keep = ~behind & ~bad
    inf = jnp.inf
    xmin = jnp.where(front, jnp.min(x, -1), -inf)
    xmax = jnp.where(front, jnp.max(x, -1), inf)
    ymin = jnp.where(front, jnp.min(y, -1), -inf)
    ymax = jnp.where(front, jnp.max(y, -1), inf)
    keep &= (xmax >= -_MARGIN_PX) & (xmin <= width + _MARGIN_PX)
    keep &= (ymax >= -_MARGIN_PX) & (ymin <= height + _MARGIN_PX)
    # Samples of tile k lie in [k * TILE, (k + 1) * TILE]: the tile range below covers that closed interval.
    cell = lambda u, n: jnp.clip(jnp.floor(u / TILE), 0, n - 1).astype(jnp.int32)  # noqa: E731
    x0, x1 = cell(xmin - _MARGIN_PX, ntx), cell(xmax + _MARGIN_PX, ntx)
    y0, y1 = cell(ymin - _MARGIN_PX, nty), cell(ymax + _MARGIN_PX, nty)
    t = v.shape[0]
    # dropped although the camera does not lie in its plane (vol = 0 exactly: seen edge-on, never hit): its float32
    # planes or 1/V overflow or underflow, so this path cannot test it
    lost = jnp.sum(bad & (vol != 0), dtype=jnp.int32)
    return planes, (jnp.zeros((t,), jnp.int32), x0, x1, y0, y1, jnp.arange(t, dtype=jnp.int32), keep), lost


@partial(jax.jit, static_argnames=("n_cells", "n_tris", "capacity", "item_capacity"))
def _bin_before(base, x0, x1, y0, y1, owner, keep, *, n_cells, grid_w, n_tris, capacity, item_capacity):
    """The previous binning (kept here as the baseline): each slot's range found by a search in the ends."""
    cnt, wx = _ranges_count(x0, x1, y0, y1, keep)
    ends = jnp.cumsum(cnt, dtype=jnp.int32)
    total = ends[-1]
    e = jnp.arange(capacity, dtype=jnp.int32)
    q = jnp.minimum(jnp.searchsorted(ends, e, side="right"), cnt.shape[0] - 1).astype(jnp.int32)
    k = e - (ends[q] - cnt[q])
    cx, cy = x0[q] + k % wx[q], y0[q] + k // wx[q]
    cell = base[q] + cy * grid_w + cx
    valid = e < total
    cell = jnp.where(valid, cell, n_cells)
    tri = jnp.where(valid, owner[q], 0)
    cell, tri = sort_packed(cell, tri, n_cells, n_tris)
    first = jnp.searchsorted(cell, jnp.arange(n_cells + 1, dtype=jnp.int32), side="left").astype(jnp.int32)
    per_cell = first[1:] - first[:-1]
    items = (per_cell + ITEM - 1) // ITEM
    cell_start = jnp.concatenate([jnp.zeros((1,), jnp.int32), jnp.cumsum(items, dtype=jnp.int32)])
    i_cap = item_capacity // ITEM + n_cells
    sc = jnp.minimum(cell, n_cells - 1)
    rank = e - first[sc]
    item = jnp.where(cell < n_cells, cell_start[sc] + rank // ITEM, i_cap)
    item_tris = jnp.full((i_cap, ITEM), n_tris, jnp.int32).at[item, rank % ITEM].set(tri, mode="drop")
    status = jnp.where(total > capacity, int(Status.BIN_OVERFLOW), 0).astype(jnp.int32)
    return Bins(cell_start, item_tris, total, status)


def variant(prep, setup: str, expand: str, capacity: str):
    """One frame's binning with the levers as named: ``setup`` all/rows/written, ``expand`` search/repeat,
    ``capacity`` pow2/fine. Returns a frame function that returns its bins."""
    geom, frame, w, h = prep.dev.geom, prep.frame, prep.width, prep.height
    ntx, nty = -(-w // TILE), -(-h // TILE)
    t = geom.tri_verts.shape[0]
    n_cells = bucket(ntx * nty, minimum=16)
    rows = min(fine_bucket(int(geom.n_triangles)), t) if setup in ("rows", "soa+rows") else None

    def run():
        if setup == "written":
            planes, ranges, lost = _ranges_written(geom.tri_verts, frame)
        elif setup.startswith("soa"):
            planes, ranges, lost = cam._camera_ranges(geom.tri_verts, frame, rows)
        else:
            planes, ranges, lost = _ranges_rows(geom.tri_verts, frame, rows)
        need = max(int(count_entries(*ranges[1:5], ranges[6])), 1)
        cap = fine_bucket(need) if capacity == "fine" else bucket(need)
        kw = dict(n_cells=n_cells, grid_w=ntx, n_tris=t, capacity=cap)
        if expand == "search":
            kw["item_capacity"] = bucket(need)
            bins = _bin_before(*ranges, **kw)
        else:
            bins = bin_ranges(*ranges, **kw, item_capacity=bucket(need))
        np.asarray(bins.cell_start)  # the stats a frame reads back
        return bins

    return run


VARIANTS = {
    "before": ("all", "search", "pow2"),
    "repeat": ("all", "repeat", "pow2"),
    "fine capacity": ("all", "search", "fine"),
    "real rows only": ("rows", "search", "pow2"),
    "written-out setup": ("written", "search", "pow2"),
    "struct-of-arrays setup": ("soa", "search", "pow2"),
    "now: repeat + fine capacity + real rows + struct-of-arrays": ("soa+rows", "repeat", "fine"),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="bunny")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--json", default=None)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    prep = prepare(get_scene(args.scene), args.size, args.size)
    fns = {name: variant(prep, *levers) for name, levers in VARIANTS.items()}
    ref = cam.camera_tiles(prep.dev.geom, prep.frame, args.size, args.size)[0]
    same = {}
    for name, fn in fns.items():  # compiled, and checked to bin exactly what the current code bins
        bins = fn()
        n = ref.item_tris.shape[0]
        same[name] = bool(
            np.array_equal(np.asarray(bins.cell_start), np.asarray(ref.tile_start))
            and np.array_equal(np.asarray(bins.item_tris)[:n], np.asarray(ref.item_tris))
        )
    tiles_now = lambda: np.asarray(cam.camera_tiles(prep.dev.geom, prep.frame, args.size, args.size)[0].tile_start)  # noqa: E731
    fns["camera_tiles (the frame's call)"] = tiles_now
    tiles_now()
    timings = interleaved(fns, args.frames)
    base = timings["before"].median
    lines = [
        provenance.banner(),
        "",
        f"Camera binning of `{args.scene}` at {args.size}x{args.size} ({prep.host.n_triangles} triangles, padded to "
        f"{prep.dev.geom.tri_verts.shape[0]}; {prep.tile_stats.n_pairs_listed} (tile, triangle) entries), interleaved x"
        f"{args.frames} in one process:",
        "",
        "| variant | median ms | q25-q75 ms | vs before | same lists as now |",
        "|---|---|---|---|---|",
    ]
    rec = {"provenance": provenance.record(), "scene": args.scene, "size": args.size, "frames": args.frames}
    rec["variants"] = {}
    for name, t in timings.items():
        ok = same.get(name, True)
        lines.append(
            f"| {name} | {t.median * 1e3:.1f} | {t.q25 * 1e3:.1f}-{t.q75 * 1e3:.1f} | {base / t.median:.2f}x "
            f"| {'yes' if ok else 'NO'} |"
        )
        rec["variants"][name] = {**t.record(), "same_lists": ok, "speedup_vs_before": base / t.median}
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        atomic.write_text(Path(args.out), text)
    if args.json:
        atomic.write_json(Path(args.json), rec)
    return 0 if all(same.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
