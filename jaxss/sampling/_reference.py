"""References: the jittered sampler at many samples per pixel, cached on disk, and the pixel-centre ObjectIDs.

A reference is keyed by a digest of everything that determines its image (geometry, materials, lights, camera,
resolution) and by its sampler; it is written atomically, so a cache entry is whole or absent. Its jitter seed
(`REFERENCE_SEED`) is apart from the seeds methods use, so no method shares its samples.
"""

from __future__ import annotations

import hashlib
import os
import sys
import zipfile
from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jaxss.io import atomic, provenance
from jaxss.render import Prepared, ShadeConfig, exact_config
from jaxss.sampling._uniform import render_jittered
from jaxss.trace import camera_closest_hit, image_blocks, status_names

REFERENCE_SPP = 256
# The reference's jitter seed, apart from the seeds methods use (0, 1, ...), so that no method's samples are
# the reference's own samples (jittered 16 spp with seed 0 would otherwise share hash values with it).
REFERENCE_SEED = 0x5EED


class Reference(NamedTuple):
    """A scene's reference image.

    Attributes:
        image: [H, W, 3] display image.
        linear: [H, W, 3] linear RGB.
        obj: [H, W] ObjectID of the pixel-centre camera rays (-1: background), for edge metrics.
        path: the cache file (written or read).
        cached: whether it was read from the cache.
        cache_problem: why an existing cache entry could not be read and was rendered anew (None: no problem).
        status: `jaxss.trace.Status` bits over every ray of the reference (None: read from a cache entry
            written before statuses were stored).
    """

    image: np.ndarray
    linear: np.ndarray
    obj: np.ndarray
    path: Path
    cached: bool
    cache_problem: str | None = None
    status: int | None = 0


def cache_dir() -> Path:
    """The folder references are cached in: ``$JAXSS_CACHE``, else ``~/.cache/jaxss``."""
    return Path(os.environ.get("JAXSS_CACHE", Path.home() / ".cache" / "jaxss"))


def reference_config(prep: Prepared) -> ShadeConfig:
    """The shading settings of references: enough ray-tree streams that no branch is dropped (`exact_config`)."""
    return exact_config(prep.effects)


def scene_key(prep: Prepared) -> str:
    """A digest of everything that determines the image: geometry, materials, lights, camera, resolution, effects,
    and the code and settings that render it.

    The effects include how each light's shadow rays are traced (`Effects.shadow_paths`), so a reference made
    on one shadow path is not read back for another; the digest of the image-making sources
    (`jaxss.io.provenance.source_digest`), the BVH's `TraceConfig` and the reference's `ShadeConfig` are in it
    too, so references made by other code or settings are never read back.

    Args:
        prep: the prepared scene.

    Returns:
        16 hex digits.
    """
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
    h.update(repr(sorted(prep.effects.record().items())).encode())
    # the code and the settings that make the image: a changed tracer, shader or sampler is a new key
    h.update(repr((provenance.source_digest(), prep.host.trace, reference_config(prep))).encode())
    return h.hexdigest()[:16]


def reference(
    prep: Prepared, spp: int = REFERENCE_SPP, seed: int = REFERENCE_SEED, use_cache: bool = True, progress=None
) -> Reference:
    """The scene's reference: the jittered sampler at `spp` samples per pixel, cached on disk.

    An unreadable cache entry is reported on stderr and in `Reference.cache_problem`, then rendered anew and
    replaced.

    Args:
        prep: the prepared scene.
        spp: samples per pixel (a perfect square up to 1024).
        seed: the jitter seed.
        use_cache: read and write the cache under `cache_dir()` (False: always render, write nothing).
        progress: ``progress(samples_done, spp)`` while a reference is rendered (not called for a cached one).

    Returns:
        The `Reference`.
    """
    name = f"ref-{prep.scene.name}-{scene_key(prep)}-{prep.width}x{prep.height}-jittered{spp}-seed{seed}.npz"
    path = cache_dir() / "references" / name
    problem = None
    if use_cache and path.exists():
        try:
            with np.load(path) as z:
                status = int(z["status"]) if "status" in z.files else None
                return Reference(z["image"], z["linear"], z["obj"], path, True, None, status)
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            problem = f"{path}: unreadable cached reference ({type(exc).__name__}: {exc}); rendering it anew"
            print(f"jaxss: warning: {problem}", file=sys.stderr)
    config = reference_config(prep)
    per_call = max(1, 16 // config.max_streams)  # as many ray slots per call as 4 samples of 4 streams
    r = render_jittered(
        prep, spp=spp, seed=seed, repeats=0, progress=progress, config=config, samples_per_call=per_call
    )
    obj = centre_object_ids(prep)
    if use_cache:
        atomic.write_npz(
            path,
            image=r.image.astype(np.float32),
            linear=r.linear.astype(np.float32),
            obj=obj,
            status=np.int32(r.status),
        )
    return Reference(r.image, r.linear, obj, path, False, problem, r.status)


def centre_object_ids(prep: Prepared) -> np.ndarray:
    """The ObjectID of the camera ray through every pixel centre.

    Args:
        prep: the prepared scene.

    Returns:
        [H, W] int32, -1 for background.

    Raises:
        RuntimeError: the query reports a status bit (the camera-tile path sets none, so this is a bug).
    """
    xy, bt, pix = image_blocks(prep.width, prep.height, np.array([[0.5, 0.5]], np.float32))
    hit = camera_closest_hit(prep.dev.geom, prep.tiles, prep.frame, jnp.asarray(xy), jnp.asarray(bt))
    obj = np.full(prep.width * prep.height, -1, np.int32)
    p = pix.ravel()
    keep = p >= 0
    obj[p[keep]] = np.asarray(hit.obj).ravel()[keep]
    status = int(np.bitwise_or.reduce(np.asarray(hit.status).ravel()[keep]))
    if status:  # never a quiet wrong ObjectID
        raise RuntimeError(f"pixel-centre ObjectIDs of {prep.scene.name}: status {status_names(status)}")
    return obj.reshape(prep.height, prep.width)
