"""Shadow rays towards a point light as coherent bundles: triangles binned into the cells of a cube around the light.

Every shadow ray towards a point light L ends at L, so seen from L the rays are a bundle with one origin, like
camera rays. `build_light_tiles` (once per scene and light, on the device) bins the triangles into the G x G
cells of each of the six faces of a cube around L; `light_occluded` bins the shadow rays into the same cells,
groups them into blocks of R rays and tests every (block, work item) pair with the shared-origin test of the
camera path, with any-hit semantics.

The test. With a, b, c the corners relative to L, a segment from L along d = o - L (o the shadow ray's origin)
crosses the triangle's interior when the three edge-plane products d . (b x c), d . (c x a), d . (a x b) share
the sign of V = a . (b x c). Each edge's normal is computed once for the edge in one orientation (from its
lexicographically lower end, as p x (q - p)) and negated for the other, so twin edges of neighbouring
triangles carry exactly negated normals and the decision is watertight. Where it crosses is taken from the
triangle's plane, N = (b - a) x (c - a) and w = N . a (oriented w >= 0): the crossing is at t = w / (N . d)
along d, t = 1 at o. The ray is occluded when
some triangle crosses it with t in (EPS_LIGHT, 1 - EPS_SURFACE): the first bound is the BVH shader's own
relative epsilon at the light, the second keeps the shaded surface's own neighbourhood out, which float32
cannot resolve from the light at 8 ulps of offset. The triangle the ray starts on is skipped by index.

Contract against `any_hit` from o towards L with t_max = |L - o| (1 - EPS_LIGHT): the same occlusion on every
ray, except ties: rays whose occluders all lie within EPS_SURFACE |L - o| of o, or cross the segment within
rounding of a triangle edge.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from jaxss.trace._bundle import (
    Bins,
    bin_ranges,
    bundle_occluded,
    canonical_edge_normal,
    count_entries,
    morton,
)
from jaxss.trace._pad import bucket, fine_bucket

EPS_LIGHT = 1e-5  # relative: crossings this close to the light are ignored (as the BVH shader's t_max does)
EPS_SURFACE = 1e-5  # relative: crossings this close to the shadow ray's origin are ties
_MARGIN = 1e-5  # cell-range margin in face coordinates ([-1, 1])
_AXES = ((0, 1, 2), (1, 2, 0), (2, 0, 1))  # (major, u, v) per axis


class LightTiles(NamedTuple):
    """A point light's cube of cells and the triangle records of its shadow test. T triangle rows + 1 dummy."""

    light: Float[Array, " 3"]
    records: Float[Array, "T1 13"]  # oriented edge normals (9), plane normal N (3), w = N . a; dummy never hits
    bins: Bins  # 6 G^2 cells: face-major, then rows of G cells
    n_lost: Array | int = 0  # triangles whose float32 record over- or underflowed: they could never block

    @property
    def grid(self) -> int:
        """Cells per cube-face edge G (static: from the array shapes)."""
        return int(round(((self.bins.cell_start.shape[0] - 1) // 6) ** 0.5))


def _cross(p, q):
    return jnp.stack(
        [p[..., 1] * q[..., 2] - p[..., 2] * q[..., 1],
         p[..., 2] * q[..., 0] - p[..., 0] * q[..., 2],
         p[..., 0] * q[..., 1] - p[..., 1] * q[..., 0]],
        axis=-1,
    )  # fmt: skip


def _dot(p, q):
    return p[..., 0] * q[..., 0] + p[..., 1] * q[..., 1] + p[..., 2] * q[..., 2]


def _face_cells(rel, grid):
    """Face (0..5: +x, -x, +y, -y, +z, -z) and cell (x, y) of directions rel [..., 3] (major axis, ties low)."""
    ab = jnp.abs(rel)
    axis = jnp.where(
        (ab[..., 0] >= ab[..., 1]) & (ab[..., 0] >= ab[..., 2]), 0, jnp.where(ab[..., 1] >= ab[..., 2], 1, 2)
    )
    m = jnp.take_along_axis(ab, axis[..., None], -1)[..., 0]
    neg = jnp.take_along_axis(rel, axis[..., None], -1)[..., 0] < 0
    ui = jnp.where(axis == 0, 1, jnp.where(axis == 1, 2, 0))
    vi = jnp.where(axis == 0, 2, jnp.where(axis == 1, 0, 1))
    safe = jnp.where(m > 0, m, 1.0)
    u = jnp.take_along_axis(rel, ui[..., None], -1)[..., 0] / safe
    v = jnp.take_along_axis(rel, vi[..., None], -1)[..., 0] / safe
    cx = jnp.clip(jnp.floor((u + 1) * 0.5 * grid), 0, grid - 1).astype(jnp.int32)
    cy = jnp.clip(jnp.floor((v + 1) * 0.5 * grid), 0, grid - 1).astype(jnp.int32)
    face = 2 * axis + neg
    return face, cx, cy


@jax.jit
def _records(tri_verts, light):
    """[T + 1, 13] shadow-test records (see the module docstring); degenerate and edge-on triangles never hit."""
    v = tri_verts
    rel = v - light
    cols = []
    for i, j in ((1, 2), (2, 0), (0, 1)):  # edge opposite corner 0, 1, 2
        cols.append(canonical_edge_normal(rel[:, i], rel[:, j], v[:, i], v[:, j]))
    a = rel[:, 0]
    n_plane = _cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    w = _dot(n_plane, a)
    sgn = jnp.where(w < 0, -1.0, 1.0)[:, None]
    ok = (w != 0) & jnp.isfinite(w) & jnp.all(jnp.isfinite(n_plane), -1)
    rec = jnp.concatenate([cols[0] * sgn, cols[1] * sgn, cols[2] * sgn, n_plane * sgn, (w * sgn[:, 0])[:, None]], -1)
    rec = jnp.where(ok[:, None], rec, 0.0)  # w = 0: never crosses (see `_cross_test`)
    # dropped although not edge-on to the light (w = 0 exactly): its float32 record over- or underflowed
    lost = jnp.sum(~ok & (w != 0), dtype=jnp.int32)
    return jnp.concatenate([rec, jnp.zeros((1, 13), rec.dtype)], 0), ok, lost


@partial(jax.jit, static_argnames=("grid", "margin"))
def _light_ranges(tri_verts, ok, light, grid, margin=_MARGIN):
    """Each triangle's cell rectangle on each cube face, grown by `margin` face units (static; `bin_ranges`' input)."""
    tri = tri_verts - light  # [T, 3, 3]
    t = tri.shape[0]
    base, x0, x1, y0, y1, keep = [], [], [], [], [], []
    for axis, (ma, ua, va) in enumerate(_AXES):
        for neg in (0, 1):
            s = -1.0 if neg else 1.0
            m = s * tri[..., ma]  # [T, 3]
            any_pos = jnp.any(m > 0, -1)
            all_pos = jnp.all(m > 0, -1)
            safe = jnp.where(m > 0, m, 1.0)
            u = tri[..., ua] / safe
            v = tri[..., va] / safe
            big = jnp.float32(2.0)
            umin = jnp.where(all_pos, jnp.min(u, -1), -big)
            umax = jnp.where(all_pos, jnp.max(u, -1), big)
            vmin = jnp.where(all_pos, jnp.min(v, -1), -big)
            vmax = jnp.where(all_pos, jnp.max(v, -1), big)
            cell = lambda x: jnp.clip(jnp.floor((x + 1) * 0.5 * grid), 0, grid - 1).astype(jnp.int32)  # noqa: E731
            x0.append(cell(umin - margin))
            x1.append(cell(umax + margin))
            y0.append(cell(vmin - margin))
            y1.append(cell(vmax + margin))
            keep.append(
                ok
                & any_pos
                & (umax >= -1 - margin)
                & (umin <= 1 + margin)
                & (vmax >= -1 - margin)
                & (vmin <= 1 + margin)
            )
            base.append(jnp.full((t,), (2 * axis + neg) * grid * grid, jnp.int32))
    # Ranges ordered by triangle, then face: triangles stay in ascending order within every cell.
    st = lambda xs: jnp.stack(xs, 1).reshape(-1)  # noqa: E731
    owner = jnp.repeat(jnp.arange(t, dtype=jnp.int32), 6)
    return st(base), st(x0), st(x1), st(y0), st(y1), owner, st(keep)


def light_grid(n_triangles: int, limit: int = 128) -> int:
    """The default cells per cube-face edge for `n_triangles`: sqrt(T) / 2 up to a power of two, 8 to `limit`."""
    g = 8
    while g < limit and g < (n_triangles**0.5) / 2:
        g *= 2
    return g


def build_light_tiles(tri_verts, light, grid: int | None = None) -> LightTiles:
    """Bin the scene's triangles into the cube of cells around a point light (on the device, once per light).

    Args:
        tri_verts: [T, 3, 3] world-space corners in triangle order (`Geometry.tri_verts`: padded to a bucket,
            degenerate rows never hit), float32 on the device; row k of the records is triangle k.
        light: [3] the light's position.
        grid: cells per cube-face edge (static; a power of two, for the Morton order of cells); None:
            `light_grid(T)`.

    Returns:
        `LightTiles`; the entry capacity is planned from an exact count, so `bins.status` is 0; ``n_lost``
        counts the triangles the test cannot use although they are not edge-on to the light (a scene far too
        large or too small around it; `jaxss.render.compile_scene` stops on any).
    """
    tv = jnp.asarray(tri_verts, jnp.float32).reshape(-1, 3, 3)
    lp = jnp.asarray(light, jnp.float32)
    t = tv.shape[0]
    g = light_grid(t) if grid is None else int(grid)
    records, ok, lost = _records(tv, lp)
    ranges = _light_ranges(tv, ok, lp, g)
    need = int(count_entries(*ranges[1:5], ranges[6]))
    cap, items = fine_bucket(max(need, 1)), bucket(max(need, 1))
    bins = bin_ranges(*ranges, n_cells=6 * g * g, grid_w=g, n_tris=t, capacity=cap, item_capacity=items, order="morton")
    return LightTiles(lp, records, bins, lost)


def _cross_test(rec, d, own_tri, tris):
    """[P, C, R] whether segment L + t d, t in (EPS_LIGHT, 1 - EPS_SURFACE), crosses each triangle."""

    def dots(j):
        return (
            rec[:, :, None, j] * d[:, None, :, 0]
            + rec[:, :, None, j + 1] * d[:, None, :, 1]
            + rec[:, :, None, j + 2] * d[:, None, :, 2]
        )

    e0, e1, e2, q = dots(0), dots(3), dots(6), dots(9)
    w = rec[:, :, None, 12]
    inside = (e0 >= 0) & (e1 >= 0) & (e2 >= 0)
    between = (w > EPS_LIGHT * q) & (w < (1.0 - EPS_SURFACE) * q)
    return inside & between & (tris[:, :, None] != own_tri[:, None, :])


@partial(jax.jit, static_argnames=("rays_per_block", "chunk"))
def light_occluded(
    lt: LightTiles,
    origins: Float[Array, "N 3"],
    own_tri: Int[Array, " N"],
    active: Bool[Array, " N"],
    rays_per_block: int = 32,
    chunk: int = 512,
) -> tuple[Bool[Array, " N"], dict]:
    """Whether the segment from each origin to the light is blocked (shadow rays), through the light's cube cells.

    Args:
        lt: the light's `LightTiles`.
        origins: [N, 3] shadow-ray origins (offset off their surfaces as the shader does).
        own_tri: [N] the triangle each origin lies on (skipped), or -1.
        active: [N] bool; inactive rays are not traced and report not occluded.
        rays_per_block: static rays per block R.
        chunk: static (block, item) pairs per loop iteration.

    Returns:
        (occluded [N] bool, counters: ``pairs``, ``lanes`` (ray-triangle tests computed, the last chunk's
        padding included), ``groups`` and ``iterations`` as device scalars).
    """
    g = lt.grid
    d_all = origins - lt.light[None, :]
    face, cx, cy = _face_cells(d_all, g)

    def cross(tris, rays):
        ok = rays >= 0
        safe = jnp.maximum(rays, 0)
        d = jnp.where(ok[..., None], d_all[safe], 0.0)  # [P, R, 3]: an empty lane's zero segment never crosses
        return _cross_test(lt.records[tris], d, jnp.where(ok, own_tri[safe], -2), tris)

    return bundle_occluded(
        lt.bins,
        face * g * g + morton(cx, cy),
        active,
        cross,
        n_cells=6 * g * g,
        dummy=lt.records.shape[0] - 1,
        rays_per_block=rays_per_block,
        chunk=chunk,
    )
