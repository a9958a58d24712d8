"""Thin shadows: can a caster shadow part of a surface patch? Beams from the patch to a light, through its cells.

A camera square's footprint on the surface a sample hit (the four corner rays cut with its triangle's plane,
`beam_footprints`) seen from a point light is a beam with apex L and the footprint's quadrilateral F as base;
along a directional light it is a prism. Visibility of the light can change inside F only if a triangle crosses
that volume between the light and F. `light_beams` and `sun_beams` ask this of every (beam, triangle) pair of
the light's cells, as the shadow rays ask it of a point, with the same records:

- point light: the edge values e_i(d) = n_i . d and q(d) = N . d of `LightTiles.records` are linear in the
  direction d from L, and F is convex, so over F each is at most its largest value at F's corners. The triangle
  can meet the beam only if for every edge some corner has e_i >= 0, and its plane cuts the segment from L to
  some point of F at t in (EPS_LIGHT, 1 - eps), t = w / q: max q (1 - eps) > w > EPS_LIGHT min q;
- directional light: the projected edge functions and the height of the triangle's plane above the receiver's
  are linear on the plane across the light: some corner inside each edge, and some corner where the triangle
  lies above the receiver by more than eps (the ray test's tie, `TIE_ULPS` ulps).

eps is the shadow rays' own (EPS_SURFACE, the tie) for triangles of other objects; for the footprint's own
object it is at least the width of a reference footprint (`NEAR_FOOTPRINTS`; the caller passes the pixel's, so
that nested footprints get the same slack): over a footprint the planes of a curved surface's neighbouring
triangles rise a little above the footprint's plane, and would flag every crease of a smooth mesh. Known misses:
a caster of the footprint's own object within that distance of it, a receiver that curves away from its
triangle's plane inside the footprint, and light that the shading normal turns away inside it (a terminator).

Both are necessary conditions, so the test never misses a caster (it may pass one whose vertex only comes
near the beam). A lane asks one of two questions (the `lit` flag of its sample): a lit sample's patch may be
partly shadowed by any triangle (`BLOCKER`); a shadowed one may see light through a gap only where a
light-silhouette edge crosses the beam (`LIGHT_SILHOUETTE`): a boundary edge, or one whose two triangles face
the light differently. Edge i can cross the beam only if, besides, some corner lies on its far side (its edge
value <= 0), the same edge values read the other way; and light can also pass where an occluder's crossing
leaves the beam's span inside the footprint (it passes through the receiver), so such a triangle counts too.

A beam is binned into the cell of its centre and tested against that cell's list only (so its answer does
not depend on the beams binned with it), in cells whose triangle lists were grown by `BEAM_DILATE` cells
(`build_beam_tiles`): a triangle that meets a beam whose corners stay within the cell so grown is in its list.
A beam that leaves it (a large footprint, a patch near the light or across a cube face), or whose corner rays
miss its plane, is flagged without a test (its question's bit and `UNTESTED`) and counted (``overflow``): the
test only adds flags.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from jaxss.trace._bundle import bin_ranges, bundle_occluded, count_entries, morton
from jaxss.trace._camera import CameraFrame
from jaxss.trace._light_tiles import (
    _MARGIN,
    EPS_LIGHT,
    EPS_SURFACE,
    LightTiles,
    _face_cells,
    _light_ranges,
    _records,
    light_grid,
)
from jaxss.trace._pad import bucket, fine_bucket
from jaxss.trace._sun_tiles import TIE_ULPS, SunTiles, _build, _cell, _project

BEAM_DILATE = 0.25  # cells: every triangle is also listed in the cells within this distance of its own
BLOCKER = 1  # bit: a triangle may cross the beam of a lit sample (part of its patch may lie in shadow)
LIGHT_SILHOUETTE = 2  # bit: a light-silhouette triangle may cross the beam of a shadowed sample (light may pass)
UNTESTED = 4  # bit: the beam left its grown cell (or a corner ray missed its plane): flagged untested
# footprint widths: a triangle of the footprint's own object must cross this far from it to count (the surface's
# own curvature over the footprint: the planes of a concave neighbourhood rise a little above the footprint)
NEAR_FOOTPRINTS = 1.0


class BeamTiles(NamedTuple):
    """A shadow-casting light's cells for beams: its records, binned with grown ranges. T rows + 1 dummy."""

    tiles: LightTiles | SunTiles  # point light: a cube of cells; directional: a grid across the light
    silhouette: Int[Array, " T1"]  # bit i: edge i (opposite corner i) is a light-silhouette edge (no neighbour,
    # or a neighbour facing the light the other way)
    obj: Int[Array, " T1"]  # each triangle's object (-1: the dummy)


def _silhouette(side, tri_adj):
    """[T + 1] int32: bit i where edge i has no neighbour or a neighbour on the other `side` [T] (the dummy: 0)."""
    t = side.shape[0]
    adj = jnp.full((t, 3), -1, jnp.int32).at[: tri_adj.shape[0]].set(tri_adj[:t])
    sil = (adj < 0) | (side[jnp.maximum(adj, 0)] != side[:, None])
    bits = jnp.sum(sil.astype(jnp.int32) << jnp.arange(3, dtype=jnp.int32), axis=1)
    return jnp.concatenate([bits, jnp.zeros((1,), jnp.int32)])


@jax.jit
def _facing_point(tv, light):
    n = jnp.cross(tv[:, 1] - tv[:, 0], tv[:, 2] - tv[:, 0])
    return jnp.sum(n * (tv[:, 0] - light), axis=1) < 0  # the light on the front (counter-clockwise) side


@jax.jit
def _facing_sun(tv, l_dir):
    n = jnp.cross(tv[:, 1] - tv[:, 0], tv[:, 2] - tv[:, 0])
    return jnp.sum(n * l_dir, axis=1) > 0


def build_beam_tiles(tri_verts, tri_adj, tri_obj, light=None, to_light=None, grid: int | None = None) -> BeamTiles:
    """The cells of one shadow-casting light for `light_beams` / `sun_beams` (on the device, once per light).

    Args:
        tri_verts: [T, 3, 3] world-space corners in triangle order (`Geometry.tri_verts`).
        tri_adj: [T, 3] the neighbour across each edge (`edge_neighbours`), -1: none.
        tri_obj: [T] each triangle's object.
        light: [3] a point light's position; or None with `to_light`.
        to_light: [3] a directional light's direction towards the light.
        grid: cells per edge (static, a power of two); None: `light_grid(T)`, as the shadow rays' cells.

    Returns:
        `BeamTiles`; the entry capacity is planned from an exact count (``bins.status`` is 0).
    """
    tv = jnp.asarray(tri_verts, jnp.float32).reshape(-1, 3, 3)
    t = tv.shape[0]
    g = light_grid(t) if grid is None else int(grid)
    adj = jnp.asarray(tri_adj, jnp.int32)
    if light is not None:
        lp = jnp.asarray(light, jnp.float32)
        records, ok, lost = _records(tv, lp)
        ranges = _light_ranges(tv, ok, lp, g, margin=_MARGIN + 2.0 * BEAM_DILATE / g)
        n_cells, side = 6 * g * g, _facing_point(tv, lp)
    else:
        l_dir = jnp.asarray(to_light, jnp.float32)
        l_dir = l_dir / jnp.linalg.norm(l_dir)
        frame, centre, lo, inv_cell, records, ranges, lost = _build(tv, l_dir, g, dilate=BEAM_DILATE)
        n_cells, side = g * g, _facing_sun(tv, l_dir)
    need = int(count_entries(*ranges[1:5], ranges[6]))
    cap, items = fine_bucket(max(need, 1)), bucket(max(need, 1))
    bins = bin_ranges(*ranges, n_cells=n_cells, grid_w=g, n_tris=t, capacity=cap, item_capacity=items, order="morton")
    if light is not None:
        tiles = LightTiles(lp, records, bins, lost)
    else:
        tiles = SunTiles(frame, centre, lo, inv_cell, records, bins, lost)
    obj = jnp.full((t + 1,), -1, jnp.int32).at[: min(t, len(tri_obj))].set(jnp.asarray(tri_obj, jnp.int32)[:t])
    return BeamTiles(tiles, _silhouette(side, adj), obj)


def beam_footprints(
    frame: CameraFrame, xy: Float[Array, "N 2"], half, tri_verts: Float[Array, "N 3 3"]
) -> tuple[Float[Array, "N 4 3"], Bool[Array, " N"]]:
    """The corners of squares of half-size `half` px around `xy`, cut with the planes of triangles `tri_verts`.

    Args:
        frame: the camera.
        xy: [N, 2] the squares' centres in pixels.
        half: their half-size in pixels.
        tri_verts: [N, 3, 3] the corners of each square's triangle (its sample's), whose plane is cut.

    Returns:
        (corners [N, 4, 3] in world space, ok [N]: all four corner rays meet the plane in front of the camera).
    """
    a, b, c = tri_verts[:, 0], tri_verts[:, 1], tri_verts[:, 2]
    n = jnp.cross(b - a, c - a)
    num = jnp.sum(n * (a - frame.origin), axis=-1)  # [N]
    corners, ok = [], jnp.ones(xy.shape[:1], bool)
    for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        p = xy + half * jnp.asarray([sx, sy], xy.dtype)
        u = 2.0 * p[:, 0] / frame.size[0] - 1.0
        v = 1.0 - 2.0 * p[:, 1] / frame.size[1]
        r = frame.forward + u[:, None] * frame.right + v[:, None] * frame.up
        den = jnp.sum(n * r, axis=-1)
        t = num / jnp.where(den != 0, den, 1.0)
        ok &= (den != 0) & (t > 0) & jnp.isfinite(t)
        corners.append(frame.origin + jnp.where(ok, t, 0.0)[:, None] * r)
    return jnp.stack(corners, axis=1), ok


def _near(ref):
    """[N] `NEAR_FOOTPRINTS` widths (the longer diagonal) of the reference footprints `ref` [N, 4, 3]."""
    a = jnp.sum((ref[:, 0] - ref[:, 2]) ** 2, axis=-1)
    b = jnp.sum((ref[:, 1] - ref[:, 3]) ** 2, axis=-1)
    return NEAR_FOOTPRINTS * jnp.sqrt(jnp.maximum(a, b))


def _bits(hit, lit, sil, cut, ends):
    """The lane's bit for crossings `hit` [P, C, R]: BLOCKER for a lit lane; for a shadowed one LIGHT_SILHOUETTE
    where a silhouette edge i (bit i of `sil` [P, C, 1]) can cross the beam (`cut[i]`: some corner on its far side)
    or the triangle's crossing can leave the beam's span inside the footprint (`ends`: it passes through the
    receiver, or behind the light)."""
    crossing = ends
    for i in range(3):
        crossing = crossing | (((sil >> i) & 1).astype(bool) & cut[i])
    return jnp.where(hit, jnp.where(lit, BLOCKER, jnp.where(crossing, LIGHT_SILHOUETTE, 0)), 0)


def _finish(bits, counters, active, fits, lit):
    """Flag the lanes that could not be tested (their question's bit) and count them."""
    lost = active & ~fits
    bits = bits | jnp.where(lost, jnp.where(lit, BLOCKER, LIGHT_SILHOUETTE) | UNTESTED, 0)
    return bits, {**counters, "overflow": jnp.sum(lost, dtype=jnp.int32)}


@partial(jax.jit, static_argnames=("rays_per_block", "chunk"))
def light_beams(
    bt: BeamTiles,
    corners: Float[Array, "N 4 3"],
    own_tri: Int[Array, " N"],
    lit: Bool[Array, " N"],
    active: Bool[Array, " N"],
    ref: Float[Array, "N 4 3"] | None = None,
    rays_per_block: int = 32,
    chunk: int = 512,
) -> tuple[Int[Array, " N"], dict]:
    """Beam bits towards a point light for footprints `corners` (module docstring).

    Args:
        bt: the light's `BeamTiles` (a point light's).
        corners: [N, 4, 3] each footprint's corners (`beam_footprints`), in order around it.
        own_tri: [N] the triangle each footprint lies on (skipped), or -1.
        lit: [N] bool: the lane's sample is lit (BLOCKER asked), else shadowed (LIGHT_SILHOUETTE asked).
        active: [N] bool; inactive lanes are not tested and get 0.
        ref: [N, 4, 3] the reference footprints whose width and distance set the own-object slack (None: the
            footprints themselves). Footprints nested on one plane that share a reference get the same slack, so a
            larger one's "no" answers for the smaller ones inside it.
        rays_per_block, chunk: static, as for `light_occluded`.

    Returns:
        (int32 [N] bits (`BLOCKER`, `LIGHT_SILHOUETTE`, `UNTESTED`), counters: `light_occluded`'s and
        ``overflow``, the lanes flagged untested).
    """
    lt = bt.tiles
    g = lt.grid
    d = corners - lt.light  # [N, 4, 3]
    dc = jnp.mean(d, axis=1)
    ref = corners if ref is None else ref
    # own object: crossings nearer the footprint than its width (as a share of the way to the light) are its own
    rc = jnp.mean(ref, axis=1) - lt.light
    near = jnp.maximum(EPS_SURFACE, _near(ref) / jnp.maximum(jnp.sqrt(jnp.sum(rc * rc, axis=-1)), 1e-30))
    own_obj = bt.obj[jnp.where(own_tri >= 0, own_tri, bt.obj.shape[0] - 1)]
    face, cx, cy = _face_cells(dc, g)
    axis, s = face // 2, jnp.where(face % 2 == 1, -1.0, 1.0)
    comp = lambda k: jnp.take_along_axis(d, ((axis + k) % 3)[:, None, None], axis=-1)[..., 0]  # noqa: E731
    m = s[:, None] * comp(0)
    safe = jnp.where(m > 0, m, 1.0)
    u, v = comp(1) / safe, comp(2) / safe
    dil = 2.0 * BEAM_DILATE / g
    fits = jnp.all(m > 0, axis=1)
    for val, c in ((u, cx), (v, cy)):
        lo = -1.0 + 2.0 * c.astype(d.dtype) / g
        fits &= jnp.all((val >= (lo - dil)[:, None]) & (val <= (lo + 2.0 / g + dil)[:, None]), axis=1)

    def cross(tris, rays):
        ok = rays >= 0
        j = jnp.maximum(rays, 0)
        dd = jnp.where(ok[..., None, None], d[j], 0.0)  # [P, R, 4, 3]: an empty lane never crosses
        rec = lt.records[tris][:, :, None, :]  # [P, C, 1, 13]

        def dots(col, k):
            return (
                rec[..., col] * dd[:, None, :, k, 0]
                + rec[..., col + 1] * dd[:, None, :, k, 1]
                + rec[..., col + 2] * dd[:, None, :, k, 2]
            )

        inside, cut = None, []
        for col in (0, 3, 6):
            e = [dots(col, k) for k in range(4)]
            best = jnp.maximum(jnp.maximum(e[0], e[1]), jnp.maximum(e[2], e[3])) >= 0
            cut.append(jnp.minimum(jnp.minimum(e[0], e[1]), jnp.minimum(e[2], e[3])) <= 0)
            inside = best if inside is None else inside & best
        q = [dots(9, k) for k in range(4)]
        qmax = jnp.maximum(jnp.maximum(q[0], q[1]), jnp.maximum(q[2], q[3]))
        qmin = jnp.minimum(jnp.minimum(q[0], q[1]), jnp.minimum(q[2], q[3]))
        w = rec[..., 12]
        same = (bt.obj[tris][:, :, None] == own_obj[j][:, None, :]) & ok[:, None, :]
        eps = jnp.where(same, near[j][:, None, :], EPS_SURFACE)
        hit = inside & (qmax * (1.0 - eps) > w) & (EPS_LIGHT * qmin < w)
        ends = (qmin * (1.0 - eps) <= w) | (EPS_LIGHT * qmax >= w)
        hit &= tris[:, :, None] != jnp.where(ok, own_tri[j], -2)[:, None, :]
        return _bits(hit, (lit[j] & ok)[:, None, :], bt.silhouette[tris][:, :, None], cut, ends)

    cell = face * g * g + morton(cx, cy)
    bits, counters = bundle_occluded(
        lt.bins,
        cell,
        active & fits,
        cross,
        n_cells=6 * g * g,
        dummy=lt.records.shape[0] - 1,
        rays_per_block=rays_per_block,
        chunk=chunk,
        bits=2,
        own_cell=True,
    )
    return _finish(bits, counters, active, fits, lit)


@partial(jax.jit, static_argnames=("rays_per_block", "chunk"))
def sun_beams(
    bt: BeamTiles,
    corners: Float[Array, "N 4 3"],
    own_tri: Int[Array, " N"],
    lit: Bool[Array, " N"],
    active: Bool[Array, " N"],
    ref: Float[Array, "N 4 3"] | None = None,
    rays_per_block: int = 32,
    chunk: int = 512,
) -> tuple[Int[Array, " N"], dict]:
    """Prism bits along a directional light for footprints `corners`: `light_beams` for a directional light.

    Args:
        bt: the light's `BeamTiles` (a directional light's).
        corners, own_tri, lit, active, ref, rays_per_block, chunk: as for `light_beams` (the reference also sets
            the tie's magnitude).

    Returns:
        (int32 [N] bits, counters), as `light_beams`.
    """
    st = bt.tiles
    g = st.grid
    x, y, z = _project(st.frame, st.centre, corners)  # [N, 4] each
    ref = corners if ref is None else ref
    rx, ry, rz = _project(st.frame, st.centre, ref)
    mag = jnp.max(jnp.maximum(jnp.maximum(jnp.abs(rx), jnp.abs(ry)), jnp.abs(rz)), axis=1)
    near = _near(ref)  # own object: heights above the footprint below its width are its own curvature
    own_obj = bt.obj[jnp.where(own_tri >= 0, own_tri, bt.obj.shape[0] - 1)]
    cx = _cell(jnp.mean(x, axis=1), st.lo[0], st.inv_cell, g)
    cy = _cell(jnp.mean(y, axis=1), st.lo[1], st.inv_cell, g)
    fits = jnp.ones(cx.shape, bool)
    size = 1.0 / st.inv_cell
    for val, c, lo0 in ((x, cx, st.lo[0]), (y, cy, st.lo[1])):
        lo = jnp.where(c == 0, -jnp.inf, lo0 + (c - BEAM_DILATE) * size)  # edge cells hold what lies beyond
        hi = jnp.where(c == g - 1, jnp.inf, lo0 + (c + 1 + BEAM_DILATE) * size)
        fits &= jnp.all((val >= lo[:, None]) & (val <= hi[:, None]), axis=1)

    def cross(tris, rays):
        ok = rays >= 0
        j = jnp.maximum(rays, 0)
        rec = st.records[tris][:, :, None, :]  # [P, C, 1, 18]
        xs, ys = x[j][:, None], y[j][:, None]  # [P, 1, R, 4]
        zs = jnp.where(ok[:, :, None], z[j], jnp.inf)[:, None]  # an empty lane is above everything
        col = lambda i: rec[..., i, None]  # noqa: E731  [P, C, 1, 1]
        inside, cut = None, []
        for k in range(3):
            px, py, ex, ey = col(4 * k), col(4 * k + 1), col(4 * k + 2), col(4 * k + 3)
            e = ex * (ys - py) - ey * (xs - px)  # [P, C, R, 4]
            best = jnp.maximum(jnp.maximum(e[..., 0], e[..., 1]), jnp.maximum(e[..., 2], e[..., 3])) >= 0
            cut.append(jnp.minimum(jnp.minimum(e[..., 0], e[..., 1]), jnp.minimum(e[..., 2], e[..., 3])) <= 0)
            inside = best if inside is None else inside & best
        t = col(14) + col(15) * (xs - col(12)) + col(16) * (ys - col(13)) - zs
        tmax = jnp.maximum(jnp.maximum(t[..., 0], t[..., 1]), jnp.maximum(t[..., 2], t[..., 3]))
        tmin = jnp.minimum(jnp.minimum(t[..., 0], t[..., 1]), jnp.minimum(t[..., 2], t[..., 3]))
        tie = TIE_ULPS * jnp.finfo(jnp.float32).eps * jnp.maximum(rec[..., 17], mag[j][:, None, :])
        same = (bt.obj[tris][:, :, None] == own_obj[j][:, None, :]) & ok[:, None, :]
        tie = jnp.where(same, jnp.maximum(tie, near[j][:, None, :]), tie)
        hit = inside & (tmax > tie) & (rec[..., 17] > 0)
        hit &= tris[:, :, None] != jnp.where(ok, own_tri[j], -2)[:, None, :]
        return _bits(hit, (lit[j] & ok)[:, None, :], bt.silhouette[tris][:, :, None], cut, tmin <= tie)

    bits, counters = bundle_occluded(
        st.bins,
        morton(cx, cy),
        active & fits,
        cross,
        n_cells=g * g,
        dummy=st.records.shape[0] - 1,
        rays_per_block=rays_per_block,
        chunk=chunk,
        bits=2,
        own_cell=True,
    )
    return _finish(bits, counters, active, fits, lit)


def beam_bits(bt: BeamTiles, corners, own_tri, lit, active, ref=None, rays_per_block: int = 32, chunk: int = 512):
    """`light_beams` or `sun_beams`, as `bt`'s light is a point or a directional light (static: its type).

    Args:
        bt: the light's `BeamTiles`.
        corners, own_tri, lit, active, ref: [N, 4, 3], [N], [N], [N], [N, 4, 3] or None, as for `light_beams`.
        rays_per_block, chunk: static, as for `light_beams`.

    Returns:
        (int32 [N] bits, counters), as `light_beams`.
    """
    query = light_beams if isinstance(bt.tiles, LightTiles) else sun_beams
    return query(bt, corners, own_tri, lit, active, ref, rays_per_block=rays_per_block, chunk=chunk)
