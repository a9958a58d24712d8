"""Ray queries over a flattened BVH: `closest_hit` and `any_hit` for any ray batch, and brute force.

Conventions: rays are `o + t d` with `t` in units of `d` (it need not be normalised); hits have `t` in
(0, t_max]. A miss is `t = inf` with triangle, object and face ids -1. Ties in `t` resolve to the lowest
triangle index. Triangle indices count all triangles of the scene in object order. This module knows nothing
of materials, cameras or supersampling.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from jaxss.trace import _intersect as ix
from jaxss.trace._geometry import Geometry, Hit, TraceConfig
from jaxss.trace._traverse import _traverse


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

    Works for any ray batch (camera, shadow, secondary, incoherent). Ties in t resolve to the lowest triangle
    index.

    Args:
        geom: the scene geometry on the device, from `build_geometry`.
        origins: [N, 3] ray origins, world space.
        directions: [N, 3] ray directions, world space; they need not be normalised (t is in units of d).
        t_max: [N] or scalar upper bound on t, in units of d (default: inf).
        active: optional [N] bool; rays with False are not traced (they report a miss and cost no traversal).
        config: static traversal settings; `config.reference` selects the plain per-ray loop that the
            wavefront scheduler is tested against.

    Returns:
        A `Hit` with [N] leaves (normal [N, 3]); a miss has t = inf, ids -1, barycentrics and normal 0. Its
        `status` holds `Status.STACK_OVERFLOW` / `Status.STEP_LIMIT` where the traversal could not finish
        exactly, and `steps` the traversal iterations per ray.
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
    """Whether each ray `o + t d` hits anything with t in (0, t_max) (shadow rays), through the BVH.

    The traversal stops at the first hit found.

    Args:
        geom: the scene geometry on the device, from `build_geometry`.
        origins: [N, 3] ray origins, world space.
        directions: [N, 3] ray directions, world space; they need not be normalised (t is in units of d).
        t_max: [N] or scalar upper bound on t (default: inf). It is exclusive in spirit: pass the distance to
            the light (in units of d) shortened by the caller's epsilon if the light sits on a surface.
        active: optional [N] bool; rays with False are not traced (they report not occluded).
        config: static traversal settings.

    Returns:
        (occluded, status): [N] bool, and [N] int32 `Status` bits (`STACK_OVERFLOW`, `STEP_LIMIT`).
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

    Memory is O(N * T); meant for tests and small scenes. Ties in t resolve to the lowest triangle index.

    Args:
        geom: the scene geometry on the device, from `build_geometry`.
        origins: [N, 3] ray origins, world space.
        directions: [N, 3] ray directions, world space; they need not be normalised (t is in units of d).
        t_max: [N] or scalar upper bound on t, in units of d (default: inf).

    Returns:
        A `Hit` with [N] leaves (normal [N, 3]), t in (0, t_max]; a miss has t = inf, ids -1, barycentrics and
        normal 0; `status` and `steps` are 0.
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
    """The same record with the rays where `keep` is False turned into misses (so nothing is shaded there).

    Args:
        hit: a hit record, any leading shape [...].
        keep: [...] bool (or castable to bool), broadcast against the record's leaves.

    Returns:
        The `Hit` with t = inf, ids -1, barycentrics and normal 0 where `keep` is False; `status` and `steps`
        are kept as they are.
    """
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
