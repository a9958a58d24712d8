"""SAS coverage tests (beyond the paper): flag what no sample saw, from the camera tiles' triangles.

A test that compares samples cannot flag geometry that no sample hit: a wire thinner than the sample spacing,
the notch of a silhouette between samples. The coverage tests ask the scene instead
(`jaxss.trace.camera_coverage`): a quadrant (at level 2, a 1/4-pixel cell) fails

- `coverage` when a triangle of another object than its sample's can overlap its square in front of the
  sample's surface (any triangle, where the sample missed);
- `silhouette` when a silhouette edge of the sample's own object (its two triangles face the camera
  differently, or it bounds the mesh) can cross its square in front of that surface: a farther object seen
  through a notch, or the object in front of itself.

At level 1 the sample is the pixel centre and the square the quadrant's (half-size 1/4 px, `quadrant_coverage`,
a pass over every quadrant of the image); at level 2 the sample is the cell's level-1 ray and the square the
cell's (1/8 px), computed in the refinement loop for the refined quadrants (`cell_coverage`). Neither depends on
a threshold, so the sample cache computes them once. Both only add flags: with them, the geometry of an unlit
scene of flat colours converges to the 64-spp grid at two levels.
"""

from __future__ import annotations

import functools
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxss.render import Prepared, active, local
from jaxss.sampling.sas._config import TESTS
from jaxss.trace import RAYS_PER_BLOCK, camera_coverage, coverage_table, image_blocks, real_dtype

COVERAGE_TESTS = ("coverage", "silhouette")  # the tests of `TESTS` these bits feed, bit 0 and bit 1
_IDX = np.array([TESTS.index(t) for t in COVERAGE_TESTS])
# quadrant q = 2 * (sy > 0) + (sx > 0): the centres of the four quadrant squares in the pixel
_QUAD_CENTRES = np.array([[0.25, 0.25], [0.75, 0.25], [0.25, 0.75], [0.75, 0.75]])


def coverage_enabled(enabled) -> jax.Array:
    """Whether any coverage test is enabled in a bool [len(TESTS)] mask (traced)."""
    return jnp.any(jnp.asarray(enabled)[_IDX])


def coverage_bits(bits, enabled) -> list:
    """The per-test flags of coverage bits [...] (int), in `COVERAGE_TESTS` order, masked by `enabled`."""
    en = jnp.asarray(enabled)
    return [((bits >> i) & 1).astype(bool) & en[j] for i, j in enumerate(_IDX)]


@functools.lru_cache(maxsize=8)
def _quadrant_layout(width: int, height: int, dtype: str):
    """Every quadrant square's centre as tile blocks, its pixel, and where quadrant q of each pixel lands."""
    xy, bt, pix = image_blocks(width, height, _QUAD_CENTRES)
    b, lane = np.nonzero(pix >= 0)
    where = np.empty(width * height * 4, np.int32)
    where[pix[b, lane].astype(np.int64) * 4 + b % 4] = b * RAYS_PER_BLOCK + lane
    return jnp.asarray(xy.astype(dtype)), jnp.asarray(bt), jnp.asarray(np.maximum(pix, 0)), jnp.asarray(where)


@partial(jax.jit, static_argnames=("width", "height"))
def _quadrant_coverage(dev, tiles, frame, xy, bt, pix, where, obj, tri, enabled, *, width, height):
    def run():
        table = coverage_table(dev.geom, dev.tri_adj, tiles, frame)
        o, t = obj.reshape(-1)[pix], tri.reshape(-1)[pix]
        bits = camera_coverage(tiles, table, frame, xy, o, t, bt, half=0.25)
        return bits.reshape(-1)[where].reshape(height, width, 4)

    return jax.lax.cond(coverage_enabled(enabled), run, lambda: jnp.zeros((height, width, 4), jnp.int32))


def quadrant_coverage(prep: Prepared, p1, enabled) -> jax.Array:
    """Level 1: the coverage bits of every quadrant against its pixel-centre sample (one pass over the image).

    Args:
        prep: the prepared scene (its camera tiles).
        p1: the pass-1 record (the centre samples' objects and triangles).
        enabled: bool [len(TESTS)] (traced); with no coverage test enabled nothing is computed (zeros).

    Returns:
        int32 [H, W, 4]: bit 0 `coverage`, bit 1 `silhouette` (unmasked: `flag_quadrants` masks them).
    """
    w, h = prep.width, prep.height
    xy, bt, pix, where = _quadrant_layout(w, h, np.dtype(real_dtype()).name)
    scene = (prep.dev, prep.tiles, prep.frame)
    mesh = active(prep.mesh)
    if mesh is not None:  # on the first device, beside pass 1's images
        scene = local(scene, 0, mesh)
    args = scene + (xy, bt, pix, where, p1.obj, p1.tri, jnp.asarray(enabled))
    return _quadrant_coverage(*args, width=w, height=h)


def quadrant_coverage_lanes(prep: Prepared, enabled) -> int:
    """Lanes `quadrant_coverage` computes for `prep` with `enabled`: four per pixel in whole tiles, or 0."""
    if not bool(np.any(np.asarray(enabled)[_IDX])):
        return 0
    xy = _quadrant_layout(prep.width, prep.height, np.dtype(real_dtype()).name)[0]
    return int(xy.shape[0] * xy.shape[1])


def cell_coverage(tiles, frame, table, centres, obj, tri, groups):
    """Level 2: the coverage bits of 1/4-pixel cells [B, 64] (int32) against their level-1 samples.

    Args:
        tiles, frame: the camera.
        table: its `jaxss.trace.coverage_table`.
        centres: [B, 64, 2] the cells' centres (the level-1 rays' unjittered positions).
        obj, tri: [B, 64] the level-1 samples' objects and triangles.
        groups: the refinement blocks' work groups (`jaxss.trace.camera_closest_hit`'s).
    """
    return camera_coverage(tiles, table, frame, centres, obj, tri, None, groups, half=0.125)
