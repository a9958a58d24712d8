"""Sample patterns: the n x n grid and the keyed jittered (stratified) pattern, on the host and on the device.

Jittered samples are keyed by (seed, pixel, sample index) through a counter-based hash, so a sample's position
does not depend on the order in which samples are generated or traced. `hash_uniform` (NumPy) and
`hash_uniform_device` (jax.numpy, for patterns made inside jitted stages) agree bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, UInt32

from jaxss.sampling._params import ParamError, perfect_square

# The sample counts each pattern supports (checked by the method schemas and by the patterns themselves).
check_grid_spp = perfect_square(1, 64, "the grid")
check_jittered_spp = perfect_square(1, 1024, "jittered sampling")


def _mix32(x: np.ndarray | np.integer) -> np.ndarray | np.integer:
    """A 32-bit integer finaliser (lowbias32): a bijection with good avalanche."""
    x = x.astype(np.uint32)
    x ^= x >> np.uint32(16)
    x *= np.uint32(0x7FEB352D)
    x ^= x >> np.uint32(15)
    x *= np.uint32(0x846CA68B)
    x ^= x >> np.uint32(16)
    return x


def hash_uniform(seed: int, pixel: np.ndarray, index: np.ndarray, dim: int) -> np.ndarray:
    """Uniform floats in [0, 1) keyed by (seed, pixel, index, dim), on the host.

    Args:
        seed: the jitter seed (any int; its low 32 bits count).
        pixel: pixel numbers y * W + x, broadcast against `index`.
        index: sample indices.
        dim: 0 for x, 1 for y.

    Returns:
        float32 values in [0, 1) on a 2**-24 lattice (exact in float32), the broadcast shape.
    """
    with np.errstate(over="ignore"):
        h = _mix32(np.uint32(seed & 0xFFFFFFFF) ^ np.uint32(0x9E3779B9 * (dim + 1) & 0xFFFFFFFF))
        h = _mix32(h ^ np.asarray(pixel, np.uint32))
        h = _mix32(h ^ np.asarray(index, np.uint32) * np.uint32(0x85EBCA6B))
    # 24 bits -> exactly representable float32 in [0, 1)
    return ((h >> np.uint32(8)).astype(np.float64) * (1.0 / (1 << 24))).astype(np.float32)


def _mix32_device(x):
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def hash_uniform_device(seed: int | UInt32[Array, ""], pixel, index, dim: int):
    """The device twin of `hash_uniform`, bit for bit (usable inside `jit`; `dim` static).

    Args:
        seed: the jitter seed: a Python int, or a traced uint32 scalar (its low 32 bits), so one compiled
            program serves every seed.
        pixel: int array of pixel numbers, broadcast against `index`.
        index: int array of sample indices.
        dim: 0 for x, 1 for y.

    Returns:
        float32 values in [0, 1), the broadcast shape.
    """
    s = jnp.uint32(seed & 0xFFFFFFFF) if isinstance(seed, int) else jnp.asarray(seed).astype(jnp.uint32)
    h = _mix32_device(s ^ jnp.uint32((0x9E3779B9 * (dim + 1)) & 0xFFFFFFFF))
    h = _mix32_device(h ^ pixel.astype(jnp.uint32))
    h = _mix32_device(h ^ (index.astype(jnp.uint32) * jnp.uint32(0x85EBCA6B)))
    return (h >> 8).astype(jnp.float32) * jnp.float32(1.0 / (1 << 24))


def grid_offsets(spp: int) -> Float[np.ndarray, "S 2"]:
    """Sub-pixel positions of the n x n grid (spp = n * n): ((i + 0.5) / n, (j + 0.5) / n), row-major in j.

    Args:
        spp: samples per pixel, a perfect square from 1 to 64.

    Returns:
        [spp, 2] offsets in (0, 1)^2, float64.

    Raises:
        ParamError: `spp` is not a perfect square from 1 to 64 (the message starts with ``spp``).
    """
    problem = check_grid_spp(spp)
    if problem:
        raise ParamError("spp", problem)
    n = int(round(np.sqrt(spp)))
    c = (np.arange(n) + 0.5) / n
    jj, ii = np.meshgrid(c, c, indexing="ij")
    return np.stack([ii.ravel(), jj.ravel()], -1)


def jittered_offsets(width: int, height: int, spp: int, seed: int) -> Callable[[np.ndarray], Array]:
    """The jittered pattern as a function of sample indices: one uniform sample per stratum of the n x n grid.

    Sample index s lies in stratum (s % n, s // n) (spp = n * n), at a position keyed by (seed, pixel, s).

    Args:
        width, height: the image size in pixels.
        spp: samples per pixel, a perfect square from 1 to 1024.
        seed: the jitter seed.

    Returns:
        A function of sample indices [k] returning per-pixel offsets [H * W, k, 2] in [0, 1)^2 (float32), the
        form `jaxss.render.render_samples` takes.

    Raises:
        ParamError: `spp` is not a perfect square from 1 to 1024.
    """
    problem = check_jittered_spp(spp)
    if problem:
        raise ParamError("spp", problem)
    n = int(round(np.sqrt(spp)))
    pixels = np.arange(width * height, dtype=np.uint32)[:, None]

    def offsets(idx):
        idx = np.asarray(idx, np.uint32)[None, :]
        u = hash_uniform(seed, pixels, idx, 0)
        v = hash_uniform(seed, pixels, idx, 1)
        i = (idx % n).astype(np.float32)
        j = (idx // n).astype(np.float32)
        return np.stack([(i + u) / n, (j + v) / n], axis=-1)

    return offsets
