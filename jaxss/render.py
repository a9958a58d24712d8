"""Rendering images from samples: the uniform grid, ray records and timing.

This module owns turning image-plane sample positions into pixels: camera rays through the tile fast path,
shading, the box filter, ray counts by kind, and compile/run timing (SPEC section 5). Sampling *patterns*
beyond the uniform grid live with the sampling methods; this module knows nothing of metrics.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxss.camera import CameraFrame, camera_frame, ray_directions
from jaxss.camera_tiles import CameraTiles, TileStats, build_camera_tiles, camera_closest_hit, image_blocks
from jaxss.color import display
from jaxss.compile import DeviceScene, Effects, HostScene, compile_scene
from jaxss.precision import real_dtype
from jaxss.scene import Scene, SceneError
from jaxss.shading import ShadeConfig, shade
from jaxss.tracer import TraceConfig, bucket, mask_hits


class Prepared(NamedTuple):
    """A scene made ready for one camera and resolution (host work done once)."""

    scene: Scene
    dev: DeviceScene
    effects: Effects
    host: HostScene
    tiles: CameraTiles
    tile_stats: TileStats
    tile_start: np.ndarray  # host copy, for capacity planning
    frame: CameraFrame
    width: int
    height: int


def prepare(scene: Scene, width: int, height: int, trace: TraceConfig = TraceConfig()) -> Prepared:
    if not (isinstance(width, int) and isinstance(height, int)) or width <= 0 or height <= 0:
        raise ValueError(f"resolution: width and height must be positive integers, got {width} x {height}")
    if scene.n_triangles == 0:
        raise SceneError(f"{scene.source or scene.name}: the scene is empty (no triangles): nothing to render")
    dev, effects, host = compile_scene(scene, trace)
    tiles, stats = build_camera_tiles(host.vertices, host.faces, scene.camera, width, height)
    return Prepared(
        scene,
        dev,
        effects,
        host,
        tiles,
        stats,
        np.asarray(tiles.tile_start),
        camera_frame(scene.camera, width, height),
        width,
        height,
    )


def grid_offsets(spp: int) -> np.ndarray:
    """Sub-pixel positions of the n x n grid (spp = n * n): ((i + 0.5) / n, (j + 0.5) / n), row-major in j."""
    n = int(round(np.sqrt(spp)))
    if n < 1 or n * n != spp:
        raise ValueError(f"spp: the grid needs a perfect square (1, 4, 9, 16, ...), got {spp}")
    if n > 8:
        raise ValueError(f"spp: the grid supports 1 to 64 samples per pixel, got {spp}")
    c = (np.arange(n) + 0.5) / n
    jj, ii = np.meshgrid(c, c, indexing="ij")
    return np.stack([ii.ravel(), jj.ravel()], -1)


def shade_camera_blocks(dev, tiles, frame, xy, block_tile, keep, effects, pair_capacity, config, block_valid=None):
    """Camera rays through `xy` [B, R, 2] (block b in tile `block_tile[b]`), traced on the tile path and shaded.

    Rays where `keep` [B, R] is False are computed (fixed shapes) but treated as misses, so they spawn no
    shadow or secondary rays. Returns the flat `ShadeResult` over B * R rays. Call inside `jit`.
    """
    hit = camera_closest_hit(dev.geom, tiles, frame, xy, block_tile, pair_capacity, block_valid=block_valid)
    hit = mask_hits(hit, keep)
    flat = lambda x: x.reshape((-1,) + x.shape[2:])  # noqa: E731
    d = ray_directions(frame, xy).reshape(-1, 3)
    o = jnp.broadcast_to(frame.origin, d.shape)
    return shade(dev, effects, o, d, jax.tree.map(flat, hit), config)


@partial(jax.jit, static_argnames=("effects", "pair_capacity", "config", "n_pixels"))
def trace_blocks(
    dev: DeviceScene,
    tiles: CameraTiles,
    frame: CameraFrame,
    xy,
    block_tile,
    pixel,
    *,
    effects: Effects,
    pair_capacity: int,
    config: ShadeConfig,
    n_pixels: int,
):
    """Shade blocks of camera samples and sum them per pixel.

    Returns (sums [n_pixels, 3] of linear RGB, sample counts [n_pixels], RayCounts, status OR). Samples
    whose `pixel` is -1 are traced but not summed (nor counted).
    """
    # clamped positions outside the image get no secondary or shadow rays
    res = shade_camera_blocks(dev, tiles, frame, xy, block_tile, pixel >= 0, effects, pair_capacity, config)
    pix = pixel.reshape(-1)
    keep = pix >= 0
    idx = jnp.where(keep, pix, n_pixels)
    sums = jnp.zeros((n_pixels + 1, 3), res.rgb.dtype).at[idx].add(res.rgb)[:n_pixels]
    counts = jnp.zeros((n_pixels + 1,), jnp.int32).at[idx].add(1)[:n_pixels]
    n_valid = jnp.sum(keep, dtype=jnp.int32)
    rays = res.counts._replace(primary=n_valid)
    status = jnp.max(jnp.where(keep, res.status, 0))
    return sums, counts, rays, status


@dataclass
class RenderResult:
    """A rendered image and its record."""

    linear: np.ndarray  # [H, W, 3] linear RGB
    image: np.ndarray  # [H, W, 3] display (sRGB-encoded, clipped) in [0, 1]
    rays: dict  # rays traced by kind: primary, shadow, reflection, refraction, total
    rays_per_pixel: float
    compile_seconds: float
    run_seconds: float  # median over repeats
    run_seconds_all: list = field(default_factory=list)
    status: int = 0
    extra: dict = field(default_factory=dict)


def time_runs(fn, repeats: int):
    """Call `fn` once (warm-up, compile), then `repeats` timed times, waiting for device results each time.

    Returns (last output, list of seconds per timed call).
    """
    out = fn()
    jax.block_until_ready(out)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        jax.block_until_ready(out)
        times.append(time.perf_counter() - t0)
    return out, times


def render_samples(
    prep: Prepared,
    offsets,
    *,
    n_samples: int | None = None,
    config: ShadeConfig = ShadeConfig(),
    samples_per_call: int = 4,
    repeats: int = 1,
) -> RenderResult:
    """Render with `n_samples` samples per pixel, box filter (the mean of the samples).

    `offsets` gives the sub-pixel positions in [0, 1)^2: an array [S, 2] shared by all pixels, an array
    [H * W, S, 2] per pixel, or a function of an index array [k] of sample numbers returning either form for
    those samples (so large sample counts never hold all positions at once; then `n_samples` is required).
    Samples are traced `samples_per_call` at a time through one compiled program, which bounds memory.
    Timing: the first pass over all samples is compile + warm-up; then `repeats` timed passes, median reported.
    """
    w, h = prep.width, prep.height
    if callable(offsets):
        if n_samples is None:
            raise ValueError("n_samples: required when offsets is a function")
        offsets_fn = offsets
        s = int(n_samples)
    else:
        arr = np.asarray(offsets, real_dtype())
        s = arr.shape[-2] if arr.ndim == 3 else arr.reshape(-1, 2).shape[0]

        def offsets_fn(idx):
            return arr[:, idx] if arr.ndim == 3 else arr.reshape(-1, 2)[idx]

    chunk = max(1, min(samples_per_call, s))
    starts = list(range(0, s, chunk))

    def group(i0):
        idx = np.arange(i0, i0 + chunk)
        nr = int(min(chunk, s - i0))
        idx = np.where(idx < s, idx, i0)  # pad the last group with repeats of its first sample, masked below
        xy, bt, pix = image_blocks(w, h, offsets_fn(idx))
        if nr < chunk:
            which = np.tile(np.arange(chunk), bt.shape[0] // chunk)
            pix = np.where((which < nr)[:, None], pix, -1)
        return xy, bt, pix

    # Every group has the same tiles, so the same pair count: one capacity for all calls.
    _, bt0_np, _ = image_blocks(w, h, np.zeros((chunk, 2), real_dtype()))
    cap = bucket(max(int((prep.tile_start[bt0_np + 1] - prep.tile_start[bt0_np]).sum()), 1))
    kw = dict(effects=prep.effects, pair_capacity=cap, config=config, n_pixels=w * h)

    # Sample positions are inputs, prepared outside the timed frame; beyond 64 spp they are made on the fly
    # (references), which bounds memory.
    cached = {i0: tuple(jnp.asarray(a) for a in group(i0)) for i0 in starts} if s <= 64 else None

    def run_all():
        outs = []
        for i0 in starts:
            xy, bt, pix = cached[i0] if cached is not None else group(i0)
            outs.append(trace_blocks(prep.dev, prep.tiles, prep.frame, xy, bt, pix, **kw))
        return outs

    t0 = time.perf_counter()
    xy0, bt0, pix0 = group(0)
    trace_blocks.lower(prep.dev, prep.tiles, prep.frame, xy0, bt0, pix0, **kw).compile()
    compile_s = time.perf_counter() - t0
    outs, times = time_runs(run_all, repeats)
    sums = sum(o[0] for o in outs)
    cnt = sum(o[1] for o in outs)
    lin = np.asarray(sums / jnp.maximum(cnt, 1)[:, None]).reshape(h, w, 3)
    rays = {k: int(sum(int(getattr(o[2], k)) for o in outs)) for k in ("primary", "shadow", "reflection", "refraction")}
    rays["total"] = sum(rays.values())
    status = 0
    for o in outs:
        status |= int(o[3])
    img = np.asarray(display(jnp.asarray(lin)))
    return RenderResult(
        linear=lin,
        image=img,
        rays=rays,
        rays_per_pixel=rays["primary"] / (w * h),
        compile_seconds=compile_s,
        run_seconds=float(np.median(times)) if times else float("nan"),
        run_seconds_all=times,
        status=status,
        extra={"pair_capacity": cap, "samples_per_call": chunk},
    )


def render_grid(prep: Prepared, spp: int, **kw) -> RenderResult:
    """The uniform n x n grid with a box filter (SPEC section 4.1)."""
    return render_samples(prep, grid_offsets(spp), **kw)
