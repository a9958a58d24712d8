"""Samples -> pixels: camera rays through the tile path, shaded, box-filtered, counted and timed.

This module owns turning image-plane sample positions into pixels: camera rays through the screen-tile fast
path, shading, the box filter, ray counts by kind, and compile/run timing (SPEC section 5). Sampling
*patterns* (grid, jittered, adaptive) live with the sampling methods; this module knows nothing of them, nor
of metrics.
"""

from __future__ import annotations

import time
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxss.render._color import display
from jaxss.render._compile import DeviceScene
from jaxss.render._devices import active, camera_units, computed_blocks, local, over_units
from jaxss.render._effects import Effects
from jaxss.render._prepare import Prepared, bin_camera
from jaxss.render._result import RAY_KINDS, RenderResult
from jaxss.render._shading import ShadeConfig
from jaxss.render._tree import shade
from jaxss.trace import (
    RAYS_PER_BLOCK,
    CameraFrame,
    CameraTiles,
    camera_closest_hit,
    image_blocks,
    mask_hits,
    ray_directions,
    real_dtype,
    status_or,
)


def shade_camera_blocks(dev, tiles, frame, xy, block_tile, keep, effects, config, block_valid=None, groups=None):
    """Camera rays through `xy`, traced on the tile path and shaded (call inside `jit`).

    Args:
        dev: the scene's device arrays (`DeviceScene`).
        tiles: the camera's `CameraTiles`.
        frame: the camera's `CameraFrame`.
        xy: [B, R, 2] image-plane positions in pixels, block b inside tile `block_tile[b]`.
        block_tile: [B] the tile of each block.
        keep: [B, R] bool; rays where it is False are computed (fixed shapes) but treated as misses, so they
            spawn no shadow or secondary rays.
        effects: the static `Effects`.
        config: static `ShadeConfig` (with ``texture_footprint`` > 0, textures are filtered over that footprint).
        block_valid: optional [B] bool; padding blocks (False) get no work items.
        groups: optional (group_tile, group_block, ray_tile) for blocks whose rays lie in several tiles
            (`jaxss.trace.camera_closest_hit`).

    Returns:
        The flat `ShadeResult` over B * R rays.
    """
    hit = camera_closest_hit(dev.geom, tiles, frame, xy, block_tile, block_valid=block_valid, groups=groups)
    hit = jax.lax.optimization_barrier(hit)  # the hit record once, not re-fused into each consumer
    hit = mask_hits(hit, keep)
    flat = lambda x: x.reshape((-1,) + x.shape[2:])  # noqa: E731
    d = ray_directions(frame, xy).reshape(-1, 3)
    o = jnp.broadcast_to(frame.origin, d.shape)
    diff = None
    if config.texture_footprint > 0 and effects.textures:  # ray differentials: the rays a footprint away
        f = config.texture_footprint
        diff = tuple(ray_directions(frame, xy + jnp.asarray(s, xy.dtype)).reshape(-1, 3) for s in ((f, 0), (0, f)))
    return shade(dev, effects, o, d, jax.tree.map(flat, hit), config, diff)


@partial(jax.jit, static_argnames=("effects", "config"))
def shade_blocks(dev, tiles, frame, xy, block_tile, pixel, *, effects: Effects, config: ShadeConfig):
    """The per-block program of `trace_blocks`: camera rays shaded, before any per-pixel sum.

    Args:
        dev, tiles, frame, xy, block_tile: as for `shade_camera_blocks` (xy [B, 64, 2], block_tile [B]).
        pixel: [B, 64] the pixel of each sample, -1 outside the image (those rays spawn nothing).
        effects, config: static, as for `shade_camera_blocks`.

    Returns:
        (rgb [B * 64, 3] linear, status [B * 64], `RayCounts` over the blocks).
    """
    res = shade_camera_blocks(dev, tiles, frame, xy, block_tile, pixel >= 0, effects, config)
    return res.rgb, res.status, res.counts


@partial(jax.jit, static_argnames=("n_pixels",))
def pixel_sums(rgb, status, counts, pixel, *, n_pixels: int):
    """The per-pixel program of `trace_blocks`: the samples of `shade_blocks` summed per pixel.

    Args:
        rgb, status, counts: `shade_blocks`'s outputs.
        pixel: [B, 64] the pixel of each sample, -1 for samples neither summed nor counted.
        n_pixels: static W * H.

    Returns:
        (sums [n_pixels, 3] of linear RGB, sample counts [n_pixels], `RayCounts` with the camera rays counted,
        OR of `Status` bits).
    """
    pix = pixel.reshape(-1)
    keep = pix >= 0
    idx = jnp.where(keep, pix, n_pixels)
    sums = jnp.zeros((n_pixels + 1, 3), rgb.dtype).at[idx].add(rgb)[:n_pixels]
    n_samples = jnp.zeros((n_pixels + 1,), jnp.int32).at[idx].add(1)[:n_pixels]
    rays = counts._replace(primary=jnp.sum(keep, dtype=jnp.int32))
    return sums, n_samples, rays, status_or(jnp.where(keep, status, 0))


def trace_units(dev, tiles, frame, work: list, pixel, *, effects, config, n_pixels: int, mesh=None):
    """Shade work units of camera samples on their devices (`shade_blocks`), then sum them per pixel.

    Args:
        dev, tiles, frame: the scene data and camera, replicated on `mesh`.
        work: the units of (xy, block_tile, pixel) blocks (`jaxss.render.units`).
        pixel: all the units' pixel ids in block order [B, 64], on the first device.
        effects, config: static, as for `shade_camera_blocks`.
        n_pixels: static W * H.
        mesh: the device mesh the units lie on; None: one device.

    Returns:
        As `trace_blocks`, on the first device; the same bits on any number of devices (`over_units`).
    """
    rgb, status, counts = over_units(shade_blocks, mesh, (dev, tiles, frame), work, effects=effects, config=config)
    return pixel_sums(rgb, status, counts, pixel, n_pixels=n_pixels)


def trace_blocks(
    dev: DeviceScene,
    tiles: CameraTiles,
    frame: CameraFrame,
    xy,
    block_tile,
    pixel,
    *,
    effects: Effects,
    config: ShadeConfig,
    n_pixels: int,
):
    """Shade blocks of camera samples and sum them per pixel, on one device: `shade_blocks`, then `pixel_sums`.

    Args:
        dev, tiles, frame, xy, block_tile: as for `shade_camera_blocks` (xy [B, 64, 2], block_tile [B]).
        pixel: [B, 64] the pixel (y * W + x) of each sample, or -1 for positions outside the image: those
            are traced (fixed shapes) but neither shaded further, summed nor counted.
        effects, config: static, as for `shade_camera_blocks`.
        n_pixels: static W * H.

    Returns:
        (sums [n_pixels, 3] of linear RGB, sample counts [n_pixels], `RayCounts`, OR of `Status` bits).
    """
    rgb, status, counts = shade_blocks(dev, tiles, frame, xy, block_tile, pixel, effects=effects, config=config)
    return pixel_sums(rgb, status, counts, pixel, n_pixels=n_pixels)


def time_runs(fn, repeats: int):
    """Call `fn` once (warm-up, compile), then `repeats` timed times, waiting for device results each time.

    Args:
        fn: a function of no arguments returning device arrays (any pytree).
        repeats: timed calls after the warm-up (0: warm-up only).

    Returns:
        (the last call's output, list of seconds of each timed call).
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


class SampleFrames:
    """The compiled sample passes of one sampler on one scene: `frame()` renders one timed frame.

    Made by `sample_frames` (which compiles the program); `render_samples` times it. A frame first bins the
    camera again (`jaxss.render.bin_camera`: what changes when the camera moves), then traces every sample.

    Attributes:
        compile_seconds: the compile of the program.
        n_samples: samples per pixel.
        chunk: samples per pixel traced by one call.
    """

    def __init__(self, prep, offsets, n_samples, config, samples_per_call, progress):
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

        self.prep, self.n_samples, self.progress = prep, s, progress
        self.chunk = chunk = max(1, min(samples_per_call, s))
        self.starts = list(range(0, s, chunk))

        def group(i0):
            idx = np.arange(i0, i0 + chunk)
            nr = int(min(chunk, s - i0))
            idx = np.where(idx < s, idx, i0)  # pad the last group with repeats of its first sample, masked below
            xy, bt, pix = image_blocks(w, h, offsets_fn(idx))
            if nr < chunk:
                which = np.tile(np.arange(chunk), bt.shape[0] // chunk)
                pix = np.where((which < nr)[:, None], pix, -1)
            return camera_units(xy, bt, pix, prep.unit_blocks, prep.mesh)  # work units on the devices

        self.group = group
        self.kw = dict(effects=prep.effects, config=config, n_pixels=w * h, mesh=prep.mesh)
        # Sample positions are inputs, prepared outside the timed frame; beyond 64 spp they are made on the fly
        # (references), which bounds memory.
        self.cached = {i0: group(i0) for i0 in self.starts} if s <= 64 else None
        self.frames = 0
        t0 = time.perf_counter()
        work0, pix0 = group(0)
        one = work0[0][1]  # every unit has this shape, on every device
        rep = (prep.dev, prep.tiles, prep.frame)
        rep = rep if active(prep.mesh) is None else local(rep, 0, prep.mesh)
        sk = dict(effects=prep.effects, config=config)
        shade_blocks.lower(*rep, *one, **sk).compile()
        shaded = jax.eval_shape(partial(shade_blocks, **sk), *rep, *one)
        nu = len(work0)  # the per-pixel program sees every unit's outputs at once
        grow = lambda x: jax.ShapeDtypeStruct((x.shape[0] * nu,) + x.shape[1:] if x.shape else (), x.dtype)  # noqa: E731
        pixel_sums.lower(*jax.tree.map(grow, shaded), pix0, n_pixels=w * h).compile()
        self.compile_seconds = time.perf_counter() - t0
        # camera lanes per frame, padding included (padding-only units are not computed)
        self.lanes = computed_blocks(work0) * RAYS_PER_BLOCK * len(self.starts)
        self.bin_seconds: list[float] = []

    def frame(self):
        """One frame: the camera binned again, every sample traced; returns the per-call device outputs."""
        t = time.perf_counter()
        p = bin_camera(self.prep)
        self.bin_seconds.append(time.perf_counter() - t)
        outs = []
        for i0 in self.starts:
            work, pix = self.cached[i0] if self.cached is not None else self.group(i0)
            outs.append(trace_units(p.dev, p.tiles, p.frame, work, pix, **self.kw))
            if self.progress is not None and self.frames == 0:
                jax.block_until_ready(outs[-1])
                self.progress(min(i0 + self.chunk, self.n_samples), self.n_samples)
        self.frames += 1
        return outs

    def result(self, outs, times) -> RenderResult:
        """The `RenderResult` of a frame's outputs `outs`, with `times` the timed frames' seconds."""
        w, h, s = self.prep.width, self.prep.height, self.n_samples
        sums = sum(o[0] for o in outs)
        cnt = sum(o[1] for o in outs)
        lin = np.asarray(sums / jnp.maximum(cnt, 1)[:, None]).reshape(h, w, 3)
        rays = {k: int(sum(int(getattr(o[2], k)) for o in outs)) for k in RAY_KINDS}
        dropped = int(sum(int(o[2].dropped) for o in outs))
        dropped_w = float(sum(float(o[2].dropped_weight) for o in outs))
        tests = int(round(sum(float(o[2].shadow_tests) for o in outs)))
        slots = int(round(sum(float(o[2].bvh_slots) for o in outs)))
        rays["total"] = sum(rays.values())
        status = 0
        for o in outs:
            status |= int(o[3])
        img = np.asarray(display(jnp.asarray(lin)))
        run_s = float(np.median(times)) if times else float("nan")
        timed_bins = self.bin_seconds[-len(times) :] if times else []
        bin_s = float(np.median(timed_bins)) if timed_bins else float("nan")
        return RenderResult(
            method={},
            linear=lin,
            image=img,
            rays=rays,
            rays_per_pixel=rays["primary"] / (w * h),
            density=np.full((h, w), s, np.int32),
            compile_seconds=self.compile_seconds,
            run_seconds=run_s,
            run_seconds_all=times,
            stage_seconds={"binning": bin_s, "frame": run_s, "static_camera": run_s - bin_s},
            status=status,
            extra={
                "samples_per_call": self.chunk,
                "dropped_branches": dropped,
                # the dropped branches' throughput per camera ray: at most this share of the radiance is missing
                "dropped_weight_per_ray": dropped_w / max(rays["primary"], 1),
                # camera-ray lanes, shadow-bundle ray-triangle tests and BVH query slots computed per frame
                "lanes": {"camera": self.lanes, "shadow_tests": tests, "bvh_slots": slots},
            },
        )


def sample_frames(
    prep: Prepared,
    offsets,
    *,
    n_samples: int | None = None,
    config: ShadeConfig = ShadeConfig(),
    samples_per_call: int = 4,
    progress=None,
) -> SampleFrames:
    """Compile the sample passes of `render_samples` and return them as `SampleFrames`.

    Args:
        prep, offsets, n_samples, config, samples_per_call, progress: as for `render_samples`.

    Returns:
        The `SampleFrames`; its ``frame()`` renders one frame, binning included.

    Raises:
        ValueError: `offsets` is a function and `n_samples` is missing.
    """
    return SampleFrames(prep, offsets, n_samples, config, samples_per_call, progress)


def render_samples(
    prep: Prepared,
    offsets,
    *,
    n_samples: int | None = None,
    config: ShadeConfig = ShadeConfig(),
    samples_per_call: int = 4,
    repeats: int = 1,
    progress=None,
) -> RenderResult:
    """Render with `n_samples` samples per pixel and a box filter (the mean of the samples).

    Samples are traced `samples_per_call` at a time through one compiled program, which bounds memory.
    Timing: the first pass over all samples is compile + warm-up; then `repeats` timed passes, median reported.
    Each pass bins the camera again first (`bin_camera`), so frame times include what a moving camera costs;
    ``stage_seconds`` has ``binning``, ``frame`` and the ``static_camera`` time (frame less binning).

    Args:
        prep: the prepared scene.
        offsets: sub-pixel positions in [0, 1)^2: an array [S, 2] shared by all pixels, an array [H * W, S, 2]
            per pixel, or a function of an index array [k] of sample numbers returning either form for those
            samples (so large sample counts never hold all positions at once; then `n_samples` is required).
        n_samples: S, when `offsets` is a function.
        config: static shading settings.
        samples_per_call: samples per pixel traced by one call of the compiled program.
        repeats: timed passes after the warm-up (0: none; `run_seconds` is then NaN).
        progress: ``progress(samples_done, samples)`` is called after each call of the warm-up pass (for long
            renders such as references); None: silent.

    Returns:
        A `RenderResult` with ``method={}`` (the sampling methods fill it in), density S everywhere, and the
        camera lanes computed per frame (padding included) in ``extra["lanes"]``.

    Raises:
        ValueError: `offsets` is a function and `n_samples` is missing.
    """
    frames = sample_frames(
        prep, offsets, n_samples=n_samples, config=config, samples_per_call=samples_per_call, progress=progress
    )
    outs, times = time_runs(frames.frame, repeats)
    return frames.result(outs, times)
