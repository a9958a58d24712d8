"""Sampling methods behind one registry: `grid`, `jittered`, `reference` and `sas` (SPEC section 4).

This module owns sample positions and the method registry; it knows nothing of metrics. Every method takes a
`Prepared` scene and its parameters and returns a `MethodResult`: the image (linear and display), the rays it
traced (per kind, per pixel) and its times.

Jittered samples are keyed by (seed, pixel, sample index) through a counter-based hash, so a sample's position
does not depend on the order in which samples are generated or traced.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jaxss import atomic
from jaxss.render import Prepared, RenderResult, grid_offsets, render_samples

REFERENCE_SPP = 256
# The reference's jitter seed, apart from the seeds methods use (0, 1, ...), so that no method's samples are
# the reference's own samples (jittered 16 spp with seed 0 would otherwise share hash values with it).
REFERENCE_SEED = 0x5EED


def _mix32(x: np.ndarray) -> np.ndarray:
    """A 32-bit integer finaliser (lowbias32): a bijection with good avalanche."""
    x = x.astype(np.uint32)
    x ^= x >> np.uint32(16)
    x *= np.uint32(0x7FEB352D)
    x ^= x >> np.uint32(15)
    x *= np.uint32(0x846CA68B)
    x ^= x >> np.uint32(16)
    return x


def hash_uniform(seed: int, pixel: np.ndarray, index: np.ndarray, dim: int) -> np.ndarray:
    """Uniform floats in [0, 1) keyed by (seed, pixel, index, dim); broadcasts pixel against index."""
    with np.errstate(over="ignore"):
        h = _mix32(np.uint32(seed & 0xFFFFFFFF) ^ np.uint32(0x9E3779B9 * (dim + 1) & 0xFFFFFFFF))
        h = _mix32(h ^ np.asarray(pixel, np.uint32))
        h = _mix32(h ^ np.asarray(index, np.uint32) * np.uint32(0x85EBCA6B))
    # 24 bits -> exactly representable float32 in [0, 1)
    return ((h >> np.uint32(8)).astype(np.float64) * (1.0 / (1 << 24))).astype(np.float32)


def jittered_offsets(width: int, height: int, spp: int, seed: int):
    """A function of sample indices [k] -> per-pixel offsets [H * W, k, 2]: one uniform sample per stratum.

    Sample index s lies in stratum (s % n, s // n) of the n x n grid (spp = n * n).
    """
    n = int(round(np.sqrt(spp)))
    if n < 1 or n * n != spp or n > 16:
        raise ValueError(f"spp: jittered sampling needs a perfect square from 1 to 256, got {spp}")
    pixels = np.arange(width * height, dtype=np.uint32)[:, None]

    def offsets(idx):
        idx = np.asarray(idx, np.uint32)[None, :]
        u = hash_uniform(seed, pixels, idx, 0)
        v = hash_uniform(seed, pixels, idx, 1)
        i = (idx % n).astype(np.float32)
        j = (idx // n).astype(np.float32)
        return np.stack([(i + u) / n, (j + v) / n], axis=-1)

    return offsets


@dataclass
class MethodResult:
    """What every sampling method returns."""

    method: dict  # name and parameters
    linear: np.ndarray  # [H, W, 3]
    image: np.ndarray  # [H, W, 3] display
    rays: dict  # by kind, plus total
    rays_per_pixel: float  # primary (camera) rays per pixel
    density: np.ndarray  # [H, W] camera rays per pixel
    compile_seconds: float
    run_seconds: float  # median time per frame
    stage_seconds: dict = field(default_factory=dict)  # median per stage
    maps: dict = field(default_factory=dict)  # e.g. SAS flag masks
    extra: dict = field(default_factory=dict)
    status: int = 0


def _from_render(method: dict, r: RenderResult, spp: int) -> MethodResult:
    h, w = r.image.shape[:2]
    return MethodResult(
        method=method,
        linear=r.linear,
        image=r.image,
        rays=r.rays,
        rays_per_pixel=r.rays_per_pixel,
        density=np.full((h, w), spp, np.int32),
        compile_seconds=r.compile_seconds,
        run_seconds=r.run_seconds,
        stage_seconds={"frame": r.run_seconds},
        extra=r.extra,
        status=r.status,
    )


def render_grid_method(prep: Prepared, spp: int = 1, repeats: int = 5, **_) -> MethodResult:
    r = render_samples(prep, grid_offsets(spp), repeats=repeats)
    return _from_render({"name": "grid", "spp": spp}, r, spp)


def render_jittered_method(prep: Prepared, spp: int = 16, seed: int = 0, repeats: int = 5, **_) -> MethodResult:
    fn = jittered_offsets(prep.width, prep.height, spp, seed)
    r = render_samples(prep, fn, n_samples=spp, repeats=repeats, samples_per_call=4)
    return _from_render({"name": "jittered", "spp": spp, "seed": seed}, r, spp)


def render_sas_method(prep: Prepared, repeats: int = 5, **params) -> MethodResult:
    from jaxss.sas import render_sas

    return render_sas(prep, repeats=repeats, **params)


METHODS = {
    "grid": render_grid_method,
    "jittered": render_jittered_method,
    "sas": render_sas_method,
}


def render_method(prep: Prepared, name: str, **params) -> MethodResult:
    """Run the sampling method `name` (see `METHODS`) with its parameters."""
    if name not in METHODS:
        raise ValueError(f"method: unknown method {name!r} (known: {', '.join(METHODS)})")
    return METHODS[name](prep, **params)


# --------------------------------------------------------------------------------------------------------
# references, cached on disk
# --------------------------------------------------------------------------------------------------------


def cache_dir() -> Path:
    """Where references are cached: $JAXSS_CACHE, else ~/.cache/jaxss."""
    return Path(os.environ.get("JAXSS_CACHE", Path.home() / ".cache" / "jaxss"))


def scene_key(prep: Prepared) -> str:
    """A digest of everything that determines the image: geometry, materials, lights, camera, resolution."""
    s = prep.scene
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(prep.host.vertices, np.float64).tobytes())
    h.update(np.ascontiguousarray(prep.host.faces, np.int64).tobytes())
    h.update(repr((s.camera, s.lights, s.ambient, s.background, s.max_depth)).encode())
    for o in s.objects:
        h.update(repr(o.material).encode())
        t = o.material.texture
        if t is not None and t.image is not None:
            h.update(np.ascontiguousarray(t.image).tobytes())
        for a in (o.uvs, o.normals):
            if a is not None:
                h.update(np.ascontiguousarray(a).tobytes())
    h.update(f"{prep.width}x{prep.height}".encode())
    return h.hexdigest()[:16]


def reference(prep: Prepared, spp: int = REFERENCE_SPP, seed: int = REFERENCE_SEED, use_cache: bool = True) -> dict:
    """The scene's reference (jittered, `spp` samples): {'image', 'linear', 'obj', 'path', 'cached'}.

    Cached on disk under `cache_dir()`, keyed by scene digest, resolution and sampler, written atomically.
    `obj` is the pass-1 ObjectID image (pixel centres), used for edge metrics.
    """
    name = f"ref-{prep.scene.name}-{scene_key(prep)}-{prep.width}x{prep.height}-jittered{spp}-seed{seed}.npz"
    path = cache_dir() / "references" / name
    if use_cache and path.exists():
        try:
            with np.load(path) as z:
                return {"image": z["image"], "linear": z["linear"], "obj": z["obj"], "path": path, "cached": True}
        except (OSError, ValueError, KeyError):
            pass  # unreadable cache entry: recompute and replace it
    r = render_jittered_method(prep, spp=spp, seed=seed, repeats=0)
    obj = centre_object_ids(prep)
    if use_cache:
        atomic.write_npz(path, image=r.image.astype(np.float32), linear=r.linear.astype(np.float32), obj=obj)
    return {"image": r.image, "linear": r.linear, "obj": obj, "path": path, "cached": False}


def centre_object_ids(prep: Prepared) -> np.ndarray:
    """ObjectID of the camera ray through every pixel centre, [H, W] (-1 for background)."""
    import jax.numpy as jnp

    from jaxss.camera_tiles import camera_closest_hit, image_blocks
    from jaxss.tracer import bucket

    xy, bt, pix = image_blocks(prep.width, prep.height, np.array([[0.5, 0.5]], np.float32))
    cap = bucket(max(int((prep.tile_start[bt + 1] - prep.tile_start[bt]).sum()), 1))
    hit = camera_closest_hit(prep.dev.geom, prep.tiles, prep.frame, jnp.asarray(xy), jnp.asarray(bt), cap)
    obj = np.full(prep.width * prep.height, -1, np.int32)
    p = pix.ravel()
    keep = p >= 0
    obj[p[keep]] = np.asarray(hit.obj).ravel()[keep]
    return obj.reshape(prep.height, prep.width)
