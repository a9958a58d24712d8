"""Device-side ray queries over a flattened BVH: `closest_hit` and `any_hit` for arbitrary ray batches.

This module owns traversal and the device layout of scene geometry (`Geometry`). It knows nothing of
materials, cameras or supersampling. Geometry is a pytree of traced arrays, never static: a second scene
whose arrays have the same (bucketed) sizes reuses the compiled program. `TraceConfig` holds the static knobs.

Conventions: rays are `o + t d` with `t` in units of `d` (it need not be normalised); hits have `t` in
(0, t_max]. A miss is `t = inf` with triangle, object and face ids -1. Ties in `t` resolve to the lowest
triangle index. Triangle indices count all triangles of the scene in object order.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from jaxss import intersect as ix
from jaxss.bvh import BVH, build_bvh
from jaxss.precision import real_dtype

# While loops in one BVH query (the wavefront's wide phase and its narrow tail phase).
LOOPS_PER_QUERY = 2
# Status bits reported per ray.
STATUS_STACK_OVERFLOW = 1
STATUS_STEP_LIMIT = 2
MIN_BUCKET = 64


def bucket(n: int, minimum: int = MIN_BUCKET) -> int:
    """Padded size for `n` elements: the next power of two (at least `minimum`), so similar scenes share code."""
    return max(minimum, 1 << max(0, int(n - 1).bit_length()))


@dataclass(frozen=True)
class TraceConfig:
    """Static traversal settings (part of the compiled program, not of the scene)."""

    stack_size: int = 32
    max_steps: int = 1 << 14
    max_leaf: int = 4
    lanes: int = 8192  # rays in flight per wavefront iteration
    reference: bool = False  # True: the plain vmapped per-ray loop instead of the wavefront scheduler


class Geometry(NamedTuple):
    """Scene triangles and their BVH on the device. T = padded triangle count, N = padded node count.

    The traversal reads one packed row per step, so each step is one gather instead of a dozen:
      nodes [N, 16]: left child's box (lo 3, hi 3), right child's box (lo 3, hi 3), left index, right index,
                     first slot, slot count; indices stored exactly as float32 (all below 2**24); a leaf has
                     left = right = -1 and empty child boxes.
      tris  [T + max_leaf, 10]: slot-order v0, v1, v2 and the triangle index (-1 for padding), so a leaf's
                     triangles are one contiguous block.
    Per-triangle attributes are in triangle order. Padding triangles are degenerate and never hit.
    """

    nodes: Float[Array, "N 16"]
    root_lo: Float[Array, " 3"]
    root_hi: Float[Array, " 3"]
    tris: Float[Array, "Ts 10"]
    tri_verts: Float[Array, "T 3 3"]  # triangle order: corners (collapsed when degenerate), float32
    tri_obj: Int[Array, " T"]  # triangle order
    tri_face: Int[Array, " T"]
    tri_normal: Float[Array, "T 3"]  # unit geometric normal, (v1 - v0) x (v2 - v0); zero when degenerate
    n_triangles: Int[Array, ""]

    @property
    def slot_tri(self) -> Int[Array, " Ts"]:
        return self.tris[:, 9].astype(jnp.int32)


class Hit(NamedTuple):
    """Closest-hit record for N rays (miss: t = inf, ids -1, barycentrics and normal 0)."""

    t: Float[Array, " N"]
    tri: Int[Array, " N"]
    obj: Int[Array, " N"]
    face: Int[Array, " N"]
    b1: Float[Array, " N"]  # barycentric weight of v1
    b2: Float[Array, " N"]  # barycentric weight of v2
    normal: Float[Array, "N 3"]
    status: Int[Array, " N"]  # STATUS_* bits
    steps: Int[Array, " N"]  # traversal iterations


def build_geometry(
    vertices: np.ndarray,
    faces: np.ndarray,
    obj_ids: np.ndarray,
    face_ids: np.ndarray,
    config: TraceConfig = TraceConfig(),
    bvh: BVH | None = None,
) -> tuple[Geometry, BVH]:
    """Build the BVH on the host and lay out the padded device arrays.

    vertices [V, 3] float64 world space; faces [T, 3]; obj_ids, face_ids [T] per triangle.
    """
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    n = faces.shape[0]
    a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    if bvh is None:
        bvh = build_bvh(a, b, c, max_leaf=config.max_leaf)
    if bvh.depth > config.stack_size:
        raise ValueError(f"BVH depth {bvh.depth} exceeds TraceConfig.stack_size {config.stack_size}")
    if max(n, bvh.n_nodes) >= 1 << 24:
        raise ValueError(f"{n} triangles / {bvh.n_nodes} nodes: indices must stay below 2**24")
    tp = bucket(n)
    npad = bucket(bvh.n_nodes)
    order = bvh.order
    a32, b32, c32 = (x.astype(real_dtype()) for x in (a, b, c))
    # Zero-area triangles (after rounding to float32) collapse onto one vertex: with repeated vertices the
    # watertight test's determinant is exactly zero, so they are never hit, whatever the ray.
    area2 = np.cross(b32.astype(np.float64) - a32, c32.astype(np.float64) - a32)
    degenerate = ~np.any(area2 != 0, axis=1)
    b32 = np.where(degenerate[:, None], a32, b32)
    c32 = np.where(degenerate[:, None], a32, c32)

    tris = np.zeros((tp + config.max_leaf, 10), real_dtype())
    tris[:, 9] = -1
    tris[:n, 0:3] = a32[order]
    tris[:n, 3:6] = b32[order]
    tris[:n, 6:9] = c32[order]
    tris[:n, 9] = order

    nodes = np.zeros((npad, 16), real_dtype())
    nodes[:, 12:14] = -1
    # Empty child boxes (lo > hi) for leaves and padding: the slab test never reports them.
    nodes[:, 0:3] = nodes[:, 6:9] = 1.0
    nodes[:, 3:6] = nodes[:, 9:12] = -1.0
    m = bvh.n_nodes
    inner = bvh.left >= 0
    li = np.where(inner, bvh.left, 0)
    ri = np.where(inner, bvh.right, 0)
    nodes[:m, 0:3] = np.where(inner[:, None], bvh.lo[li], 1.0)
    nodes[:m, 3:6] = np.where(inner[:, None], bvh.hi[li], -1.0)
    nodes[:m, 6:9] = np.where(inner[:, None], bvh.lo[ri], 1.0)
    nodes[:m, 9:12] = np.where(inner[:, None], bvh.hi[ri], -1.0)
    nodes[:m, 12] = bvh.left
    nodes[:m, 13] = bvh.right
    nodes[:m, 14] = bvh.first
    nodes[:m, 15] = bvh.count

    def pad(x, size, fill=0):
        out = np.full((size,) + x.shape[1:], fill, dtype=x.dtype)
        out[: x.shape[0]] = x
        return out

    nrm = np.cross(b - a, c - a)
    ln = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.where(ln > 0, nrm / np.where(ln > 0, ln, 1.0), 0.0).astype(real_dtype())
    nrm[degenerate] = 0.0
    geom = Geometry(
        nodes=jnp.asarray(nodes),
        root_lo=jnp.asarray(bvh.lo[0]),
        root_hi=jnp.asarray(bvh.hi[0]),
        tris=jnp.asarray(tris),
        tri_verts=jnp.asarray(pad(np.stack([a32, b32, c32], axis=1), tp)),
        tri_obj=jnp.asarray(pad(np.asarray(obj_ids, np.int32), tp, -1)),
        tri_face=jnp.asarray(pad(np.asarray(face_ids, np.int32), tp, -1)),
        tri_normal=jnp.asarray(pad(nrm, tp)),
        n_triangles=jnp.asarray(n, jnp.int32),
    )
    return geom, bvh


class _Lane(NamedTuple):
    """Traversal state of one ray (one lane)."""

    node: jax.Array  # current node, -1 = finished
    sp: jax.Array  # stack pointer
    stack: jax.Array  # [stack_size] far children still to visit
    best_t: jax.Array  # closest accepted t so far (starts at t_max)
    best_slot: jax.Array  # slot of the closest hit, -1 = none
    best_tri: jax.Array  # its triangle index, for the tie rule
    b1: jax.Array
    b2: jax.Array
    status: jax.Array  # STATUS_* bits
    steps: jax.Array


def _lane_start(geom: Geometry, pre: ix.RayPre, t_max, config: TraceConfig, active=True) -> _Lane:
    root_hit, _ = ix.slab(pre, geom.root_lo, geom.root_hi, t_max)
    root_hit = root_hit & active
    dt = geom.tris.dtype
    return _Lane(
        node=jnp.where(root_hit, 0, -1).astype(jnp.int32),
        sp=jnp.int32(0),
        stack=jnp.zeros((config.stack_size,), jnp.int32),
        best_t=jnp.asarray(t_max, dt),
        best_slot=jnp.int32(-1),
        best_tri=jnp.int32(0x7FFFFFFF),
        b1=jnp.zeros((), dt),
        b2=jnp.zeros((), dt),
        status=jnp.int32(0),
        steps=jnp.int32(0),
    )


def _lane_step(geom: Geometry, pre: ix.RayPre, c: _Lane, config: TraceConfig, any_hit: bool) -> _Lane:
    """One traversal step of one ray: test a leaf's triangles, or the two child boxes of an inner node.

    Ordered traversal with a fixed stack: the nearer child is visited next, the farther one is pushed; a
    push onto a full stack sets STATUS_STACK_OVERFLOW (the far child is then skipped, so the answer may be
    wrong and the caller can tell). Stack reads and writes are one-hot selects, not scatters.
    """
    s = config.stack_size
    row = geom.nodes[jnp.maximum(c.node, 0)]
    active = c.node >= 0
    left = row[12].astype(jnp.int32)
    right = row[13].astype(jnp.int32)
    is_leaf = left < 0
    first = row[14].astype(jnp.int32)
    count = jnp.where(is_leaf & active, row[15].astype(jnp.int32), 0)
    block = jax.lax.dynamic_slice_in_dim(geom.tris, first, config.max_leaf, axis=0)
    # All of the leaf's triangles at once, then one reduction. The barrier makes XLA materialise the test
    # results once; without it the fuser copies the whole triangle test into every consumer.
    ks = jnp.arange(config.max_leaf)
    hit, t, b1, b2 = ix.triangle(pre, block[:, 0:3], block[:, 3:6], block[:, 6:9], c.best_t)
    tri = block[:, 9].astype(jnp.int32)
    t = jnp.where(hit & (ks < count), t, jnp.inf)
    t, tri, b1, b2 = jax.lax.optimization_barrier((t, tri, b1, b2))
    t_leaf = jnp.min(t)
    tri_leaf = jnp.min(jnp.where(t == t_leaf, tri, 0x7FFFFFFF))
    pick = (t == t_leaf) & (tri == tri_leaf)
    better = (t_leaf < c.best_t) | ((t_leaf == c.best_t) & (tri_leaf < c.best_tri) & jnp.isfinite(t_leaf))
    best_t = jnp.where(better, t_leaf, c.best_t)
    best_tri = jnp.where(better, tri_leaf, c.best_tri)
    best_slot = jnp.where(better, first + jnp.argmax(pick).astype(jnp.int32), c.best_slot)
    bb1 = jnp.where(better, jnp.sum(jnp.where(pick, b1, 0.0)), c.b1)
    bb2 = jnp.where(better, jnp.sum(jnp.where(pick, b2, 0.0)), c.b2)
    inner = ~is_leaf & active
    lc, rc = left, right
    hl, tl = ix.slab(pre, row[0:3], row[3:6], best_t)
    hr, tr = ix.slab(pre, row[6:9], row[9:12], best_t)
    hl = hl & inner
    hr = hr & inner
    both = hl & hr
    l_first = tl <= tr
    near = jnp.where(both, jnp.where(l_first, lc, rc), jnp.where(hl, lc, rc))
    far = jnp.where(l_first, rc, lc)
    push = both & (c.sp < s)
    overflow = both & (c.sp >= s)
    slots = jnp.arange(s, dtype=jnp.int32)
    stack = jnp.where(push & (slots == c.sp), far, c.stack)
    sp = jnp.where(push, c.sp + 1, c.sp)
    pop = ~(hl | hr)
    popped = jnp.sum(jnp.where(slots == sp - 1, stack, 0), dtype=jnp.int32)
    nxt = jnp.where(pop, jnp.where(sp > 0, popped, -1), near)
    sp = jnp.where(pop & (sp > 0), sp - 1, sp)
    if any_hit:
        nxt = jnp.where(best_slot >= 0, -1, nxt)
    nxt = jnp.where(c.node >= 0, nxt, -1)
    status = c.status | jnp.where(overflow, STATUS_STACK_OVERFLOW, 0)
    return _Lane(nxt, sp, stack, best_t, best_slot, best_tri, bb1, bb2, status, c.steps + (c.node >= 0))


def _lane_result(c: _Lane, config: TraceConfig):
    status = c.status | jnp.where(c.node >= 0, STATUS_STEP_LIMIT, 0)
    t = jnp.where(c.best_slot >= 0, c.best_t, jnp.inf)
    return t, c.best_slot, c.b1, c.b2, status, c.steps


def _traverse_one(geom: Geometry, o, d, t_max, active, config: TraceConfig, any_hit: bool):
    """One ray through the BVH with its own loop: the plain per-ray reference kernel (vmapped outward).

    Returns (t, slot, b1, b2, status, steps); slot = -1 on a miss.
    """
    pre = ix.precompute(o, d)
    lane = _lane_start(geom, pre, t_max, config, active)
    lane = jax.lax.while_loop(
        lambda c: (c.node >= 0) & (c.steps < config.max_steps),
        lambda c: _lane_step(geom, pre, c, config, any_hit),
        lane,
    )
    return _lane_result(lane, config)


def _traverse_wavefront(geom: Geometry, o, d, t_max, active, config: TraceConfig, any_hit: bool):
    """All rays through the BVH with a fixed pool of lanes that are refilled as their rays finish.

    A vmapped per-ray loop runs every lane for as many iterations as the slowest ray of the whole batch;
    here each iteration steps `config.lanes` rays, finished lanes write their result and take the next
    waiting ray (prefix-sum compaction), so the work follows the total number of steps, not N times the
    maximum. Same contract and same step function as `_traverse_one`. Inactive rays are compacted away
    first, so they cost no traversal iterations.
    """
    n = o.shape[0]
    # Stable compaction: active rays first, in order; `perm[i]` is the ray at position i.
    act = active.astype(jnp.int32)
    n_act = jnp.sum(act, dtype=jnp.int32)
    pos = jnp.where(active, jnp.cumsum(act, dtype=jnp.int32) - 1, n_act + jnp.cumsum(1 - act, dtype=jnp.int32) - 1)
    perm = jnp.zeros((n,), jnp.int32).at[pos].set(jnp.arange(n, dtype=jnp.int32))
    o, d, t_max = o[perm], d[perm], t_max[perm]
    b = min(config.lanes, n)
    dt = o.dtype
    # One packed row per ray ([ray constants..., t_max]) so a refill is one gather, not thirteen.
    pre_all = ix.precompute(o, d)
    packed = jnp.stack([x.astype(dt) for x in pre_all] + [t_max.astype(dt)], axis=1)
    step = jax.vmap(lambda p, c: _lane_step(geom, p, c, config, any_hit))
    start = jax.vmap(lambda p, m: _lane_start(geom, p, m, config))

    def unpack(rows):
        cols = [rows[:, i] for i in range(len(ix.RayPre._fields))]
        pre = ix.RayPre(*[c.astype(f.dtype) for c, f in zip(cols, pre_all, strict=True)])
        return pre, rows[:, -1]

    ray0 = jnp.arange(b, dtype=jnp.int32)
    rows0 = packed[ray0]
    lanes0 = start(*unpack(rows0))
    ray0 = jnp.where(ray0 < n_act, ray0, -1)
    lanes0 = lanes0._replace(node=jnp.where(ray0 >= 0, lanes0.node, -1))
    # Results packed the same way: t, slot, b1, b2, status, steps (ints exact in float32 below 2**24).
    outs0 = jnp.zeros((n + 1, 6), dt).at[:, 0].set(jnp.inf).at[:, 1].set(-1)

    def cond(carry):
        return jnp.any(carry[0] >= 0)

    def body(carry):
        ray, nxt, rows, lanes, outs = carry
        pre, _ = unpack(rows)
        lanes = step(pre, lanes)
        done = (ray >= 0) & ((lanes.node < 0) | (lanes.steps >= config.max_steps))
        res = jnp.stack([r.astype(dt) for r in _lane_result(lanes, config)], axis=1)
        outs = outs.at[jnp.where(done, ray, n)].set(res)  # row n collects the lanes that did not finish
        free = done | (ray < 0)
        rank = jnp.cumsum(free, dtype=jnp.int32) - 1
        new_ray = nxt + rank
        refill = free & (new_ray < n_act)
        ray = jnp.where(refill, new_ray, jnp.where(free, -1, ray))
        nxt = jnp.minimum(nxt + jnp.sum(free, dtype=jnp.int32), n_act)
        rows = jnp.where(refill[:, None], packed[jnp.maximum(ray, 0)], rows)
        fresh = start(*unpack(rows))
        lanes = jax.tree.map(lambda f, l: jnp.where(_bcast(refill, f), f, l), fresh, lanes)
        return ray, nxt, rows, lanes, outs

    # Phase 1: the full pool, while rays wait in the queue or many lanes are busy. Phase 2: the stragglers
    # (a few long traversals) move to a pool of 1/8 the size, so the tail costs 1/8 per iteration.
    # Small batches (under 256 lanes) keep one pool, but still run two loops so every query has the same
    # structure.
    small = b // 8 if b >= 256 else b

    def cond_wide(carry):
        return (carry[1] < n_act) | (jnp.sum(carry[0] >= 0, dtype=jnp.int32) > small)

    carry = (ray0, jnp.minimum(jnp.int32(b), n_act), rows0, lanes0, outs0)
    ray, nxt, rows, lanes, outs = jax.lax.while_loop(cond_wide, body, carry)
    if small < b:
        busy = ray >= 0
        slot = jnp.where(busy, jnp.cumsum(busy, dtype=jnp.int32) - 1, small)
        shrink = lambda x, fill: jnp.full((small,) + x.shape[1:], fill, x.dtype).at[slot].set(x, mode="drop")  # noqa: E731
        ray = shrink(ray, -1)
        rows = shrink(rows, 0)
        lanes = jax.tree.map(lambda x: shrink(x, 0), lanes)
        lanes = lanes._replace(node=jnp.where(ray >= 0, lanes.node, -1))
    ray, nxt, rows, lanes, outs = jax.lax.while_loop(cond, body, (ray, nxt, rows, lanes, outs))
    outs = outs[:n]
    outs = jnp.zeros_like(outs).at[perm].set(outs)
    i32 = jnp.int32
    return outs[:, 0], outs[:, 1].astype(i32), outs[:, 2], outs[:, 3], outs[:, 4].astype(i32), outs[:, 5].astype(i32)


def _bcast(mask, like):
    return mask.reshape(mask.shape + (1,) * (like.ndim - mask.ndim))


def _traverse(geom, o, d, t_max, active, config: TraceConfig, any_hit: bool):
    if active is None:
        active = jnp.ones(o.shape[:1], bool)
    if config.reference or o.shape[0] == 0:
        run = jax.vmap(lambda oo, dd, mm, aa: _traverse_one(geom, oo, dd, mm, aa, config, any_hit))
        return run(o, d, t_max, active)
    return _traverse_wavefront(geom, o, d, t_max, active, config, any_hit)


def _hit_record(geom: Geometry, t, slot, b1, b2, status, steps) -> Hit:
    found = slot >= 0
    tri = jnp.where(found, geom.tris[jnp.maximum(slot, 0), 9].astype(jnp.int32), -1)
    safe = jnp.maximum(tri, 0)
    return Hit(
        t=t,
        tri=tri,
        obj=jnp.where(found, geom.tri_obj[safe], -1),
        face=jnp.where(found, geom.tri_face[safe], -1),
        b1=b1,
        b2=b2,
        normal=jnp.where(found[..., None], geom.tri_normal[safe], 0.0),
        status=status,
        steps=steps,
    )


def _t_max_array(t_max, n, dtype):
    if t_max is None:
        return jnp.full((n,), jnp.inf, dtype)
    return jnp.broadcast_to(jnp.asarray(t_max, dtype), (n,))


@partial(jax.jit, static_argnames=("config",))
def closest_hit(
    geom: Geometry,
    origins: Float[Array, "N 3"],
    directions: Float[Array, "N 3"],
    t_max: Float[Array, " N"] | float | None = None,
    active: Bool[Array, " N"] | None = None,
    config: TraceConfig = TraceConfig(),
) -> Hit:
    """Closest hit along each ray `o + t d`, t in (0, t_max], through the BVH.

    Works for any ray batch (camera, shadow, secondary, incoherent). Miss: t = inf, ids -1. Rays with
    `active` False are not traced (they report a miss and cost no traversal). `config.reference` selects the
    plain per-ray loop that the wavefront scheduler is tested against.
    """
    tm = _t_max_array(t_max, origins.shape[0], origins.dtype)
    return _hit_record(geom, *_traverse(geom, origins, directions, tm, active, config, any_hit=False))


@partial(jax.jit, static_argnames=("config",))
def any_hit(
    geom: Geometry,
    origins: Float[Array, "N 3"],
    directions: Float[Array, "N 3"],
    t_max: Float[Array, " N"] | float | None = None,
    active: Bool[Array, " N"] | None = None,
    config: TraceConfig = TraceConfig(),
) -> tuple[Bool[Array, " N"], Int[Array, " N"]]:
    """Whether each ray `o + t d` hits anything with t in (0, t_max) (shadow rays). Returns (occluded, status).

    `t_max` is exclusive in spirit: pass the distance to the light (in units of d) shortened by the caller's
    epsilon if the light sits on a surface. The traversal stops at the first hit found.
    """
    tm = _t_max_array(t_max, origins.shape[0], origins.dtype)
    t, slot, _, _, status, _ = _traverse(geom, origins, directions, tm, active, config, any_hit=True)
    return slot >= 0, status


@jax.jit
def closest_hit_bruteforce(
    geom: Geometry,
    origins: Float[Array, "N 3"],
    directions: Float[Array, "N 3"],
    t_max: Float[Array, " N"] | float | None = None,
) -> Hit:
    """Closest hit by testing every triangle (no BVH): the plain reference that every fast path must match.

    Memory is O(N * T); meant for tests and small scenes.
    """
    n = origins.shape[0]
    tm = _t_max_array(t_max, n, origins.dtype)
    pre = ix.precompute(origins[:, None, :], directions[:, None, :])
    tr = geom.tris[None]
    hit, t, b1, b2 = ix.triangle(pre, tr[..., 0:3], tr[..., 3:6], tr[..., 6:9], tm[:, None])
    tri = jnp.where(hit, geom.slot_tri[None, :], jnp.iinfo(jnp.int32).max)
    best_t = jnp.min(t, axis=1)
    # Tie rule: among slots at the minimum t, the lowest triangle index.
    best_tri = jnp.min(jnp.where(t == best_t[:, None], tri, jnp.iinfo(jnp.int32).max), axis=1)
    is_best = hit & (t == best_t[:, None]) & (tri == best_tri[:, None])
    slot = jnp.where(jnp.isfinite(best_t), jnp.argmax(is_best, axis=1), -1).astype(jnp.int32)
    pick = jnp.maximum(slot, 0)[:, None]
    bb1 = jnp.where(slot >= 0, jnp.take_along_axis(b1, pick, 1)[:, 0], 0.0)
    bb2 = jnp.where(slot >= 0, jnp.take_along_axis(b2, pick, 1)[:, 0], 0.0)
    zeros = jnp.zeros((n,), jnp.int32)
    return _hit_record(geom, best_t, slot, bb1, bb2, zeros, zeros)


def mask_hits(hit: Hit, keep) -> Hit:
    """The same record with the rays where `keep` is False turned into misses (so nothing is shaded there)."""
    k = jnp.asarray(keep, bool)
    return hit._replace(
        t=jnp.where(k, hit.t, jnp.inf),
        tri=jnp.where(k, hit.tri, -1),
        obj=jnp.where(k, hit.obj, -1),
        face=jnp.where(k, hit.face, -1),
        b1=jnp.where(k, hit.b1, 0.0),
        b2=jnp.where(k, hit.b2, 0.0),
        normal=jnp.where(k[..., None], hit.normal, 0.0),
    )
