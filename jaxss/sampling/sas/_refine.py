"""SAS stage 4, refinement: four rays per flagged quadrant, traced on the camera-tile path in fixed-capacity calls."""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxss.render import Prepared, shade_camera_blocks
from jaxss.sampling._patterns import hash_uniform_device
from jaxss.sampling.sas._compact import Compacted
from jaxss.sampling.sas._config import QUADS_PER_BLOCK, SASConfig
from jaxss.trace import RAYS_PER_BLOCK, pair_capacity, status_or


class RefineCall(NamedTuple):
    """One call of the refinement program: blocks [start, start + capacity) with a pair capacity."""

    start: int
    capacity: int
    pair_capacity: int


class Refined(NamedTuple):
    """What `refine` traced: per call, the quadrant ids [K, 16] and their mean colours [K, 16, 3]."""

    blocks: list  # [(quads [K, 16] int32, rgb [K, 16, 3]), ...], one entry per call
    rays: jax.Array  # [5] rays traced: primary, shadow, reflection, refraction; and secondary rays dropped
    status: int  # OR of `jaxss.trace.Status` bits over the rays of the flagged quadrants


def quadrant_ray_positions(qid, width: int, jitter: bool, seed):
    """The image-plane positions of the four refinement rays of quadrants.

    Ray k of quadrant (sx, sy) sits in cell (i, j) = (2 (sx > 0) + k % 2, 2 (sy > 0) + k // 2) of the pixel's
    4 x 4 grid: at the cell centre, or jittered in the cell with the key (seed, pixel, 4 j + i), the same
    key as sample 4 j + i of the 16-spp jittered sampler.

    Args:
        qid: [...] global quadrant ids pixel * 4 + q (>= 0).
        width: the image width (static).
        jitter: jitter inside the cells (static).
        seed: the jitter seed (an int, or a traced uint32 scalar).

    Returns:
        [..., 4, 2] positions in pixels, float32.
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
        u = hash_uniform_device(seed, pixel[..., None], idx, 0)
        v = hash_uniform_device(seed, pixel[..., None], idx, 1)
    else:
        u = v = jnp.float32(0.5)
    ox = (ci.astype(jnp.float32) + u) / 4.0
    oy = (cj.astype(jnp.float32) + v) / 4.0
    return jnp.stack([px[..., None] + ox, py[..., None] + oy], axis=-1)


# The seed is traced: one program per jitter setting serves every seed.
@partial(jax.jit, static_argnames=("effects", "capacity", "pair_capacity", "config", "width", "jitter"))
def _refine(
    dev, tiles, frame, comp: Compacted, start, seed, *, effects, capacity, pair_capacity, config, width, jitter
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
    rays = jnp.stack([4 * jnp.sum(ok, dtype=jnp.int32), c.shadow, c.reflection, c.refraction, c.dropped])
    status = status_or(jnp.where(jnp.repeat(ok.reshape(-1), 4), res.status, 0))
    return quads, rgb, rays, status


def refine_plan(prep: Prepared, comp: Compacted, config: SASConfig) -> list[RefineCall]:
    """The refinement calls that trace every flagged block (host side; none is dropped).

    The capacity is the smallest of `config.capacity_fractions` (of all blocks) that holds the flagged blocks;
    above the largest, the refinement takes several calls of the largest.

    Args:
        prep: the prepared scene.
        comp: the compacted flags.
        config: static SAS settings.

    Returns:
        The calls in block order ([] when nothing is flagged).
    """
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
        plan.append(RefineCall(start, cap, pair_capacity(need)))
    return plan


def refine(prep: Prepared, comp: Compacted, config: SASConfig = SASConfig()) -> Refined:
    """SAS stage 4: trace four rays in every flagged quadrant, in the calls of `refine_plan`.

    Args:
        prep: the prepared scene.
        comp: the compacted flags.
        config: static SAS settings (jitter, seed, capacities, shading).

    Returns:
        `Refined`: the quadrant ids and mean colours per call, the rays traced and the status bits.
    """
    outs, rays, status = [], jnp.zeros(5, jnp.int32), 0
    for start, cap, pcap in refine_plan(prep, comp, config):
        q, rgb, r, st = _refine(
            prep.dev,
            prep.tiles,
            prep.frame,
            comp,
            jnp.int32(start),
            jnp.uint32(config.seed & 0xFFFFFFFF),
            effects=prep.effects,
            capacity=cap,
            pair_capacity=pcap,
            config=config.shade,
            width=prep.width,
            jitter=config.jitter,
        )
        outs.append((q, rgb))
        rays = rays + r
        status |= int(st)
    return Refined(outs, rays, status)
