"""Shadow rays towards a directional light as coherent bundles: triangles binned in a grid across the light.

Every shadow ray towards a directional light has the same direction l, so seen along l the rays are points of
one plane. `build_sun_tiles` (once per scene and light, on the device) projects the triangles onto the plane
perpendicular to l and bins them into a G x G grid over the scene's projected bounds; `sun_occluded` bins the
shadow rays' origins into the same grid, groups them into blocks of R rays and tests every (block, work item)
pair, with any-hit semantics.

The test, in the light's frame (e1, e2, l, centred on the scene): a ray from o along l crosses a triangle
when its projected origin (x, y) lies inside the projected triangle, by three 2-D edge functions
E = dx (y - py) - dy (x - px). Each edge's (px, py, dx, dy) is taken from its lexicographically lower end in
world space and the sign of the triangle's projected area is applied after, so twin edges of neighbouring
triangles evaluate exactly negated values and the decision is watertight. The crossing's height along l is
interpolated on the projected triangle, z(x, y) = z0 + gx (x - x0) + gy (y - y0), and the ray is occluded
when t = z(x, y) - z_o exceeds TIE_ULPS ulps of the larger of the triangle's and the origin's coordinates
(both are computed to a few ulps of them). The triangle the ray starts on is skipped by index.

Contract against `any_hit` from o along l with t_max = inf: the same occlusion on every ray, except ties:
rays whose occluders all lie within that bound of o, or whose projected origin lies within rounding of a
projected triangle edge.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from jaxss.trace._bundle import Bins, bin_ranges, bundle_occluded, count_entries, lexicographic_lower, morton
from jaxss.trace._light_tiles import light_grid
from jaxss.trace._pad import bucket, fine_bucket

TIE_ULPS = 16  # crossings closer to the origin than this many ulps of the coordinates are ties
_MARGIN = 1e-6  # relative margin of the grid's bounds and of every triangle's cell range
_N_REC = 18


class SunTiles(NamedTuple):
    """A directional light's grid of cells and the triangle records of its shadow test. T rows + 1 dummy."""

    frame: Float[Array, "3 3"]  # rows e1, e2, l (l: unit, towards the light)
    centre: Float[Array, " 3"]  # the scene's centre, subtracted before projecting
    lo: Float[Array, " 2"]  # the grid's lower corner in (x, y)
    inv_cell: Float[Array, ""]  # cells per unit length
    records: Float[Array, "T1 18"]  # 3 edges (px, py, dx, dy), x0, y0, z0, gx, gy, magnitude; dummy never hits
    bins: Bins  # G^2 cells in Morton order
    n_lost: Array | int = 0  # triangles whose float32 record over- or underflowed: they could never block

    @property
    def grid(self) -> int:
        """Cells per grid edge G (static: from the array shapes)."""
        return int(round((self.bins.cell_start.shape[0] - 1) ** 0.5))


def _frame(l_dir):
    """An orthonormal frame (e1, e2, l) with e1 x e2 = l, from the unit vector l."""
    ax = jnp.argmin(jnp.abs(l_dir))
    helper = jnp.zeros((3,), l_dir.dtype).at[ax].set(1.0)
    e1 = jnp.cross(helper, l_dir)
    e1 = e1 / jnp.linalg.norm(e1)
    e2 = jnp.cross(l_dir, e1)
    return jnp.stack([e1, e2, l_dir])


def _project(frame, centre, p):
    q = p - centre
    return tuple(q[..., 0] * frame[k, 0] + q[..., 1] * frame[k, 1] + q[..., 2] * frame[k, 2] for k in range(3))


def _cell(v, lo, inv_cell, grid):
    return jnp.clip(jnp.floor((v - lo) * inv_cell), 0, grid - 1).astype(jnp.int32)


@partial(jax.jit, static_argnames=("grid", "dilate"))
def _build(tri_verts, l_dir, grid, dilate=0.0):
    """The light's frame, the records, the grid, and each triangle's cell range grown by `dilate` cells (static)."""
    v = tri_verts
    ok_rows = jnp.all(jnp.isfinite(v), axis=(1, 2))
    fin = jnp.where(ok_rows[:, None, None], v, 0.0)
    lo3 = jnp.min(jnp.where(ok_rows[:, None, None], fin, jnp.inf), axis=(0, 1))
    hi3 = jnp.max(jnp.where(ok_rows[:, None, None], fin, -jnp.inf), axis=(0, 1))
    centre = jnp.where(jnp.isfinite(lo3) & jnp.isfinite(hi3), 0.5 * (lo3 + hi3), 0.0)
    frame = _frame(l_dir)
    x, y, z = _project(frame, centre, fin)  # [T, 3] each
    area = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (y[:, 1] - y[:, 0]) * (x[:, 2] - x[:, 0])
    sgn = jnp.where(area < 0, -1.0, 1.0)
    edges = []
    for i, j in ((1, 2), (2, 0), (0, 1)):  # edge opposite corner 0, 1, 2, traversed i -> j
        lower = lexicographic_lower(fin[:, i], fin[:, j])
        px = jnp.where(lower, x[:, i], x[:, j])
        py = jnp.where(lower, y[:, i], y[:, j])
        dx = jnp.where(lower, x[:, j] - x[:, i], x[:, i] - x[:, j])
        dy = jnp.where(lower, y[:, j] - y[:, i], y[:, i] - y[:, j])
        s = jnp.where(lower, sgn, -sgn)  # the traversal's orientation, then the area's sign
        edges += [px, py, s * dx, s * dy]
    safe = jnp.where(area != 0, area, 1.0)
    gx = ((z[:, 1] - z[:, 0]) * (y[:, 2] - y[:, 0]) - (z[:, 2] - z[:, 0]) * (y[:, 1] - y[:, 0])) / safe
    gy = ((x[:, 1] - x[:, 0]) * (z[:, 2] - z[:, 0]) - (x[:, 2] - x[:, 0]) * (z[:, 1] - z[:, 0])) / safe
    mag = jnp.max(jnp.maximum(jnp.maximum(jnp.abs(x), jnp.abs(y)), jnp.abs(z)), axis=1)
    rec = jnp.stack(edges + [x[:, 0], y[:, 0], z[:, 0], gx, gy, mag], axis=1)
    ok = ok_rows & (area != 0) & jnp.isfinite(area) & jnp.isfinite(gx) & jnp.isfinite(gy)
    lost = jnp.sum(ok_rows & ~ok & (area != 0), dtype=jnp.int32)  # not edge-on, yet its record overflowed
    rec = jnp.where(ok[:, None], rec, 0.0)
    # The grid spans the middle 99.8% of the valid triangles' projected centroids (a few large triangles, such as
    # a floor, would otherwise spread the detail over a few cells), in square cells over the longer side. Any
    # bounds are correct: rays and triangle ranges beyond them are clipped to the edge cells alike.
    cxy = jnp.stack([jnp.mean(x, 1), jnp.mean(y, 1)], 1)
    q = jnp.nanquantile(jnp.where(ok[:, None], cxy, jnp.nan), jnp.asarray([0.001, 0.999]), axis=0)  # [2, 2]
    q = jnp.where(jnp.isfinite(q), q, 0.0)
    span = jnp.maximum(jnp.max(q[1] - q[0]), jnp.float32(1e-30))
    lo = q[0] - _MARGIN * span
    inv_cell = grid / (span * (1 + 4 * _MARGIN))
    m = _MARGIN * span + dilate / inv_cell
    cx0 = _cell(jnp.min(x, 1) - m, lo[0], inv_cell, grid)
    cx1 = _cell(jnp.max(x, 1) + m, lo[0], inv_cell, grid)
    cy0 = _cell(jnp.min(y, 1) - m, lo[1], inv_cell, grid)
    cy1 = _cell(jnp.max(y, 1) + m, lo[1], inv_cell, grid)
    records = jnp.concatenate([rec, jnp.zeros((1, _N_REC), rec.dtype)], 0)
    owner = jnp.arange(v.shape[0], dtype=jnp.int32)
    ranges = (jnp.zeros_like(owner), cx0, cx1, cy0, cy1, owner, ok)
    return frame, centre, lo, inv_cell, records, ranges, lost


def build_sun_tiles(tri_verts, to_light, grid: int | None = None) -> SunTiles:
    """Bin the scene's triangles into the grid across a directional light (on the device, once per light).

    Args:
        tri_verts: [T, 3, 3] world-space corners in triangle order (`Geometry.tri_verts`); row k of the records
            is triangle k; rows with a zero projected area (or not finite) never hit.
        to_light: [3] the direction towards the light (normalised here).
        grid: cells per grid edge (static; a power of two, for the Morton order of cells); None:
            `light_grid(T)`.

    Returns:
        `SunTiles`; the entry capacity is planned from an exact count, so `bins.status` is 0; ``n_lost``
        counts the triangles the test cannot use although their projection has an area (a scene far too large
        or too small; `jaxss.render.compile_scene` stops on any).
    """
    tv = jnp.asarray(tri_verts, jnp.float32).reshape(-1, 3, 3)
    l_dir = jnp.asarray(to_light, jnp.float32)
    l_dir = l_dir / jnp.linalg.norm(l_dir)
    t = tv.shape[0]
    g = light_grid(t) if grid is None else int(grid)
    frame, centre, lo, inv_cell, records, ranges, lost = _build(tv, l_dir, g)
    need = int(count_entries(*ranges[1:5], ranges[6]))
    cap, items = fine_bucket(max(need, 1)), bucket(max(need, 1))
    bins = bin_ranges(*ranges, n_cells=g * g, grid_w=g, n_tris=t, capacity=cap, item_capacity=items, order="morton")
    return SunTiles(frame, centre, lo, inv_cell, records, bins, lost)


def _cross_test(rec, x, y, z, mag, own, tris):
    """[P, C, R] whether the rays at projected (x, y, z) [P, R] cross the triangles of records rec [P, C, 18]."""

    def col(j):
        return rec[:, :, None, j]

    xb, yb = x[:, None, :], y[:, None, :]
    inside = None
    for k in range(3):
        px, py, dx, dy = col(4 * k), col(4 * k + 1), col(4 * k + 2), col(4 * k + 3)
        e = dx * (yb - py) - dy * (xb - px) >= 0
        inside = e if inside is None else inside & e
    t = col(14) + col(15) * (xb - col(12)) + col(16) * (yb - col(13)) - z[:, None, :]
    tie = TIE_ULPS * jnp.finfo(jnp.float32).eps * jnp.maximum(col(17), mag[:, None, :])
    live = col(17) > 0  # zero rows (the dummy, degenerate triangles) never hit
    return inside & (t > tie) & live & (tris[:, :, None] != own[:, None, :])


@partial(jax.jit, static_argnames=("rays_per_block", "chunk"))
def sun_occluded(
    st: SunTiles,
    origins: Float[Array, "N 3"],
    own_tri: Int[Array, " N"],
    active: Bool[Array, " N"],
    rays_per_block: int = 32,
    chunk: int = 512,
) -> tuple[Bool[Array, " N"], dict]:
    """Whether the ray from each origin towards the directional light is blocked, through the light's grid.

    Args:
        st: the light's `SunTiles`.
        origins: [N, 3] shadow-ray origins (offset off their surfaces as the shader does).
        own_tri: [N] the triangle each origin lies on (skipped), or -1.
        active: [N] bool; inactive rays are not traced and report not occluded.
        rays_per_block: static rays per block R.
        chunk: static (block, item) pairs per loop iteration.

    Returns:
        (occluded [N] bool, counters as `jaxss.trace.light_occluded`'s).
    """
    g = st.grid
    x, y, z = _project(st.frame, st.centre, origins)
    mag = jnp.maximum(jnp.maximum(jnp.abs(x), jnp.abs(y)), jnp.abs(z))
    cell = morton(_cell(x, st.lo[0], st.inv_cell, g), _cell(y, st.lo[1], st.inv_cell, g))

    def cross(tris, rays):
        ok = rays >= 0
        safe = jnp.maximum(rays, 0)
        own = jnp.where(ok, own_tri[safe], -2)
        zz = jnp.where(ok, z[safe], jnp.inf)  # an empty lane is above everything: never crossed
        return _cross_test(st.records[tris], x[safe], y[safe], zz, mag[safe], own, tris)

    return bundle_occluded(
        st.bins,
        cell,
        active,
        cross,
        n_cells=g * g,
        dummy=st.records.shape[0] - 1,
        rays_per_block=rays_per_block,
        chunk=chunk,
    )
