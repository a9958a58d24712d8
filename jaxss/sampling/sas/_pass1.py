"""SAS stage 1, pass 1: one camera ray per pixel centre, shaded, with its ObjectID and feature record."""

from __future__ import annotations

import functools
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from jaxss.render import (
    UNIT_BLOCKS,
    Prepared,
    TextureTables,
    camera_units,
    computed_blocks,
    display,
    first,
    over_units,
    shade_camera_blocks,
    texture_tables,
)
from jaxss.sampling.sas._config import SASConfig
from jaxss.trace import RAYS_PER_BLOCK, image_blocks, real_dtype, status_or


class Pass1(NamedTuple):
    """Per-pixel record of the centre rays: what the quadrant tests compare."""

    linear: Float[Array, "H W 3"]
    display: Float[Array, "H W 3"]
    obj: Int[Array, "H W"]  # ObjectID, -1 for background
    shadow_mask: Int[Array, "H W"]  # bit i: light i blocked or facing away
    reflect_obj: Int[Array, "H W"]  # ObjectID seen in the mirror direction, -1 when none
    refract_obj: Int[Array, "H W"]  # ObjectID seen through the surface, -1 when none
    textured: Bool[Array, "H W"]
    normal: Float[Array, "H W 3"]  # shading normal facing the camera, 0 on background
    st: Float[Array, "H W 2"]  # texture coordinates of a textured hit (uv times the texture scale), else 0
    tex: Int[Array, "H W"]  # the material of a textured hit (which texture), -1 where untextured
    tri: Int[Array, "H W"]  # the hit triangle (triangle order), -1 for background: the coverage tests' depth
    rays: Int[Array, " 5"]  # rays traced: primary, shadow, reflection, refraction; and secondary rays dropped
    status: Int[Array, ""] | int = 0  # OR of `jaxss.trace.Status` bits over the centre rays
    dropped_weight: Float[Array, ""] | float = 0.0  # throughput of the ray tree's dropped branches, summed
    work: Float[Array, " 2"] | None = None  # shadow-bundle ray-triangle tests, BVH query slots (float32 sums)
    textures: TextureTables | None = None  # the scene's texture tables, for the footprint test (None: no textures)


@partial(jax.jit, static_argnames=("effects", "config"))
def _centre_shade(dev, tiles, frame, xy, block_tile, pixel, *, effects, config):
    """The per-block program of pass 1: the centre rays shaded (on one device, or each device's share)."""
    return shade_camera_blocks(dev, tiles, frame, xy, block_tile, pixel >= 0, effects, config)


@partial(jax.jit, static_argnames=("width", "height"))
def _images(res, pixel, *, width, height):
    return _record(res, pixel, width, height)


def _record(res, pixel, width, height) -> Pass1:
    """The per-pixel record of the shaded centre rays `res` (flat over the blocks of `pixel`)."""
    n = width * height
    pix = pixel.reshape(-1)
    idx = jnp.where(pix >= 0, pix, n)

    def img(v, fill):
        out = jnp.full((n + 1,) + v.shape[1:], fill, v.dtype).at[idx].set(v)[:n]
        return out.reshape((height, width) + v.shape[1:])

    lin = img(res.rgb, 0.0)
    f = res.features
    c = res.counts
    rays = jnp.stack([jnp.sum(pix >= 0, dtype=jnp.int32), c.shadow, c.reflection, c.refraction, c.dropped])
    return Pass1(
        lin,
        display(lin),
        img(f.obj, -1),
        img(f.shadow_mask, 0),
        img(f.reflect_obj, -1),
        img(f.refract_obj, -1),
        img(f.textured, False),
        img(f.normal, 0.0),
        img(f.st, 0.0),
        img(f.tex, -1),
        img(f.tri, -1),
        rays,
        status_or(jnp.where(pix >= 0, res.status, 0)),
        c.dropped_weight,
        jnp.stack([c.shadow_tests, c.bvh_slots]),
    )


def pass1(prep: Prepared, config: SASConfig = SASConfig(), offset: tuple[float, float] = (0.5, 0.5)) -> Pass1:
    """SAS stage 1: trace and shade one camera ray per pixel centre.

    Args:
        prep: the prepared scene.
        config: static SAS settings (only `config.shade` matters here).
        offset: the ray's position in every pixel, in [0, 1)^2 (the centre; another one gives the same record of
            the rays at that sub-pixel position, as `SampleCache.level2_records` reads them).

    Returns:
        The `Pass1` record ([H, W] leading axes, device arrays).
    """
    dt = np.dtype(real_dtype()).name
    work, pix = _centre_blocks(prep.width, prep.height, dt, prep.mesh, prep.unit_blocks, tuple(map(float, offset)))
    kw = dict(effects=prep.effects, config=config.shade)
    # work units of the same shape on one device or many (over a mesh, equal shares); images on the first
    res = over_units(_centre_shade, prep.mesh, (prep.dev, prep.tiles, prep.frame), work, **kw)
    p1 = _images(res, pix, width=prep.width, height=prep.height)
    if not prep.effects.textures:  # no texture to alias: the footprint test has nothing to read
        return p1
    return p1._replace(textures=first(texture_tables(prep.dev), prep.mesh))


@functools.lru_cache(maxsize=16)
def _centre_blocks(width: int, height: int, dtype: str, mesh=None, unit: int = UNIT_BLOCKS, offset=(0.5, 0.5)):
    """The pixel-centre ray blocks of a resolution as work units, and their pixel ids (kept: frames reuse them).

    Units of at most `unit` blocks, in equal shares of `mesh`'s devices (`jaxss.render.camera_units`); the rays
    at `offset` in their pixels (the centre by default).
    """
    xy, bt, pix = image_blocks(width, height, np.array([offset]))
    return camera_units(xy, bt, pix, unit, mesh)


def pass1_lanes(prep: Prepared) -> int:
    """Camera-ray lanes pass 1 computes for `prep` (its mesh and units): its blocks x 64, padding included."""
    work, _ = _centre_blocks(
        prep.width, prep.height, np.dtype(real_dtype()).name, prep.mesh, prep.unit_blocks, (0.5, 0.5)
    )
    return computed_blocks(work) * RAYS_PER_BLOCK
