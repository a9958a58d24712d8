"""Selective and adaptive supersampling (Jin et al., HPG 2009) as fixed-shape stages (SPEC section 4.2).

Stages, each one jitted program with fixed shapes:
  1. `pass1`: one camera ray per pixel centre: shaded colour, ObjectID and the feature record.
  2. `flag_quadrants`: each pixel quadrant against its three neighbours: the geometry test (ObjectIDs), the
     colour test (a measure from `jaxss.color_measures` against tau) and the feature tests (shadow masks,
     reflection/refraction ObjectIDs, texture flags, normal angle). Thresholds and the enabled tests are
     traced inputs: changing them does not recompile.
  3. `compact`: flagged quadrants, in tile order, into blocks of 16 quadrants (64 rays) within one screen
     tile, so the refinement rays use the camera tile fast path.
  4. `refine`: four rays per flagged quadrant at the quadrant centre +- 1/8 (the 4 x 4 grid), shaded, for a
     fixed capacity of blocks per call; more blocks than the capacity take more calls, none is dropped.
  5. `blend`: a flagged quadrant takes the mean of its four rays, an unflagged one the centre colour; the
     pixel is the mean of its quadrants (in linear RGB). No flag gives the 1-spp grid, all flags the 16-spp grid.

Only the refinement traces extra rays, and its cost follows the number of blocks, i.e. of flagged quadrants.
This module knows scenes only through `jaxss.render.Prepared`, and nothing of metrics.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxss.camera_tiles import RAYS_PER_BLOCK, TILE, image_blocks
from jaxss.color import display
from jaxss.color_measures import COLOR_MEASURES
from jaxss.render import Prepared, shade_camera_blocks
from jaxss.sampling import MethodResult
from jaxss.shading import ShadeConfig
from jaxss.tracer import bucket

TESTS = ("geometry", "color", "shadow", "reflection", "refraction", "texture", "normal")
VARIANTS = {
    "geometry": ("geometry",),
    "color": ("color",),
    "both": ("geometry", "color"),
    "features": TESTS,
}
QUADS_PER_BLOCK = RAYS_PER_BLOCK // 4
QUADS_PER_TILE = TILE * TILE * 4
DEFAULT_NORMAL_ANGLE_DEG = 30.0
# Refinement capacities, as fractions of the blocks that would hold every quadrant: a call traces one
# capacity's worth of blocks; the smallest capacity that holds the flagged blocks is used, and above the
# largest the refinement takes several calls of the largest. Steps of 2 keep the padding below half a call;
# the largest is one sample per pixel's worth of rays, so all flags take 16 calls.
CAPACITY_FRACTIONS = (1 / 128, 1 / 64, 1 / 32, 1 / 16)


@dataclass(frozen=True)
class SASConfig:
    """Static SAS settings (part of the compiled programs)."""

    measure: str = "max_channel"
    jitter: bool = False  # jitter the four rays inside their 1/4-pixel cells
    seed: int = 0
    capacity_fractions: tuple[float, ...] = CAPACITY_FRACTIONS
    shade: ShadeConfig = ShadeConfig()

    def __post_init__(self):
        if self.measure not in COLOR_MEASURES:
            raise ValueError(f"measure: unknown colour measure {self.measure!r} (known: {', '.join(COLOR_MEASURES)})")


class Pass1(NamedTuple):
    """Per-pixel record of the centre rays ([H, W] leading axes)."""

    linear: jax.Array  # [H, W, 3]
    display: jax.Array  # [H, W, 3]
    obj: jax.Array
    shadow_mask: jax.Array
    reflect_obj: jax.Array
    refract_obj: jax.Array
    textured: jax.Array
    normal: jax.Array  # [H, W, 3]
    rays: jax.Array  # [4] primary, shadow, reflection, refraction


class Compacted(NamedTuple):
    block_quads: jax.Array  # [Kmax, 16] global quadrant ids (pixel * 4 + q), -1 for empty slots
    block_tile: jax.Array  # [Kmax]
    n_blocks: jax.Array
    n_flagged: jax.Array
    pair_prefix: jax.Array  # [Kmax] inclusive prefix sum of work items per block


def enabled_mask(variant: str, tests: tuple[str, ...] | None = None) -> np.ndarray:
    """The enabled tests of a variant as a bool [7] array (traced input of `flag_quadrants`)."""
    if variant not in VARIANTS:
        raise ValueError(f"variant: unknown variant {variant!r} (known: {', '.join(VARIANTS)})")
    names = VARIANTS[variant] if tests is None else tests
    for t in names:
        if t not in TESTS:
            raise ValueError(f"tests: unknown test {t!r} (known: {', '.join(TESTS)})")
    return np.array([t in names for t in TESTS])


# ---------------------------------------------------------------------------------------------------------
# stage 1: pass 1
# ---------------------------------------------------------------------------------------------------------


@partial(jax.jit, static_argnames=("effects", "pair_capacity", "config", "width", "height"))
def _pass1(dev, tiles, frame, xy, block_tile, pixel, *, effects, pair_capacity, config, width, height):
    n = width * height
    res = shade_camera_blocks(dev, tiles, frame, xy, block_tile, pixel >= 0, effects, pair_capacity, config)
    pix = pixel.reshape(-1)
    idx = jnp.where(pix >= 0, pix, n)

    def img(v, fill):
        out = jnp.full((n + 1,) + v.shape[1:], fill, v.dtype).at[idx].set(v)[:n]
        return out.reshape((height, width) + v.shape[1:])

    lin = img(res.rgb, 0.0)
    f = res.features
    c = res.counts
    rays = jnp.stack([jnp.sum(pix >= 0, dtype=jnp.int32), c.shadow, c.reflection, c.refraction])
    return Pass1(
        lin,
        display(lin),
        img(f.obj, -1),
        img(f.shadow_mask, 0),
        img(f.reflect_obj, -1),
        img(f.refract_obj, -1),
        img(f.textured, False),
        img(f.normal, 0.0),
        rays,
    )


def pass1(prep: Prepared, config: SASConfig = SASConfig()) -> Pass1:
    xy, bt, pix = _centre_blocks(prep)
    cap = bucket(max(int((prep.tile_start[np.asarray(bt) + 1] - prep.tile_start[np.asarray(bt)]).sum()), 1))
    return _pass1(
        prep.dev,
        prep.tiles,
        prep.frame,
        xy,
        bt,
        pix,
        effects=prep.effects,
        pair_capacity=cap,
        config=config.shade,
        width=prep.width,
        height=prep.height,
    )


def _centre_blocks(prep: Prepared):
    key = (prep.width, prep.height)
    cached = _CENTRE_CACHE.get(key)
    if cached is None:
        cached = tuple(jnp.asarray(a) for a in image_blocks(prep.width, prep.height, np.array([[0.5, 0.5]])))
        _CENTRE_CACHE[key] = cached
    return cached


_CENTRE_CACHE: dict = {}

# ---------------------------------------------------------------------------------------------------------
# stage 2: quadrant tests
# ---------------------------------------------------------------------------------------------------------

# quadrant q = 2 * (sy > 0) + (sx > 0), signs (sx, sy)
_QUAD_SIGNS = ((-1, -1), (1, -1), (-1, 1), (1, 1))


def _neighbours(a, sx, sy):
    """The three neighbours of quadrant (sx, sy) of every pixel and whether each lies inside the image.

    Returns a list of (value [H, W, ...], inside [H, W]) for (x+sx, y), (x, y+sy), (x+sx, y+sy).
    """
    h, w = a.shape[0], a.shape[1]
    out = []
    for dx, dy in ((sx, 0), (0, sy), (sx, sy)):
        shifted = jnp.roll(a, shift=(-dy, -dx), axis=(0, 1))
        ys = jnp.arange(h)[:, None] + dy
        xs = jnp.arange(w)[None, :] + dx
        inside = (ys >= 0) & (ys < h) & (xs >= 0) & (xs < w)
        out.append((shifted, inside))
    return out


@partial(jax.jit, static_argnames=("measure",))
def flag_quadrants(p1: Pass1, tau, normal_cos, enabled, *, measure: str = "max_channel"):
    """Flags [H, W, 4] (quadrant q = 2 * (sy > 0) + (sx > 0)) and per-test flags [7, H, W, 4].

    A neighbour outside the image counts as equal. `tau` is the colour threshold of `measure`, `normal_cos`
    the cosine of the normal-angle threshold, `enabled` a bool [7] over `TESTS` (all traced).
    """
    fn = COLOR_MEASURES[measure][0]
    per_test = []
    for sx, sy in _QUAD_SIGNS:
        geo = col = shd = rfl = rfr = tex = nrm = False
        for (obj_n, inside), (c_n, _), (s_n, _), (rl_n, _), (rr_n, _), (t_n, _), (n_n, _) in zip(
            _neighbours(p1.obj, sx, sy),
            _neighbours(p1.display, sx, sy),
            _neighbours(p1.shadow_mask, sx, sy),
            _neighbours(p1.reflect_obj, sx, sy),
            _neighbours(p1.refract_obj, sx, sy),
            _neighbours(p1.textured, sx, sy),
            _neighbours(p1.normal, sx, sy),
            strict=True,
        ):
            geo = geo | (inside & (obj_n != p1.obj))
            col = col | (inside & (fn(p1.display, c_n) > tau))
            shd = shd | (inside & (s_n != p1.shadow_mask))
            rfl = rfl | (inside & (rl_n != p1.reflect_obj))
            rfr = rfr | (inside & (rr_n != p1.refract_obj))
            tex = tex | (inside & (t_n != p1.textured))
            cos = jnp.sum(n_n * p1.normal, axis=-1)
            both_hit = (p1.obj >= 0) & (obj_n >= 0)
            nrm = nrm | (inside & both_hit & (cos < normal_cos))
        per_test.append(jnp.stack([geo, col, shd, rfl, rfr, tex, nrm]))
    tests = jnp.stack(per_test, axis=-1)  # [7, H, W, 4]
    tests = tests & enabled[:, None, None, None]
    return jnp.any(tests, axis=0), tests


# ---------------------------------------------------------------------------------------------------------
# stage 3: compaction into tile blocks
# ---------------------------------------------------------------------------------------------------------


def _tile_order(width: int, height: int) -> np.ndarray:
    """Global quadrant ids in tile-major order [NT * 256] (-1 for pixels outside the image)."""
    _, _, pix = image_blocks(width, height, np.array([[0.5, 0.5]]))  # [NT, 64] in tile order
    q = pix[:, :, None] * 4 + np.arange(4)[None, None, :]
    return np.where(pix[:, :, None] >= 0, q, -1).reshape(-1).astype(np.int32)


@partial(jax.jit, static_argnames=("n_tiles",))
def _compact(flags, order, tile_start, *, n_tiles):
    flat = flags.reshape(-1)
    f = jnp.where(order >= 0, flat[jnp.maximum(order, 0)], False).reshape(n_tiles, QUADS_PER_TILE)
    fi = f.astype(jnp.int32)
    per_tile = jnp.sum(fi, axis=1, dtype=jnp.int32)
    blocks_per_tile = (per_tile + QUADS_PER_BLOCK - 1) // QUADS_PER_BLOCK
    block_start = jnp.cumsum(blocks_per_tile, dtype=jnp.int32) - blocks_per_tile
    rank = jnp.cumsum(fi, axis=1, dtype=jnp.int32) - 1
    k_max = n_tiles * (QUADS_PER_TILE // QUADS_PER_BLOCK)
    dest = block_start[:, None] + rank // QUADS_PER_BLOCK
    slot = rank % QUADS_PER_BLOCK
    flat_dest = jnp.where(f, dest * QUADS_PER_BLOCK + slot, k_max * QUADS_PER_BLOCK).reshape(-1)
    block_quads = (jnp.full((k_max * QUADS_PER_BLOCK,), -1, jnp.int32).at[flat_dest].set(order, mode="drop")).reshape(
        k_max, QUADS_PER_BLOCK
    )
    tiles = jnp.broadcast_to(jnp.arange(n_tiles, dtype=jnp.int32)[:, None], f.shape)
    block_tile = (
        jnp.zeros((k_max,), jnp.int32).at[jnp.where(f, dest, k_max).reshape(-1)].set(tiles.reshape(-1), mode="drop")
    )
    n_blocks = jnp.sum(blocks_per_tile, dtype=jnp.int32)
    valid = jnp.arange(k_max) < n_blocks
    items = jnp.where(valid, tile_start[block_tile + 1] - tile_start[block_tile], 0)
    return Compacted(
        block_quads, block_tile, n_blocks, jnp.sum(fi, dtype=jnp.int32), jnp.cumsum(items, dtype=jnp.int32)
    )


def compact(prep: Prepared, flags) -> Compacted:
    key = ("order", prep.width, prep.height)
    order = _CENTRE_CACHE.get(key)
    if order is None:
        order = jnp.asarray(_tile_order(prep.width, prep.height))
        _CENTRE_CACHE[key] = order
    nt = prep.tile_stats.n_tiles
    return _compact(flags, order, prep.tiles.tile_start, n_tiles=nt)


# ---------------------------------------------------------------------------------------------------------
# stage 4: refinement
# ---------------------------------------------------------------------------------------------------------


def _mix32_jnp(x):
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def hash_uniform_jnp(seed: int, pixel, index, dim: int):
    """Device twin of `jaxss.sampling.hash_uniform` (bit for bit)."""
    h = _mix32_jnp(jnp.uint32(seed & 0xFFFFFFFF) ^ jnp.uint32((0x9E3779B9 * (dim + 1)) & 0xFFFFFFFF))
    h = _mix32_jnp(h ^ pixel.astype(jnp.uint32))
    h = _mix32_jnp(h ^ (index.astype(jnp.uint32) * jnp.uint32(0x85EBCA6B)))
    return (h >> 8).astype(jnp.float32) * jnp.float32(1.0 / (1 << 24))


def quadrant_ray_positions(qid, width: int, jitter: bool, seed: int):
    """Image-plane positions [..., 4, 2] of the four rays of global quadrant ids `qid` [...] (>= 0).

    Ray k of quadrant (sx, sy) sits in cell (i, j) = (2 (sx > 0) + k % 2, 2 (sy > 0) + k // 2) of the pixel's
    4 x 4 grid: at the cell centre, or jittered in the cell with the key (seed, pixel, 4 j + i), the same
    key as sample 4 j + i of the 16-spp jittered sampler.
    """
    pixel = qid // 4
    q = qid % 4
    px = (pixel % width).astype(jnp.float32)
    py = (pixel // width).astype(jnp.float32)
    k = jnp.arange(4)
    ci = 2 * (q % 2)[..., None] + k % 2
    cj = 2 * (q // 2)[..., None] + k // 2
    if jitter:
        idx = 4 * cj + ci
        u = hash_uniform_jnp(seed, pixel[..., None], idx, 0)
        v = hash_uniform_jnp(seed, pixel[..., None], idx, 1)
    else:
        u = v = jnp.float32(0.5)
    ox = (ci.astype(jnp.float32) + u) / 4.0
    oy = (cj.astype(jnp.float32) + v) / 4.0
    return jnp.stack([px[..., None] + ox, py[..., None] + oy], axis=-1)


@partial(jax.jit, static_argnames=("effects", "capacity", "pair_capacity", "config", "width", "jitter", "seed"))
def _refine(
    dev, tiles, frame, comp: Compacted, start, *, effects, capacity, pair_capacity, config, width, jitter, seed
):
    quads = jax.lax.dynamic_slice_in_dim(comp.block_quads, start, capacity)  # [K, 16]
    btile = jax.lax.dynamic_slice_in_dim(comp.block_tile, start, capacity)
    valid_block = (start + jnp.arange(capacity)) < comp.n_blocks
    ok = quads >= 0
    xy = quadrant_ray_positions(jnp.maximum(quads, 0), width, jitter, seed)  # [K, 16, 4, 2]
    xy = xy.reshape(capacity, RAYS_PER_BLOCK, 2)
    # Empty slots of a block are computed (fixed shapes) but not shaded further: no shadow or secondary rays.
    keep = jnp.repeat(ok, 4, axis=1)
    res = shade_camera_blocks(dev, tiles, frame, xy, btile, keep, effects, pair_capacity, config, valid_block)
    rgb = res.rgb.reshape(capacity, QUADS_PER_BLOCK, 4, 3).mean(axis=2)
    c = res.counts
    rays = jnp.stack([4 * jnp.sum(ok, dtype=jnp.int32), c.shadow, c.reflection, c.refraction])
    status = jnp.max(jnp.where(jnp.repeat(ok.reshape(-1), 4), res.status, 0))
    return quads, rgb, rays, status


def refine_plan(prep: Prepared, comp: Compacted, config: SASConfig):
    """Host side: the calls (start block, capacity, pair capacity) that trace every flagged block."""
    n_blocks = int(comp.n_blocks)
    if n_blocks == 0:
        return []
    k_max = comp.block_quads.shape[0]
    caps = sorted({max(1, int(round(k_max * f))) for f in config.capacity_fractions})
    fitting = [c for c in caps if c >= n_blocks]
    cap = fitting[0] if fitting else caps[-1]
    prefix = np.asarray(comp.pair_prefix)
    plan = []
    for start in range(0, n_blocks, cap):
        end = min(start + cap, n_blocks)
        need = int(prefix[end - 1] - (prefix[start - 1] if start > 0 else 0))
        plan.append((start, cap, bucket(max(need, 1))))
    return plan


def refine(prep: Prepared, comp: Compacted, config: SASConfig = SASConfig()):
    """Trace the flagged quadrants: list of (quadrant ids [K, 16], colours [K, 16, 3]) and ray counts [4]."""
    outs, rays, status = [], jnp.zeros(4, jnp.int32), 0
    for start, cap, pcap in refine_plan(prep, comp, config):
        q, rgb, r, st = _refine(
            prep.dev,
            prep.tiles,
            prep.frame,
            comp,
            jnp.int32(start),
            effects=prep.effects,
            capacity=cap,
            pair_capacity=pcap,
            config=config.shade,
            width=prep.width,
            jitter=config.jitter,
            seed=config.seed,
        )
        outs.append((q, rgb))
        rays = rays + r
        status |= int(st)
    return outs, rays, status


# ---------------------------------------------------------------------------------------------------------
# stage 5: blend
# ---------------------------------------------------------------------------------------------------------


@jax.jit
def _blend(centre_linear, quads, rgb):
    h, w = centre_linear.shape[:2]
    n = h * w * 4
    quad = jnp.repeat(centre_linear.reshape(h * w, 1, 3), 4, axis=1).reshape(n, 3)
    q = quads.reshape(-1)
    quad = quad.at[jnp.where(q >= 0, q, n)].set(rgb.reshape(-1, 3), mode="drop")
    lin = quad.reshape(h, w, 4, 3).mean(axis=2)
    return lin, display(lin)


def blend(p1: Pass1, refined):
    if not refined:
        quads = jnp.full((1, QUADS_PER_BLOCK), -1, jnp.int32)
        rgb = jnp.zeros((1, QUADS_PER_BLOCK, 3), p1.linear.dtype)
    else:
        quads = jnp.concatenate([q for q, _ in refined])
        rgb = jnp.concatenate([c for _, c in refined])
    return _blend(p1.linear, quads, rgb)


# ---------------------------------------------------------------------------------------------------------
# the whole method
# ---------------------------------------------------------------------------------------------------------


def sas_frame(prep: Prepared, tau, normal_cos, enabled, config: SASConfig, flags_override=None):
    """One SAS frame, stage by stage, with per-stage wall times (each stage waits for its result)."""
    times = {}
    t = time.perf_counter()
    p1 = jax.block_until_ready(pass1(prep, config))
    times["pass1"] = time.perf_counter() - t
    t = time.perf_counter()
    if flags_override is None:
        flags, tests = jax.block_until_ready(
            flag_quadrants(p1, jnp.float32(tau), jnp.float32(normal_cos), jnp.asarray(enabled), measure=config.measure)
        )
    else:
        flags = jnp.asarray(flags_override)
        tests = flags[None]
    times["tests"] = time.perf_counter() - t
    t = time.perf_counter()
    comp = jax.block_until_ready(compact(prep, flags))
    times["compaction"] = time.perf_counter() - t
    t = time.perf_counter()
    refined, rays2, status = refine(prep, comp, config)
    jax.block_until_ready(refined)
    times["refinement"] = time.perf_counter() - t
    t = time.perf_counter()
    lin, disp = jax.block_until_ready(blend(p1, refined))
    times["blend"] = time.perf_counter() - t
    times["frame"] = sum(times.values())
    return {
        "p1": p1,
        "flags": flags,
        "tests": tests,
        "comp": comp,
        "rays2": rays2,
        "linear": lin,
        "display": disp,
        "status": status,
        "times": times,
    }


def render_sas(
    prep: Prepared,
    variant: str = "both",
    tau: float | None = None,
    measure: str = "max_channel",
    normal_angle_deg: float = DEFAULT_NORMAL_ANGLE_DEG,
    tests: tuple[str, ...] | None = None,
    jitter: bool = False,
    seed: int = 0,
    repeats: int = 5,
    config: SASConfig | None = None,
    flags_override=None,
) -> MethodResult:
    """Render with SAS. `tau` defaults to the measure's default threshold; `tests` overrides the variant's."""
    cfg = config or SASConfig(measure=measure, jitter=jitter, seed=seed)
    if tau is None:
        tau = COLOR_MEASURES[cfg.measure][1]
    if not (np.isfinite(tau) and tau >= 0):
        raise ValueError(f"tau: the colour threshold must be a number >= 0, got {tau!r}")
    if not (0.0 <= normal_angle_deg <= 180.0):
        raise ValueError(f"normal_angle_deg: must lie in [0, 180], got {normal_angle_deg!r}")
    enabled = enabled_mask(variant, tests)
    normal_cos = float(np.cos(np.radians(normal_angle_deg)))
    t0 = time.perf_counter()
    out = sas_frame(prep, tau, normal_cos, enabled, cfg, flags_override)
    first = time.perf_counter() - t0
    runs = [sas_frame(prep, tau, normal_cos, enabled, cfg, flags_override)["times"] for _ in range(repeats)]
    stage = {k: float(np.median([r[k] for r in runs])) for k in out["times"]} if runs else dict(out["times"])
    h, w = prep.height, prep.width
    flags = np.asarray(out["flags"])
    n_flag = int(flags.sum())
    r1 = np.asarray(out["p1"].rays)
    r2 = np.asarray(out["rays2"])
    rays = {k: int(r1[i] + r2[i]) for i, k in enumerate(("primary", "shadow", "reflection", "refraction"))}
    rays["total"] = sum(rays.values())
    assert rays["primary"] == h * w + 4 * n_flag, "SAS ray count does not match the flagged quadrants"
    density = 1 + 4 * flags.sum(axis=-1).astype(np.int32)
    return MethodResult(
        method={
            "name": "sas",
            "variant": variant,
            "tau": float(tau),
            "measure": cfg.measure,
            "normal_angle_deg": float(normal_angle_deg),
            "tests": [t for t, e in zip(TESTS, enabled, strict=True) if e],
            "jitter": cfg.jitter,
            "seed": cfg.seed,
        },
        linear=np.asarray(out["linear"]),
        image=np.asarray(out["display"]),
        rays=rays,
        rays_per_pixel=rays["primary"] / (h * w),
        density=density,
        compile_seconds=max(0.0, first - stage["frame"]),
        run_seconds=stage["frame"],
        stage_seconds=stage,
        maps={"flags": flags, "tests": np.asarray(out["tests"]), "obj": np.asarray(out["p1"].obj)},
        extra={
            "flagged_quadrants": n_flag,
            "flagged_fraction": n_flag / (4 * h * w),
            "refine_calls": len(refine_plan(prep, out["comp"], cfg)),
        },
        status=int(out["status"]),
    )


# Thresholds above which the colour test of each measure flags nothing more (the budget searches' upper end).
TAU_MAX = {"max_channel": 1.0, "luminance": 1.0, "delta_e2000": 150.0}


def _flags_at(prep: Prepared, variant: str, measure: str, normal_angle_deg: float):
    """Pass 1 once; returns tau -> flags [H, W, 4] (the quadrant tests only, no ray traced)."""
    enabled = jnp.asarray(enabled_mask(variant))
    ncos = jnp.float32(np.cos(np.radians(normal_angle_deg)))
    p1 = pass1(prep, SASConfig(measure=measure))

    def flags_at(tau):
        return flag_quadrants(p1, jnp.float32(tau), ncos, enabled, measure=measure)[0]

    return flags_at


def budget_threshold(
    prep: Prepared,
    rays_per_pixel: float,
    variant: str = "both",
    measure: str = "max_channel",
    normal_angle_deg: float = DEFAULT_NORMAL_ANGLE_DEG,
    tau_max: float | None = None,
    iterations: int = 40,
) -> dict:
    """The smallest threshold tau whose SAS frame stays within `rays_per_pixel` camera rays per pixel.

    Flags are cheap to count: pass 1 runs once, then a bisection over tau runs only the quadrant tests (no
    candidate threshold traces a ray). Rays per pixel fall as tau grows (the colour test is monotone); the
    tests that do not depend on tau set a floor. Returns {'tau', 'rays_per_pixel', 'reachable', 'floor'}.
    """
    if not rays_per_pixel >= 1.0:
        raise ValueError(f"rays_per_pixel: the budget must be at least 1 (the centre rays), got {rays_per_pixel!r}")
    flags_at = _flags_at(prep, variant, measure, normal_angle_deg)
    n_pix = prep.width * prep.height

    def rpp(tau):
        return 1.0 + 4.0 * int(jnp.sum(flags_at(tau))) / n_pix

    hi = tau_max if tau_max is not None else TAU_MAX[measure]
    floor = rpp(hi)
    if floor > rays_per_pixel:
        return {"tau": hi, "rays_per_pixel": floor, "reachable": False, "floor": floor}
    lo_rpp = rpp(0.0)
    if lo_rpp <= rays_per_pixel:
        return {"tau": 0.0, "rays_per_pixel": lo_rpp, "reachable": True, "floor": floor}
    lo = 0.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if rpp(mid) <= rays_per_pixel:
            hi = mid
        else:
            lo = mid
    return {"tau": hi, "rays_per_pixel": rpp(hi), "reachable": True, "floor": floor}


def budget_threshold_time(
    prep: Prepared,
    seconds_per_frame: float,
    variant: str = "both",
    measure: str = "max_channel",
    normal_angle_deg: float = DEFAULT_NORMAL_ANGLE_DEG,
    repeats: int = 3,
    rounds: int = 4,
    tau_max: float | None = None,
    timer=None,
) -> dict:
    """The smallest threshold tau whose SAS frame time stays within `seconds_per_frame`.

    Times are not predictable from flags alone, so they come from real adaptive runs; flags still need no
    tracing. The frame time is modelled as a line in the number of flagged tile blocks (the refinement's
    cost), fitted to real runs: one at the largest threshold (the floor), one half-way in blocks. A
    bisection over tau then finds the smallest threshold whose block count the line puts within the budget,
    and a real run checks it; a run over the budget becomes one more point of the fit and the search
    repeats, at most `rounds` times. `timer(tau) -> seconds` replaces the real run (for tests).

    Returns {'tau', 'seconds', 'predicted_seconds', 'reachable', 'runs': [(tau, blocks, seconds)]}.
    """
    if not seconds_per_frame > 0:
        raise ValueError(f"seconds_per_frame: the budget must be a positive time, got {seconds_per_frame!r}")
    if rounds < 1:
        raise ValueError(f"rounds: at least one search round is needed, got {rounds!r}")
    flags_at = _flags_at(prep, variant, measure, normal_angle_deg)

    def blocks(tau):
        return int(compact(prep, flags_at(tau)).n_blocks)

    if timer is None:

        def timer(tau):
            return render_sas(
                prep, variant, tau=tau, measure=measure, normal_angle_deg=normal_angle_deg, repeats=repeats
            ).run_seconds

    hi = tau_max if tau_max is not None else TAU_MAX[measure]
    runs = [(hi, blocks(hi), timer(hi))]
    if runs[0][2] > seconds_per_frame:
        return {
            "tau": hi,
            "seconds": runs[0][2],
            "predicted_seconds": runs[0][2],
            "reachable": False,
            "runs": runs,
        }
    b0 = blocks(0.0)

    def smallest_tau(max_blocks):
        """Smallest tau (by bisection) with at most `max_blocks` flagged blocks."""
        if b0 <= max_blocks:
            return 0.0
        lo, up = 0.0, hi
        for _ in range(30):
            mid = 0.5 * (lo + up)
            lo, up = (lo, mid) if blocks(mid) <= max_blocks else (mid, up)
        return up

    if b0 > runs[0][1]:
        mid = smallest_tau(0.5 * (runs[0][1] + b0))
        runs.append((mid, blocks(mid), timer(mid)))
    for _ in range(rounds):
        b = np.array([r[1] for r in runs], float)
        t = np.array([r[2] for r in runs], float)
        if np.ptp(b) > 0:
            slope, icpt = np.polyfit(b, t, 1)
            slope = max(slope, 1e-12)
        else:
            slope, icpt = 1e-12, t.mean()
        tau = smallest_tau((seconds_per_frame - icpt) / slope)
        if any(r[0] == tau for r in runs):  # measured already
            break
        runs.append((tau, blocks(tau), timer(tau)))
        if runs[-1][2] <= seconds_per_frame:
            break
    # the smallest measured threshold within the budget (the floor is, so there is one)
    best = min((r for r in runs if r[2] <= seconds_per_frame), key=lambda r: r[0])
    return {
        "tau": best[0],
        "seconds": best[2],
        "predicted_seconds": float(icpt + slope * best[1]),
        "reachable": True,
        "runs": runs,
    }
