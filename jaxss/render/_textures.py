"""Texture lookups at hit points: procedural checkers and bilinear, wrapping image textures, unfiltered
(`texture`) or filtered over a footprint (`texture_filtered`: box-filtered checkers, mip-mapped images)."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jaxss.render._compile import DeviceScene
from jaxss.render._effects import Effects
from jaxss.render._mip import MipTables, checker_box, mip_contrast, mip_lookup
from jaxss.scene import TextureKind

_CHECKER, _IMAGE = int(TextureKind.CHECKER), int(TextureKind.IMAGE)


def texture(dev: DeviceScene, effects: Effects, mat, uv):
    """Texel colour (linear RGB) at `uv` [..., 2] for material indices `mat` of `dev`; 1 where no texture.

    `effects` says whether textures (and image textures) are compiled in at all.
    """
    if not effects.textures:
        return jnp.ones(uv.shape[:-1] + (3,), uv.dtype)
    kind = dev.tex_kind[mat]
    st = uv * dev.tex_scale[mat][..., None]
    parity = (jnp.floor(st[..., 0]) + jnp.floor(st[..., 1])) % 2.0
    checker = jnp.where((parity < 0.5)[..., None], dev.tex_a[mat], dev.tex_b[mat])
    out = jnp.where((kind == _CHECKER)[..., None], checker, 1.0)
    if effects.image_textures:
        k = dev.tex_index[mat]
        size = dev.image_size[k].astype(uv.dtype)  # (w, h)
        fu = st[..., 0] - jnp.floor(st[..., 0])
        fv = st[..., 1] - jnp.floor(st[..., 1])
        # UV (0, 0) is the image's bottom-left; row 0 is its top. Bilinear, wrapping, no mip-maps.
        x = fu * size[..., 0] - 0.5
        y = (1.0 - fv) * size[..., 1] - 0.5
        x0 = jnp.floor(x)
        y0 = jnp.floor(y)
        ax, ay = (x - x0)[..., None], (y - y0)[..., None]
        w_i = dev.image_size[k, 0]
        h_i = dev.image_size[k, 1]
        xi0 = jnp.mod(x0.astype(jnp.int32), w_i)
        yi0 = jnp.mod(y0.astype(jnp.int32), h_i)
        xi1 = jnp.mod(xi0 + 1, w_i)
        yi1 = jnp.mod(yi0 + 1, h_i)
        img = dev.images
        c00, c10 = img[k, yi0, xi0], img[k, yi0, xi1]
        c01, c11 = img[k, yi1, xi0], img[k, yi1, xi1]
        texel = (c00 * (1 - ax) + c10 * ax) * (1 - ay) + (c01 * (1 - ax) + c11 * ax) * ay
        out = jnp.where((kind == _IMAGE)[..., None], texel, out)
    return out


def texture_filtered(dev: DeviceScene, effects: Effects, mat, uv, duv):
    """Texel colour (linear RGB) at `uv` [..., 2] averaged over a footprint; 1 where no texture.

    The footprint is a parallelogram with sides `duv` [..., 2, 2] (the uv steps of one footprint step in x
    and in y). Checkers are box-filtered exactly over the axis-aligned box that holds it; image textures are
    looked up trilinearly in their mip pyramid (`jaxss.render._mip`) at a width of its longer side in texels
    (isotropic: blurrier than the footprint along its short side). A zero footprint is `texture`.

    Args:
        dev: the scene's device arrays.
        effects: the static effects (whether textures and image textures are compiled in).
        mat: [...] material indices.
        uv: [..., 2] texture coordinates.
        duv: [..., 2, 2] the uv steps of one footprint step in x (``duv[..., 0, :]``) and in y.

    Returns:
        [..., 3] linear RGB.
    """
    if not effects.textures:
        return jnp.ones(uv.shape[:-1] + (3,), uv.dtype)
    kind = dev.tex_kind[mat]
    scale = dev.tex_scale[mat][..., None]
    st = uv * scale
    dst = jnp.abs(duv * scale[..., None])  # [..., 2 (x, y), 2 (s, t)]
    # the axis-aligned box that holds the parallelogram: the sum of the two sides' extents along each axis
    w_b = checker_box(st, dst[..., 0, :] + dst[..., 1, :])[..., None]
    checker = dev.tex_a[mat] * (1.0 - w_b) + dev.tex_b[mat] * w_b
    out = jnp.where((kind == _CHECKER)[..., None], checker, 1.0)
    if effects.image_textures:
        k = dev.tex_index[mat]
        size = dev.image_size[k].astype(uv.dtype)  # (w, h)
        tx = dst * size[..., None, :]  # the two sides in texels
        # the longer side's length (the miss sentinel's may overflow to inf: the top level, the mean)
        length = jnp.sqrt(tx[..., 0] * tx[..., 0] + tx[..., 1] * tx[..., 1])
        width = jnp.maximum(length[..., 0], length[..., 1])
        out = jnp.where((kind == _IMAGE)[..., None], mip_lookup(dev.mips, k, st, width), out)
    return out


# The footprint test's floor: a texture whose colours vary less than this (largest linear channel range) at the
# scale of a step is flat there, so the step cannot alias it.
FOOTPRINT_CONTRAST = 0.02


class TextureTables(NamedTuple):
    """What the footprint test reads of a scene's textures (`texture_tables`; traced device data)."""

    kind: jnp.ndarray  # [M] `TextureKind` code per material
    tex_a: jnp.ndarray  # [M, 3] checker colours
    tex_b: jnp.ndarray  # [M, 3]
    tex_index: jnp.ndarray  # [M] the image of an image texture
    image_size: jnp.ndarray  # [K, 2] (w, h)
    mips: MipTables


def texture_tables(dev: DeviceScene) -> TextureTables:
    """The texture tables of `dev` that `texture_step` reads.

    Args:
        dev: the scene's device arrays.

    Returns:
        `TextureTables` (views of `dev`'s arrays).
    """
    return TextureTables(dev.tex_kind, dev.tex_a, dev.tex_b, dev.tex_index, dev.image_size, dev.mips)


def texture_step(tables: TextureTables, tex, st_a, st_b):
    """How far apart two texture coordinates of one texture are at its own resolution, and its contrast there.

    The step is the larger axis step |st_b - st_a| in the texture's units: checker squares (half a checker
    period) for checkers, level-0 texels for image textures. The contrast is what the texture varies by at the
    scale of that step around `st_a`: for checkers the largest channel difference of their two colours, for
    image textures the per-level contrast of the mip pyramid (`jaxss.render._mip.mip_contrast`), so a step
    over a flat region of an image has contrast 0.

    Args:
        tables: `texture_tables` of the scene.
        tex: [...] the material of the texture (>= 0; -1 gives step 0).
        st_a, st_b: [..., 2] texture coordinates (uv times the texture scale).

    Returns:
        (step [...] >= 0, contrast [...] >= 0, linear RGB range).
    """
    m = jnp.maximum(tex, 0)
    kind = tables.kind[m]
    k = tables.tex_index[m]
    size = jnp.where((kind == _IMAGE)[..., None], tables.image_size[k].astype(st_a.dtype), 1.0)
    d = jnp.abs(st_b - st_a) * size
    step = jnp.where(tex >= 0, jnp.maximum(d[..., 0], d[..., 1]), 0.0)
    checker = jnp.max(jnp.abs(tables.tex_a[m] - tables.tex_b[m]), axis=-1)
    contrast = jnp.where(kind == _IMAGE, mip_contrast(tables.mips, k, st_a, step), checker)
    return step, jnp.where((tex >= 0) & (kind != int(TextureKind.NONE)), contrast, 0.0)
