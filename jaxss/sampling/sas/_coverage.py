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

The thin-shadow tests ask the lights' cells the same of the square's footprint on its sample's surface
(`jaxss.trace.light_beams`, `sun_beams`), for every shadow-casting light:

- `shadow_beam` when the sample is lit and a triangle can cross the beam from the footprint to the light: a
  shadow sliver no sample caught;
- `light_silhouette` when the sample is shadowed (or faces away) and a light-silhouette edge can cross that
  beam: light through a gap of the shadow; and, from the camera's tiles, when a light-silhouette edge of the
  sample's own object crosses the square in front of its surface (`jaxss.trace.LIGHT_CREASE`: a crease between a
  face turned to a light and one turned away, e.g. a box's edge), for every light.

A beam that leaves its light cell is flagged untested (bit `BEAM_UNTESTED` of the bits, counted by the frame).
A smaller footprint on the same plane asking the same question can meet only what the larger one's bounds let
through, so beams are tested from the large down: level 1 tests each pixel's footprint, then the quadrants' of
the pixels whose beam met something; level 2 tests a cell only where its quadrant's beam met something, or its
level-1 sample lies on another triangle or in another shadow than the pixel centre (`gate`).
"""

from __future__ import annotations

import functools
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxss.render import Prepared, active, local
from jaxss.sampling.sas._config import TESTS
from jaxss.scene import MaterialKind
from jaxss.trace import (
    COVERAGE_MARGIN_PX,
    LIGHT_CREASE,
    RAYS_PER_BLOCK,
    UNTESTED,
    LightTiles,
    beam_bits,
    beam_footprints,
    camera_coverage,
    coverage_table,
    image_blocks,
    real_dtype,
)

# the tests of `TESTS` these bits feed, bits 0 to 3: the camera's two, then the lights' two
COVERAGE_TESTS = ("coverage", "silhouette", "shadow_beam", "light_silhouette")
BEAM_UNTESTED = UNTESTED << 2  # bit: a thin-shadow test's beam left its cell and was flagged untested
_IDX = np.array([TESTS.index(t) for t in COVERAGE_TESTS])
_CAMERA, _BEAM = _IDX[[0, 1, 3]], _IDX[2:]  # the camera's pass also feeds light_silhouette (light creases)
# quadrant q = 2 * (sy > 0) + (sx > 0): the centres of the four quadrant squares in the pixel
_QUAD_CENTRES = np.array([[0.25, 0.25], [0.75, 0.25], [0.25, 0.75], [0.75, 0.75]])


def coverage_enabled(enabled) -> jax.Array:
    """Whether any coverage test is enabled in a bool [len(TESTS)] mask (traced)."""
    return jnp.any(jnp.asarray(enabled)[_IDX])


def _camera_enabled(enabled):
    return jnp.any(jnp.asarray(enabled)[_CAMERA])


def _beam_enabled(enabled):
    return jnp.any(jnp.asarray(enabled)[_BEAM])


def scene_lights(dev):
    """Every light's (position, direction, is_point) for `jaxss.trace.coverage_table`'s light creases."""
    return dev.light_pos, dev.light_dir, dev.light_is_point


def camera_bits(bits):
    """`jaxss.trace.camera_coverage` bits [...] as coverage bits: `OTHER_OBJECT` and `SILHOUETTE` are bits 0 and
    1, a `LIGHT_CREASE` crossing is bit 3 (`light_silhouette`)."""
    return (bits & 3) | jnp.where((bits & LIGHT_CREASE) != 0, 8, 0)


def beam_lights(dev) -> int:
    """The shadow-casting lights the thin-shadow tests ask (those with `jaxss.trace.BeamTiles`; static)."""
    return sum(bt is not None for bt in dev.beam_tiles)


def coverage_bits(bits, enabled) -> list:
    """The per-test flags of coverage bits [...] (int), in `COVERAGE_TESTS` order, masked by `enabled`."""
    en = jnp.asarray(enabled)
    return [((bits >> i) & 1).astype(bool) & en[j] for i, j in enumerate(_IDX)]


# the beams' squares are grown more at each larger level (quadrant 2x, pixel 3x the cells' margin), so that a
# smaller square's footprint lies strictly inside its parent's whatever the rounding of their corners
_BEAM_MARGINS = {0.5: 3.0, 0.25: 2.0, 0.125: 1.0}


def shadow_coverage(dev, frame, xy, half: float, tri, mask, keep) -> jax.Array:
    """The thin-shadow bits of squares against their samples, over every shadow-casting light (call inside `jit`).

    A shadowed sample whose triangle's plane faces away from a light cannot gain its light anywhere in the
    footprint and is not tested for it. The own-object slack of every beam is that of its pixel's footprint on
    the same plane (`jaxss.trace.light_beams`' ``ref``), so pixel, quadrant and cell beams nest.

    Args:
        dev: the scene's device arrays (its `beam_tiles` and triangles).
        frame: the camera.
        xy: [N, 2] the squares' centres in pixels.
        half: their half-size in pixels (static: 0.5, 0.25 or 0.125).
        tri: [N] each sample's triangle (-1: it missed; nothing is tested there, nor on unlit materials).
        mask: [N] its shadow mask (bit i: light i blocked or facing away).
        keep: [N] bool; False lanes are not tested.

    Returns:
        int32 [N]: bit 2 `shadow_beam`, bit 3 `light_silhouette`, `BEAM_UNTESTED`; OR over the lights.
    """
    m = COVERAGE_MARGIN_PX * jnp.maximum(1.0, jnp.max(frame.size) / 512.0)
    safe = jnp.maximum(tri, 0)
    shaded = dev.mat_kind[dev.obj_material[dev.geom.tri_obj[safe]]] != int(MaterialKind.UNLIT)  # light matters
    act = keep & (tri >= 0) & shaded
    tv = dev.geom.tri_verts[safe]
    corners, ok = beam_footprints(frame, xy, half + _BEAM_MARGINS[half] * m, tv)
    ref, ref_ok = beam_footprints(frame, jnp.floor(xy) + 0.5, 0.5 + _BEAM_MARGINS[0.5] * m, tv)
    ref = jnp.where(ref_ok[:, None, None], ref, corners)  # the pixel's footprint, else the lane's own
    n = jnp.cross(tv[:, 1] - tv[:, 0], tv[:, 2] - tv[:, 0])
    n = jnp.where(jnp.sum(n * (frame.origin - tv[:, 0]), -1, keepdims=True) < 0, -n, n)  # towards the camera
    centre = jnp.mean(ref, axis=1)  # the plane faces a point light alike everywhere: the pixel's, for nesting
    bits = jnp.zeros(tri.shape, jnp.int32)
    for i, bt in enumerate(dev.beam_tiles):
        if bt is None:
            continue
        lit = ((mask >> i) & 1) == 0
        to_light = bt.tiles.light - centre if isinstance(bt.tiles, LightTiles) else bt.tiles.frame[2][None, :]
        need = act & (lit | (jnp.sum(n * to_light, axis=-1) > 0))  # shadowed and facing away: no light to gain
        b, _ = beam_bits(bt, jnp.where(ok[:, None, None], corners, 0.0), tri, lit, need & ok, ref)
        untested = jnp.where(need & ~ok, jnp.where(lit, 1, 2) | UNTESTED, 0)  # no footprint: flagged as lost
        bits = bits | b | untested
    return bits << 2


@functools.lru_cache(maxsize=8)
def _quadrant_layout(width: int, height: int, dtype: str):
    """Every quadrant square's centre as tile blocks, its pixel, and where quadrant q of each pixel lands."""
    xy, bt, pix = image_blocks(width, height, _QUAD_CENTRES)
    b, lane = np.nonzero(pix >= 0)
    where = np.empty(width * height * 4, np.int32)
    where[pix[b, lane].astype(np.int64) * 4 + b % 4] = b * RAYS_PER_BLOCK + lane
    return jnp.asarray(xy.astype(dtype)), jnp.asarray(bt), jnp.asarray(np.maximum(pix, 0)), jnp.asarray(where)


@partial(jax.jit, static_argnames=("width", "height"))
def _quadrant_coverage(dev, tiles, frame, xy, bt, pix, where, obj, tri, mask, enabled, *, width, height):
    zeros = lambda: jnp.zeros((height, width, 4), jnp.int32)  # noqa: E731

    def camera():
        table = coverage_table(dev.geom, dev.tri_adj, tiles, frame, scene_lights(dev))
        o, t = obj.reshape(-1)[pix], tri.reshape(-1)[pix]
        bits = camera_bits(camera_coverage(tiles, table, frame, xy, o, t, bt, half=0.25))
        return bits.reshape(-1)[where].reshape(height, width, 4)

    def beams():  # every pixel's beam, then the quadrants' (by quadrant id pixel * 4 + q) where it fired
        n = width * height
        px = jnp.arange(n, dtype=jnp.int32)
        corner = jnp.stack([px % width, px // width], axis=-1).astype(xy.dtype)
        t, m = tri.reshape(-1), mask.reshape(-1)
        # a quadrant's footprint lies inside its pixel's on the same plane, asking the same question, so the
        # bounds it tests lie inside the pixel's: where the pixel's beam meets nothing, neither can its quadrants'
        pixel = shadow_coverage(dev, frame, corner + 0.5, 0.5, t, m, jnp.ones((n,), bool))
        centres = (corner[:, None, :] + jnp.asarray(_QUAD_CENTRES, xy.dtype)[None]).reshape(-1, 2)
        rep = lambda a: jnp.repeat(a, 4)  # noqa: E731
        bits = shadow_coverage(dev, frame, centres, 0.25, rep(t), rep(m), rep(pixel != 0))
        return bits.reshape(height, width, 4)

    bits = jax.lax.cond(_camera_enabled(enabled), camera, zeros)
    if beam_lights(dev):
        bits = bits | jax.lax.cond(_beam_enabled(enabled), beams, zeros)
    return bits


def quadrant_coverage(prep: Prepared, p1, enabled) -> jax.Array:
    """Level 1: the coverage bits of every quadrant against its pixel-centre sample (one pass over the image).

    Args:
        prep: the prepared scene (its camera tiles).
        p1: the pass-1 record (the centre samples' objects and triangles).
        enabled: bool [len(TESTS)] (traced); with no coverage test enabled nothing is computed (zeros).

    Returns:
        int32 [H, W, 4]: bit 0 `coverage`, bit 1 `silhouette`, bit 2 `shadow_beam`, bit 3 `light_silhouette`
        (unmasked: `flag_quadrants` masks them), and `BEAM_UNTESTED`.
    """
    w, h = prep.width, prep.height
    xy, bt, pix, where = _quadrant_layout(w, h, np.dtype(real_dtype()).name)
    scene = (prep.dev, prep.tiles, prep.frame)
    mesh = active(prep.mesh)
    if mesh is not None:  # on the first device, beside pass 1's images
        scene = local(scene, 0, mesh)
    args = scene + (xy, bt, pix, where, p1.obj, p1.tri, p1.shadow_mask, jnp.asarray(enabled))
    return _quadrant_coverage(*args, width=w, height=h)


def quadrant_coverage_lanes(prep: Prepared, enabled) -> int:
    """Lanes the camera's coverage tests compute for `prep` with `enabled`: four per pixel in whole tiles, or 0."""
    if not bool(np.any(np.asarray(enabled)[_CAMERA])):
        return 0
    xy = _quadrant_layout(prep.width, prep.height, np.dtype(real_dtype()).name)[0]
    return int(xy.shape[0] * xy.shape[1])


def quadrant_beam_lanes(prep: Prepared, enabled) -> int:
    """Beam lanes the thin-shadow tests compute at level 1: every pixel's and every quadrant's (in fixed shapes,
    those of pixels whose beam met nothing inactive), for every shadow-casting light; or 0."""
    if not bool(np.any(np.asarray(enabled)[_BEAM])):
        return 0
    return 5 * prep.width * prep.height * beam_lights(prep.dev)


def cell_coverage(dev, tiles, frame, table, centres, obj, tri, mask, keep, groups, enabled, gate=None, quads=None):
    """Level 2: the coverage bits of 1/4-pixel cells [B, 64] (int32) against their level-1 samples.

    Args:
        dev: the scene's device arrays (for the thin-shadow tests).
        tiles, frame: the camera.
        table: its `jaxss.trace.coverage_table`.
        centres: [B, 64, 2] the cells' centres (the level-1 rays' unjittered positions).
        obj, tri, mask: [B, 64] the level-1 samples' objects, triangles and shadow masks.
        keep: [B, 64] bool: the lanes that hold a cell.
        groups: the refinement blocks' work groups (`jaxss.trace.camera_closest_hit`'s).
        enabled: bool [len(TESTS)] (traced): the camera's tests and the lights' run only where enabled.
        gate: None, or (level-1 bits [H * W * 4], centre triangles [H * W], centre shadow masks [H * W]): the
            thin-shadow tests then skip the cells whose quadrant's beam met nothing and whose sample shares the
            centre's triangle and shadow (their answer is no).
        quads: [B * 16] the cells' quadrant ids (with `gate`).
    """
    zeros = lambda: jnp.zeros(obj.shape, jnp.int32)  # noqa: E731

    def camera():
        return camera_bits(camera_coverage(tiles, table, frame, centres, obj, tri, None, groups, half=0.125))

    def beams():
        flat = lambda a: a.reshape((-1,) + a.shape[2:])  # noqa: E731
        t, m, k = flat(tri), flat(mask), flat(keep)
        if gate is not None:
            q = jnp.repeat(jnp.maximum(quads, 0), 4)
            fired = (gate[0][q] >> 2) != 0  # the quadrant's thin-shadow bits (and BEAM_UNTESTED)
            k = k & (fired | (t != gate[1][q // 4]) | (m != gate[2][q // 4]))
        bits = shadow_coverage(dev, frame, flat(centres), 0.125, t, m, k)
        return bits.reshape(obj.shape)

    bits = jax.lax.cond(_camera_enabled(enabled), camera, zeros)
    if beam_lights(dev):
        bits = bits | jax.lax.cond(_beam_enabled(enabled), beams, zeros)
    return bits
