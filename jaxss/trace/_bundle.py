"""Binning on the device, and the loop over (ray block, work item) pairs that coherent-ray paths share.

A coherent bundle (camera rays from one eye, shadow rays towards one light) is traced without a BVH: the
triangles are binned into 2-D cells of some projection of the bundle's rays (screen tiles, the faces of a cube
around a point light), each cell's list is cut into work items of `ITEM` triangles, rays are grouped into
blocks by cell, and every (block, item) pair tests all its triangles against all its rays at once.

This module owns the projection-free parts, as jitted stages with fixed shapes:
  - `bin_ranges`: triangles, given the rectangle of cells each covers, into per-cell item lists (expansion into
    (cell, triangle) entries, one sort of packed keys, segment offsets). The entry capacity is static; a query
    that needs more sets `Status.BIN_OVERFLOW` and is not to be used (`count_entries` plans it exactly). The
    entries are sorted at a capacity rounded in fine steps; the item table is sized for a power of two.
  - `bin_rays`: rays, given their cell, sorted by cell and cut into blocks of R consecutive rays.
  - `pair_loop`: the (block, item) pairs in chunks of a static size, in a `while_loop` whose trip count is the
    number of chunks the query needs, so no pair capacity has to be planned and only the last chunk is padded.
  - `bundle_occluded`: any-hit queries (or bit sets) of a binned bundle from the three stages above.
It knows nothing of cameras, lights or what a "hit" means: the projection-specific modules supply both.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Int

from jaxss.trace._status import Status

ITEM = 16  # triangles per work item


class Bins(NamedTuple):
    """Per-cell triangle lists on the device. NB cells, I item capacity; the dummy triangle never hits."""

    cell_start: Int[Array, " NB1"]  # items of cell k are [cell_start[k], cell_start[k + 1])
    item_tris: Int[Array, "I C"]  # triangle row per slot; empty slots name the dummy row
    n_entries: Int[Array, ""]  # (cell, triangle) entries the binning needed
    status: Int[Array, ""]  # Status.BIN_OVERFLOW when n_entries exceeded the capacity


def _ranges_count(x0, x1, y0, y1, keep):
    wx = jnp.where(keep, x1 - x0 + 1, 0)
    wy = jnp.where(keep, y1 - y0 + 1, 0)
    return jnp.maximum(wx, 0) * jnp.maximum(wy, 0), jnp.maximum(wx, 1)


@jax.jit
def count_entries(x0, x1, y0, y1, keep) -> Int[Array, ""]:
    """The (cell, triangle) entries `bin_ranges` needs for these ranges (read it back to plan its capacity).

    Args:
        x0, x1, y0, y1: [Q] inclusive cell rectangles per range (int32).
        keep: [Q] bool; ranges with False are not binned.

    Returns:
        A scalar int32.
    """
    cnt, _ = _ranges_count(x0, x1, y0, y1, keep)
    return jnp.sum(cnt, dtype=jnp.int32)


def _bits(n: int) -> int:
    return max(1, int(n - 1).bit_length())


def sort_packed(cell: Int[Array, " N"], payload: Int[Array, " N"], n_cells: int, n_payload: int):
    """Sort by (cell, payload), both non-negative and below their bounds (static): one key sort when they fit.

    One single-operand sort of packed 32-bit keys is several times faster than a sort with a payload on the
    CPU. Cells equal to `n_cells` (a sentinel) sort last.

    Returns:
        (cells, payloads) in sorted order.
    """
    cb, pb = _bits(n_cells + 1), _bits(n_payload)
    if cb + pb <= 32:
        key = (cell.astype(jnp.uint32) << pb) | payload.astype(jnp.uint32)
        key = jnp.sort(key)
        return (key >> pb).astype(jnp.int32), (key & ((1 << pb) - 1)).astype(jnp.int32)
    c, p = jax.lax.sort((cell, payload), num_keys=2)
    return c, p


@partial(jax.jit, static_argnames=("n_cells", "n_tris", "capacity", "item_capacity", "order"))
def bin_ranges(
    base: Int[Array, " Q"],
    x0: Int[Array, " Q"],
    x1: Int[Array, " Q"],
    y0: Int[Array, " Q"],
    y1: Int[Array, " Q"],
    owner: Int[Array, " Q"],
    keep: Bool[Array, " Q"],
    *,
    n_cells: int,
    grid_w: int | Int[Array, ""],
    n_tris: int,
    capacity: int,
    item_capacity: int | None = None,
    order: str = "rows",
) -> Bins:
    """Bin triangles into cells: range q lists triangle `owner[q]` in cells base + y * grid_w + x of its rectangle.

    Args:
        base: [Q] first cell of the range's grid (for several grids in one numbering, such as cube faces).
        x0, x1, y0, y1: [Q] inclusive cell rectangle per range, within a grid of width `grid_w`.
        owner: [Q] triangle row of each range (< n_tris).
        keep: [Q] bool; False ranges are not listed.
        n_cells: static number of cells.
        grid_w: the grid width (traced: one program serves grids of any width).
        n_tris: static bound on the triangle rows; row `n_tris` is the dummy row of empty slots.
        capacity: static (cell, triangle) entry capacity (`count_entries`, rounded up): the expansion and the
            sort run over this many entries, so it is best rounded up in fine steps (`jaxss.trace._pad.fine_bucket`).
        item_capacity: static entry capacity the item table is sized for (`item_tris` has item_capacity / ITEM +
            n_cells rows; None: `capacity`): a coarser bucket, so that the programs that read the table are
            shared by more scenes and cameras than the binning is.
        order: static: "rows" numbers a grid's cells row by row (base + y * grid_w + x), "morton" in Z-order
            (base + morton(x, y); grid_w a power of two).

    Returns:
        `Bins` with triangles in ascending row order within each cell; `status` has `BIN_OVERFLOW` if the
        entries exceeded `capacity` (then the lists are incomplete).
    """
    cnt, wx = _ranges_count(x0, x1, y0, y1, keep)
    ends = jnp.cumsum(cnt, dtype=jnp.int32)
    total = ends[-1]
    e = jnp.arange(capacity, dtype=jnp.int32)
    # entry e belongs to range q: each range's index repeated by its count (the tail past `total` repeats the last
    # range and is masked below); a cumulative scatter, where a search of every entry in `ends` took twice as long
    q = jnp.repeat(jnp.arange(cnt.shape[0], dtype=jnp.int32), cnt, total_repeat_length=capacity)
    k = e - (ends[q] - cnt[q])
    cx, cy = x0[q] + k % wx[q], y0[q] + k // wx[q]
    cell = base[q] + (morton(cx, cy) if order == "morton" else cy * grid_w + cx)
    valid = e < total
    cell = jnp.where(valid, cell, n_cells)
    tri = jnp.where(valid, owner[q], 0)
    cell, tri = sort_packed(cell, tri, n_cells, n_tris)
    first = jnp.searchsorted(cell, jnp.arange(n_cells + 1, dtype=jnp.int32), side="left").astype(jnp.int32)
    per_cell = first[1:] - first[:-1]
    items = (per_cell + ITEM - 1) // ITEM
    cell_start = jnp.concatenate([jnp.zeros((1,), jnp.int32), jnp.cumsum(items, dtype=jnp.int32)])
    i_cap = max(capacity, item_capacity or 0) // ITEM + n_cells
    sc = jnp.minimum(cell, n_cells - 1)
    rank = e - first[sc]
    item = jnp.where(cell < n_cells, cell_start[sc] + rank // ITEM, i_cap)
    item_tris = jnp.full((i_cap, ITEM), n_tris, jnp.int32).at[item, rank % ITEM].set(tri, mode="drop")
    status = jnp.where(total > capacity, int(Status.BIN_OVERFLOW), 0).astype(jnp.int32)
    return Bins(cell_start, item_tris, total, status)


class RayBlocks(NamedTuple):
    """Rays sorted by cell and cut into blocks of R consecutive rays. B = ceil(N / R) (static).

    A block's rays fall into one or a few cells: each run of equal cells within a block is a work group (at
    most N, compacted to the front), which pairs the block with the items of that cell.
    """

    ray: Int[Array, "B R"]  # the ray of each lane, -1 for an empty lane
    group_cell: Int[Array, " N"]  # cell of each group (n_cells for unused slots)
    group_block: Int[Array, " N"]  # block of each group, non-decreasing


def morton(x: Int[Array, ...], y: Int[Array, ...]) -> Int[Array, ...]:
    """The Morton (Z-order) index of cell (x, y), both below 2**15: neighbours in space stay near in the order."""

    def spread(v):
        v = v.astype(jnp.uint32) & 0x7FFF
        v = (v | (v << 8)) & 0x00FF00FF
        v = (v | (v << 4)) & 0x0F0F0F0F
        v = (v | (v << 2)) & 0x33333333
        return (v | (v << 1)) & 0x55555555

    return (spread(x) | (spread(y) << 1)).astype(jnp.int32)


def bin_rays(cell: Int[Array, " N"], active: Bool[Array, " N"], n_cells: int, r: int) -> RayBlocks:
    """Sort the active rays by cell and cut them into blocks of `r` consecutive rays (call inside `jit`).

    A block may hold rays of a few cells: each run of one cell within a block is a group, which pairs the whole
    block with that cell's items (extra tests for the block's other rays, never missed ones). With cells
    numbered in Morton order, neighbouring rays share cells and a block has few groups. Rays are sorted within
    runs of at most 2**(32 - bits(n_cells)) rays (a multiple of `r`), so the sort keys pack
    the cell and the ray index into 32 bits; blocks never cross runs.

    Args:
        cell: [N] cell of each ray (0 <= cell < n_cells where active).
        active: [N] bool; inactive rays are in no block.
        n_cells: static number of cells.
        r: static rays per block (a power of two).

    Returns:
        `RayBlocks` with ceil(N / r) blocks (more by at most one per run).
    """
    n = cell.shape[0]
    cb = _bits(n_cells + 1)
    run = max(r, min(1 << (32 - cb), 1 << _bits(n)))
    n_runs = -(-n // run)
    m = n_runs * run if n_runs > 1 else -(-n // r) * r
    key = jnp.where(active, cell, n_cells)
    key = jnp.concatenate([key, jnp.full((m - n,), n_cells, key.dtype)])
    run_len = m // n_runs
    j = jnp.arange(m, dtype=jnp.int32)
    pb = _bits(run_len)
    packed = (key.astype(jnp.uint32) << pb) | (j % run_len).astype(jnp.uint32)
    packed = jnp.sort(packed.reshape(n_runs, run_len), axis=1).reshape(-1)
    sc = (packed >> pb).astype(jnp.int32)
    ray = (packed & ((1 << pb) - 1)).astype(jnp.int32) + (j // run_len) * run_len
    ok = sc < n_cells
    ray = jnp.where(ok, ray, -1).reshape(-1, r)
    # Groups: a new one wherever the cell changes or a block begins (active rays only).
    prev = jnp.concatenate([jnp.full((1,), -1, jnp.int32), sc[:-1]])
    start = ok & ((sc != prev) | (j % r == 0))
    slot = jnp.where(start, jnp.cumsum(start, dtype=jnp.int32) - 1, m)
    group_cell = jnp.full((m,), n_cells, jnp.int32).at[slot].set(sc, mode="drop")
    group_block = jnp.full((m,), m // r - 1, jnp.int32).at[slot].set(j // r, mode="drop")
    return RayBlocks(ray, group_cell, group_block)


def pair_loop(item_begin, n_items, test, init, chunk: int, owner=None, bits: int = 0):
    """Run `test` over every (block, item) pair, `chunk` pairs per iteration, and combine per block.

    Work group q covers items item_begin[q] ... item_begin[q] + n_items[q] - 1 for block owner[q]. The loop
    runs as many iterations as the pairs need (a traced trip count): no pair capacity is planned and only the
    last chunk is padded.

    Three ways to combine: `test` returns one [P, R] int array, combined per block by max (with `bits`, by OR
    of its low `bits` bits); or a pair (key, payload) of [P, R] arrays, combined per block lexicographically:
    the largest key, with the payload of the earliest pair (in group, then item order) that has it (so a
    closest hit keeps its triangle).

    Args:
        item_begin: [Q] first item of each group.
        n_items: [Q] items of each group (0: none).
        test: ``test(item [P], block [P], valid [P])`` -> values (or (key, payload)) [P, R] per pair and lane;
            values (keys) must be 0 where `valid` is False and are never below 0.
        init: [B, R] initial values (zeros), or a pair (keys [B, R] of zeros, payloads [B, R]).
        chunk: static pairs per iteration P.
        owner: [Q] the block of each group, non-decreasing (default: group q is block q).
        bits: static; > 0: the values are bit sets of that many bits, combined by OR (not keyed).

    Returns:
        (the per-block result shaped like `init`, the number of pairs, the number of iterations).
    """
    ends = jnp.cumsum(n_items, dtype=jnp.int32)
    total = ends[-1]
    nq = n_items.shape[0]
    keyed = isinstance(init, tuple)
    b = (init[0] if keyed else init).shape[0]
    if owner is None:
        owner = jnp.arange(nq, dtype=jnp.int32)
    n_iter = (total + chunk - 1) // chunk
    local = jnp.arange(chunk, dtype=jnp.int32)

    def body(i, acc):
        pid = i * chunk + local
        valid = pid < total
        pq = jnp.minimum(jnp.searchsorted(ends, pid, side="right"), nq - 1).astype(jnp.int32)
        item = jnp.where(valid, item_begin[pq] + pid - (ends[pq] - n_items[pq]), 0)
        pb = owner[pq]
        val = test(item, pb, valid)
        key = val[0] if keyed else val
        # Pairs of one block are consecutive: combine within the chunk by local segment, then one update of
        # distinct rows (no scatter contention).
        # (blocks without pairs are skipped, so segments are numbered by rank, not by block distance).
        first = jnp.concatenate([jnp.ones((1,), bool), pb[1:] != pb[:-1]])
        seg = jnp.where(valid, jnp.cumsum(first, dtype=jnp.int32) - 1, chunk - 1)
        rows = jnp.full((chunk,), b, jnp.int32).at[jnp.where(valid & first, seg, chunk)].set(pb, mode="drop")
        safe_rows = jnp.minimum(rows, b - 1)
        if bits:  # OR per bit: the max of each bit's 0 / 1 values
            part = sum(
                jax.ops.segment_max((key >> k) & 1, seg, num_segments=chunk, indices_are_sorted=True) << k
                for k in range(bits)
            )
            return acc.at[rows].set(acc[safe_rows] | part, mode="drop")
        part = jax.ops.segment_max(key, seg, num_segments=chunk, indices_are_sorted=True)
        if not keyed:
            return acc.at[rows].set(jnp.maximum(acc[safe_rows], part), mode="drop")
        # the earliest pair of each segment that holds the segment's largest key, and its payload
        best = key == part[seg]
        at = jax.ops.segment_min(
            jnp.where(best, local[:, None], chunk), seg, num_segments=chunk, indices_are_sorted=True
        )
        pay = jnp.take_along_axis(val[1], jnp.minimum(at, chunk - 1), axis=0)
        cur_k, cur_p = acc[0][safe_rows], acc[1][safe_rows]
        better = part > cur_k  # earlier chunks hold earlier pairs: they keep a tie
        return (
            acc[0].at[rows].set(jnp.where(better, part, cur_k), mode="drop"),
            acc[1].at[rows].set(jnp.where(better, pay, cur_p), mode="drop"),
        )

    acc = jax.lax.fori_loop(0, n_iter, body, init)
    return acc, total, n_iter


def lexicographic_lower(p, q):
    """[...] bool: whether corner p [..., 3] comes before q (x, then y, then z; ties count as before)."""
    return _lower_xyz((p[..., 0], p[..., 1], p[..., 2]), (q[..., 0], q[..., 1], q[..., 2]))


def _lower_xyz(p, q):
    return (p[0] < q[0]) | ((p[0] == q[0]) & ((p[1] < q[1]) | ((p[1] == q[1]) & (p[2] <= q[2]))))


def canonical_edge_normal(rel_p, rel_q, p, q):
    """rel_p x rel_q, computed once per edge: from its lexicographically lower end, negated for the other order.

    rel_p x rel_q = rel_p x (q - p), with the short edge vector taken in world space (accurate in float32 for a
    small triangle far from the shared origin); twin edges of neighbouring triangles get exactly negated normals
    whatever the hardware's fused multiply-adds do, which keeps the shared-origin edge test watertight.

    Args:
        rel_p, rel_q: [..., 3] the edge's ends relative to the shared origin.
        p, q: [..., 3] the same ends in world space.

    Returns:
        [..., 3] the edge-plane normal.
    """
    xyz = lambda u: (u[..., 0], u[..., 1], u[..., 2])  # noqa: E731
    return jnp.stack(canonical_edge_normal_xyz(xyz(rel_p), xyz(rel_q), xyz(p), xyz(q)), axis=-1)


def canonical_edge_normal_xyz(rel_p, rel_q, p, q):
    """`canonical_edge_normal` on components: each argument and the result a tuple (x, y, z) of [...] arrays.

    The same arithmetic, for callers that keep triangles as struct-of-arrays (XLA vectorises [T] columns far
    better than [T, 3] rows).
    """
    lower = _lower_xyz(p, q)
    a = [jnp.where(lower, rel_p[i], rel_q[i]) for i in range(3)]
    e = [jnp.where(lower, q[i] - p[i], p[i] - q[i]) for i in range(3)]
    n = (a[1] * e[2] - a[2] * e[1], a[2] * e[0] - a[0] * e[2], a[0] * e[1] - a[1] * e[0])
    return tuple(jnp.where(lower, c, -c) for c in n)


def bundle_occluded(
    bins: Bins,
    cell,
    active,
    cross,
    *,
    n_cells: int,
    dummy: int,
    rays_per_block: int,
    chunk: int,
    bits=0,
    own_cell=False,
):
    """Any-hit over a binned bundle: whether some triangle of each ray's cell crosses it (call inside `jit`).

    Args:
        bins: the triangles' `Bins` over `n_cells` cells.
        cell: [N] each ray's cell (in the numbering of `bins`).
        active: [N] bool; inactive rays are in no block and report False.
        cross: ``cross(tris [P, C], rays [P, R]) -> [P, C, R] bool``, whether triangle row tris[p, c] crosses
            ray rays[p, r] (-1 for an empty lane, which must give False; so must row `dummy`).
        n_cells: static number of cells.
        dummy: the dummy triangle row of empty slots.
        rays_per_block: static rays per block R.
        chunk: static (block, item) pairs per loop iteration.
        bits: static; > 0: `cross` returns int32 bit sets of that many bits (0: none), OR-combined per ray.
        own_cell: static; True tests each ray against its own cell's triangles only, not those of the other cells
            its block holds, so a ray's answer does not depend on which rays share its block.

    Returns:
        (occluded [N] bool (with `bits`: int32 [N], the OR of the bit sets), counters: ``pairs``, ``lanes``
        (ray-triangle tests computed, padding included), ``groups`` and ``iterations`` as device scalars).
    """
    blocks = bin_rays(cell, active, n_cells, rays_per_block)
    ray = blocks.ray
    cs = bins.cell_start
    gc = jnp.minimum(blocks.group_cell, n_cells - 1)
    live = blocks.group_cell < n_cells
    begin = cs[gc]
    n_items = jnp.where(live, cs[gc + 1] - begin, 0)
    lane_cell = jnp.where(ray >= 0, cell[jnp.maximum(ray, 0)], -1) if own_cell else None  # [B, R]

    def test(item, pb, valid):
        tris = jnp.minimum(jnp.where(valid[:, None], bins.item_tris[item], dummy), dummy)  # [P, C]
        rays = ray[pb]
        if own_cell:  # items are cell-contiguous: the item's cell from the offsets
            rays = jnp.where(lane_cell[pb] == (jnp.searchsorted(cs, item, side="right") - 1)[:, None], rays, -1)
        if bits:
            return jax.lax.reduce(cross(tris, rays), jnp.int32(0), jax.lax.bitwise_or, (1,))
        return jnp.any(cross(tris, rays), axis=1).astype(jnp.int32)

    init = jnp.zeros(ray.shape, jnp.int32)
    occ_blk, n_pairs, n_iter = pair_loop(begin, n_items, test, init, chunk, owner=blocks.group_block, bits=bits)
    n = cell.shape[0]
    # every ray is in one lane at most, so the scatter's max keeps its bit set whole
    occ = jnp.zeros((n + 1,), jnp.int32).at[jnp.where(ray >= 0, ray, n)].max(occ_blk)[:n]
    counters = {
        "pairs": n_pairs,
        "lanes": n_iter * chunk * rays_per_block * ITEM,
        "groups": jnp.sum(live, dtype=jnp.int32),
        "iterations": n_iter,
    }
    return (jnp.where(active, occ, 0) if bits else (occ > 0) & active), counters
