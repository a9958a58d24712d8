"""Texture lookups at hit points: procedural checkers and bilinear, wrapping image textures."""

from __future__ import annotations

import jax.numpy as jnp

from jaxss.render._compile import DeviceScene
from jaxss.render._effects import Effects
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
