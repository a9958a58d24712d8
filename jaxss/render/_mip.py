"""Filtered texture lookups: mip pyramids of image textures (with per-level contrast) and box-filtered checkers.

The host builds the pyramids once (`build_mips`, NumPy) and flattens every level of every image into one
table (`MipTables`); jitted code looks them up for a footprint given in level-0 texels (`mip_lookup`,
`mip_contrast`). Texture coordinates are the `st = uv * tex_scale` of `jaxss.render._textures.texture`, with
its wrapping and half-texel conventions, so a lookup at a footprint of one texel or less equals `texture()`.
`checker_box` is the checker's exact box-filtered value. This module knows nothing of rays, materials or
how the footprint was found.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from jaxss.trace import real_dtype

# Widths are clamped below this (in level-0 texels) so that frexp never sees inf; far above any level count.
_WIDTH_CAP = 2.0**62


class MipTables(NamedTuple):
    """Mip pyramids of K images, flattened (traced device data). N = texels over all levels of all images.

    texels:   [N, 3] linear RGB of every level of every image, each level row-major (row 0 = the image's top)
    contrast: [N] per texel, the largest per-channel range (max - min) of the level-0 texels it covers
              (0 at level 0)
    offset:   [K, L] start of level l of image k in `texels` and `contrast`
    size:     [K, L, 2] (w, h) of level l of image k
    levels:   [K] number of levels of image k (level levels-1 is 1x1); entries l >= levels[k] of `offset`
              and `size` repeat the last level
    """

    texels: Float[Array, "N 3"]
    contrast: Float[Array, " N"]
    offset: Int[Array, "K L"]
    size: Int[Array, "K L 2"]
    levels: Int[Array, " K"]


def _reduce(a: np.ndarray, how: str) -> np.ndarray:
    """One level down: each output texel combines its existing (up to) 2x2 children of `a` [h, w, C].

    how: "mean" (the mean of the children that exist), "min" or "max".
    """
    h, w = a.shape[:2]
    h2, w2 = max(1, -(-h // 2)), max(1, -(-w // 2))
    fill = {"mean": 0.0, "min": np.inf, "max": -np.inf}[how]
    p = np.full((2 * h2, 2 * w2) + a.shape[2:], fill, a.dtype)
    p[:h, :w] = a
    blocks = p.reshape((h2, 2, w2, 2) + a.shape[2:])
    if how == "min":
        return blocks.min(axis=(1, 3))
    if how == "max":
        return blocks.max(axis=(1, 3))
    count = np.zeros((2 * h2, 2 * w2), a.dtype)
    count[:h, :w] = 1.0
    n = count.reshape(h2, 2, w2, 2).sum(axis=(1, 3))
    return blocks.sum(axis=(1, 3)) / n[..., None]


def build_mips(images: np.ndarray, sizes: np.ndarray) -> MipTables:
    """Mip pyramids, with per-texel contrast, of padded images (host side, once per scene).

    Level 0 is each image itself; level l+1 has size (max(1, ceil(w/2)), max(1, ceil(h/2))) and each of its
    texels is the mean of its (up to) 2x2 children at level l: at an odd edge only the children that exist
    are averaged. The contrast of a texel at level l >= 1 is the largest per-channel (max - min) over the
    level-0 texels under it, from min and max pyramids built the same way; at level 0 it is 0.

    Args:
        images: [K, hmax, wmax, 3] linear RGB, image k in its top-left [h, w] corner (as `DeviceScene.images`;
            the dummy [1, 1, 1, 3] of a scene without images works too).
        sizes: [K, 2] (w, h) of each image inside the padded array.

    Returns:
        `MipTables` of jnp arrays, texels and contrast in `jaxss.trace.real_dtype()`.

    Raises:
        ValueError: the shapes do not fit together, or a size is below 1 or beyond the padded array.
    """
    images = np.asarray(images)
    sizes = np.asarray(sizes)
    if images.ndim != 4 or images.shape[-1] != 3 or sizes.shape != (images.shape[0], 2):
        raise ValueError(f"need images [K, h, w, 3] and sizes [K, 2], got {images.shape} and {sizes.shape}")
    if (sizes < 1).any() or (sizes[:, 0] > images.shape[2]).any() or (sizes[:, 1] > images.shape[1]).any():
        raise ValueError(f"image sizes {sizes.tolist()} do not fit the padded array {images.shape}")
    texels, contrast, offsets, dims = [], [], [], []
    start = 0
    for k in range(images.shape[0]):
        w, h = int(sizes[k, 0]), int(sizes[k, 1])
        mean = images[k, :h, :w].astype(np.float64)
        lo = hi = mean
        off, dim = [], []
        while True:
            off.append(start)
            dim.append((mean.shape[1], mean.shape[0]))
            texels.append(mean.reshape(-1, 3))
            contrast.append((hi - lo).max(axis=-1).reshape(-1))
            start += mean.shape[0] * mean.shape[1]
            if mean.shape[:2] == (1, 1):
                break
            mean, lo, hi = _reduce(mean, "mean"), _reduce(lo, "min"), _reduce(hi, "max")
        offsets.append(off)
        dims.append(dim)
    n_levels = np.array([len(o) for o in offsets], np.int32)
    n_max = int(n_levels.max())
    offset = np.array([o + [o[-1]] * (n_max - len(o)) for o in offsets], np.int32)
    size = np.array([d + [d[-1]] * (n_max - len(d)) for d in dims], np.int32)
    dt = real_dtype()
    return MipTables(
        texels=jnp.asarray(np.concatenate(texels).astype(dt)),
        contrast=jnp.asarray(np.concatenate(contrast).astype(dt)),
        offset=jnp.asarray(offset),
        size=jnp.asarray(size),
        levels=jnp.asarray(n_levels),
    )


def _float(x) -> Array:
    x = jnp.asarray(x)
    return x if jnp.issubdtype(x.dtype, jnp.floating) else x.astype(real_dtype())


def _octave(width, dtype):
    """Split max(width, 1) [...] into 2**e * r with e an int32 and r in [1, 2) (exact for powers of two)."""
    w = jnp.asarray(width, dtype)
    w = jnp.where(w > 1, w, jnp.ones_like(w))  # also maps NaN to 1
    w = jnp.where(w < _WIDTH_CAP, w, jnp.full_like(w, _WIDTH_CAP))
    mant, exp = jnp.frexp(w)  # w = mant * 2**exp, mant in [0.5, 1)
    return exp.astype(jnp.int32) - 1, 2 * mant


def _bilinear(mips: MipTables, k, lvl, s, t):
    """Bilinear, wrapping lookup of level `lvl` [...] of image `k` [...] at st = (s, t) [...] -> [..., 3].

    Written in the same operations and order as `texture()`, so level 0 reproduces it (bit for bit on the CPU).
    """
    w_i = mips.size[k, lvl, 0]
    h_i = mips.size[k, lvl, 1]
    base = mips.offset[k, lvl]
    fu = s - jnp.floor(s)
    fv = t - jnp.floor(t)
    x = fu * w_i.astype(s.dtype) - 0.5
    y = (1.0 - fv) * h_i.astype(s.dtype) - 0.5
    x0 = jnp.floor(x)
    y0 = jnp.floor(y)
    ax, ay = (x - x0)[..., None], (y - y0)[..., None]
    xi0 = jnp.mod(x0.astype(jnp.int32), w_i)
    yi0 = jnp.mod(y0.astype(jnp.int32), h_i)
    xi1 = jnp.mod(xi0 + 1, w_i)
    yi1 = jnp.mod(yi0 + 1, h_i)
    tex = mips.texels
    c00, c10 = tex[base + yi0 * w_i + xi0], tex[base + yi0 * w_i + xi1]
    c01, c11 = tex[base + yi1 * w_i + xi0], tex[base + yi1 * w_i + xi1]
    return (c00 * (1 - ax) + c10 * ax) * (1 - ay) + (c01 * (1 - ax) + c11 * ax) * ay


def _broadcast(k, st, width):
    """(k, s, t, their common shape): image indices and texture coordinates broadcast against `width`."""
    st = _float(st)
    s, t = st[..., 0], st[..., 1]
    k = jnp.asarray(k, jnp.int32)
    shape = jnp.broadcast_shapes(k.shape, s.shape, jnp.shape(width))
    return jnp.broadcast_to(k, shape), jnp.broadcast_to(s, shape), jnp.broadcast_to(t, shape), shape


def mip_lookup(
    mips: MipTables, k: Int[Array, "*#batch"], st: Float[Array, "*#batch 2"], width: Float[Array, "*#batch"]
) -> Float[Array, "*batch 3"]:
    """Trilinear (mip-mapped) colour of image `k` at `st` for a footprint `width` texels wide.

    The level is lam = log2(max(width, 1)) clamped to [0, levels[k] - 1]; the result blends the bilinear,
    wrapping lookups (`texture()`'s conventions, with each level's own w, h) at floor(lam) and the next level
    by the fraction of lam. At width <= 1 it is `texture()`'s bilinear image lookup.

    Args:
        mips: the `MipTables` of `build_mips`.
        k: [...] int image indices.
        st: [..., 2] texture coordinates (uv times the texture scale, before any wrapping).
        width: [...] footprint in level-0 texels (>= 0; NaN counts as 0, inf as the top level).

    Returns:
        [..., 3] linear RGB, broadcast over the leading axes of `k`, `st` and `width`.
    """
    k, s, t, shape = _broadcast(k, st, width)
    e, r = _octave(jnp.broadcast_to(width, shape), s.dtype)
    top = mips.levels[k] - 1
    inside = e < top
    l0 = jnp.where(inside, e, top)
    l1 = jnp.where(inside, e + 1, top)
    frac = jnp.where(inside, jnp.log2(r), jnp.zeros_like(r))[..., None]
    c0 = _bilinear(mips, k, l0, s, t)
    c1 = _bilinear(mips, k, l1, s, t)
    return c0 * (1 - frac) + c1 * frac


def mip_contrast(
    mips: MipTables, k: Int[Array, "*#batch"], st: Float[Array, "*#batch 2"], width: Float[Array, "*#batch"]
) -> Float[Array, "*batch"]:
    """Contrast of image `k` at `st` over a step of `width` level-0 texels: the colour range that could hide there.

    Reads the `contrast` table at its nearest texel (wrapping, no interpolation) of level
    ceil(log2(max(width, 1))) clamped to [0, levels[k] - 1], so it is 0 for width <= 1.

    Args:
        mips: the `MipTables` of `build_mips`.
        k: [...] int image indices.
        st: [..., 2] texture coordinates (uv times the texture scale, before any wrapping).
        width: [...] step in level-0 texels (>= 0; NaN counts as 0, inf as the top level).

    Returns:
        [...] the largest per-channel (max - min) of the level-0 texels under that texel.
    """
    k, s, t, shape = _broadcast(k, st, width)
    e, r = _octave(jnp.broadcast_to(width, shape), s.dtype)
    lvl = jnp.where(r > 1, e + 1, e)
    top = mips.levels[k] - 1
    lvl = jnp.where(lvl < top, lvl, top)
    w_i = mips.size[k, lvl, 0]
    h_i = mips.size[k, lvl, 1]
    fu = s - jnp.floor(s)
    fv = t - jnp.floor(t)
    # the texel whose cell holds the point is the one with the nearest centre; mod wraps fu (or 1 - fv) == 1
    xi = jnp.mod(jnp.floor(fu * w_i.astype(s.dtype)).astype(jnp.int32), w_i)
    yi = jnp.mod(jnp.floor((1.0 - fv) * h_i.astype(s.dtype)).astype(jnp.int32), h_i)
    return mips.contrast[mips.offset[k, lvl] + yi * w_i + xi]


def _box_wave(x, width):
    """Mean over [x - width/2, x + width/2] of the square wave q(u) = floor(u) % 2, per element of x, width [...].

    With F the integral of q, F(u) = u/2 - d(u)/2 where d is the distance to the nearest even integer, so the
    mean is 1/2 + (d(a) - d(b)) / (2 width). Only x mod 2 and the half-width mod 2 matter; both reductions are
    exact in floating point, so large coordinates lose nothing and whole periods give exactly 1/2.
    """
    dt = x.dtype
    eps = jnp.finfo(dt).eps
    c = x - 2 * jnp.floor(x / 2)  # in [0, 2]
    tiny = 8 * eps * (jnp.abs(c) + 1)
    half = width / 2
    # beyond 1/eps every half-width is a whole number (and inf would make NaN below): the mean is 1/2
    half = jnp.where(half < 1 / eps, half, jnp.zeros_like(half))
    whole = jnp.floor(half)
    f = half - whole
    odd = (whole - 2 * jnp.floor(whole / 2)) > 0.5
    # an odd number of unit steps in the half-width shifts the wave by one: measure from odd integers instead
    ref = jnp.where(odd, jnp.ones_like(c), jnp.zeros_like(c))
    a = c - f - ref  # in (-2, 3): the nearest even integer is -2, 0 or 2
    b = c + f - ref

    def dist_even(u):
        d = jnp.abs(u)
        d = jnp.where(u > 1, jnp.abs(u - 2), d)
        return jnp.where(u < -1, u + 2, d)

    wide = width > tiny
    denom = jnp.where(wide, width, jnp.ones_like(width))
    mean = 0.5 + (dist_even(a) - dist_even(b)) / (2 * denom)
    mean = jnp.where(mean > 0, mean, jnp.zeros_like(mean))
    mean = jnp.where(mean < 1, mean, jnp.ones_like(mean))
    point = jnp.floor(x) % 2.0  # the unfiltered value, exactly as `texture()` computes its parity
    return jnp.where(wide, mean, point)


def checker_box(st: Float[Array, "*batch 2"], width: Float[Array, "*batch 2"]) -> Float[Array, "*batch"]:
    """Box-filtered checker: the fraction of the box around `st` covered by the checker's second colour.

    The checker's parity p(s, t) = (floor(s) + floor(t)) % 2 (one square per unit of st, as in `texture()`)
    is averaged over [s - ws/2, s + ws/2] x [t - wt/2, t + wt/2]. It is the XOR of two 1D square waves, so
    with their box means ms, mt the mean parity is ms + mt - 2 ms mt (exact, separable closed form). A width
    below a tiny epsilon (about 1e-6 in float32, relative to the coordinate reduced mod 2) takes the point
    value. The caller blends tex_a * (1 - w) + tex_b * w.

    Args:
        st: [..., 2] checker coordinates (uv times the texture scale).
        width: [..., 2] box size (ws, wt) in st units, >= 0 (negative counts as 0); broadcasts with `st`.

    Returns:
        [...] the weight of colour b (parity 1), in [0, 1]; the point parity where both widths are 0.
    """
    st = _float(st)
    width = jnp.asarray(width, st.dtype)
    st, width = jnp.broadcast_arrays(st, width)
    ms = _box_wave(st[..., 0], width[..., 0])
    mt = _box_wave(st[..., 1], width[..., 1])
    return ms * (1 - mt) + mt * (1 - ms)
