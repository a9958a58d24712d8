"""Conservative coverage of screen squares by the camera tiles' triangles: geometry that no sample needs to hit.

A camera ray through image-plane point (x, y) has the unnormalised direction r(x, y) = forward + sx right +
sy up (`jaxss.trace.CameraFrame`); the tile path's edge values e_i = (r . n_i) / V (`CameraTiles.planes`) are
linear in (x, y), the ray hits the triangle iff all three are >= 0, and their sum k is 1 / depth along the
forward axis at the triangle's plane (forward is a unit vector orthogonal to right and up). So over a square of
half-size h around c, e_i is largest at e_i(c) + h g_i, g_i = |d e_i / dx| + |d e_i / dy|, and:

- the triangle can overlap the square only if e_i(c) + h g_i >= 0 for all i and its screen box meets the
  square: the separating-axis test of two convex shapes on the three edge normals and the two screen axes,
  exact for triangles in front of the camera (conservative rasterization, Akenine-Moller and Aila 2005);
- its nearest point inside the square is no nearer than 1 / (k(c) + h g_k);
- edge i can cross the square only if, besides, e_i(c) <= h g_i.

`camera_coverage` asks this of every (square, tile triangle) pair over the tile lists, as `camera_closest_hit`
traces rays, and returns two bits per square (a lane): `OTHER_OBJECT`, a triangle of another object than the
lane's sample overlaps the square and can lie in front of the sample's surface there (every triangle when the
sample missed); `SILHOUETTE`, a silhouette edge of the sample's own object (an edge whose two triangles face the
camera differently, or a boundary edge) crosses the square and can lie in front; `LIGHT_CREASE`, an edge of the
sample's own object whose two triangles both face the camera but face a light differently (the plane of one turned
to it, the other's away: a point light's side of a plane is the same all over it) crosses the square and can lie
in front, so that part of the square's surface may face that light and part not. The sample's surface is the
plane of its triangle, at its farthest point over the square. Squares are grown by `COVERAGE_MARGIN_PX` (scaled
with the image above 512 pixels) for the float32 rounding of the edge values, and depths compared with a
relative slack `DEPTH_SLACK`: both only flag more. Known misses: a surface that curves away from its triangle's
plane inside the square, with a triangle of another object between that plane and the surface.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from jaxss.trace._bundle import pair_loop
from jaxss.trace._camera import CameraFrame
from jaxss.trace._camera_bins import screen_boxes
from jaxss.trace._geometry import Geometry
from jaxss.trace._tiles import CAMERA_CHUNK, CameraTiles

# Squares are grown by this many pixels, times max(1, image size / 512), for the float32 rounding of the edge
# values and screen boxes, which grows with the pixel coordinates (float32 steps of 3e-5 px below 512, 6e-5 px
# below 1024): `tests/trace/test_camera_coverage.py` places squares against edges at 1024 x 1024.
COVERAGE_MARGIN_PX = 5e-5
DEPTH_SLACK = 1e-4  # relative: in front when the nearest 1 / depth reaches (1 - slack) of the surface's farthest
OTHER_OBJECT = 1  # bit: a triangle of another object overlaps the square, possibly in front
SILHOUETTE = 2  # bit: a silhouette edge of the sample's own object crosses the square, possibly in front
LIGHT_CREASE = 4  # bit: an edge of the sample's own object where its faces turn to a light differently crosses it
_OBJ_SHIFT = 6  # CoverageTable.code: object << 6 | light-crease edge bits << 3 | silhouette edge bits


class CoverageTable(NamedTuple):
    """Per triangle, for one camera: what `camera_coverage` adds to the tile planes. T1 = the planes' rows."""

    slopes: Float[Array, "T1 8"]  # g_0, g_1, g_2, g_k (per pixel), then the screen box xmin, xmax, ymin, ymax
    code: Int[Array, " T1"]  # object << 6 | bit 3 + i: edge i is a light crease | bit i: a silhouette edge


@jax.jit
def coverage_table(
    geom: Geometry,
    tri_adj: Int[Array, "T 3"],
    tiles: CameraTiles,
    frame: CameraFrame,
    lights: tuple[Float[Array, "L 3"], Float[Array, "L 3"], Array] | None = None,
) -> CoverageTable:
    """The per-triangle slopes, screen boxes, silhouette and light-crease edges of one camera (a jitted pass).

    Args:
        geom: the scene geometry (its corners and objects in triangle order).
        tri_adj: [T, 3] the neighbour across each edge (`edge_neighbours`; edge i opposite corner i), -1: none.
        tiles: the camera's tiles (their edge planes).
        frame: the camera.
        lights: optional (positions [L, 3], directions [L, 3] (the light travels along), is_point [L] bool), as
            `DeviceScene` holds them: the lights whose creases are marked; None: none.

    Returns:
        `CoverageTable` over the planes' rows; rows that cannot be hit (zero planes, the dummy row) get an empty
        box, so they overlap nothing.
    """
    pl = tiles.planes
    n = pl.shape[0]
    m = min(n, geom.tri_verts.shape[0])
    w, h = frame.size[0], frame.size[1]
    inv = pl[:, 9]
    dx = [
        (pl[:, j] * frame.right[0] + pl[:, j + 1] * frame.right[1] + pl[:, j + 2] * frame.right[2]) * inv * (2 / w)
        for j in (0, 3, 6)
    ]
    dy = [
        (pl[:, j] * frame.up[0] + pl[:, j + 1] * frame.up[1] + pl[:, j + 2] * frame.up[2]) * inv * (-2 / h)
        for j in (0, 3, 6)
    ]
    g = [jnp.abs(a) + jnp.abs(b) for a, b in zip(dx, dy, strict=True)]
    gk = jnp.abs(dx[0] + dx[1] + dx[2]) + jnp.abs(dy[0] + dy[1] + dy[2])
    v = jnp.transpose(geom.tri_verts[:m], (1, 2, 0))  # [corner, component, m]
    o = frame.origin
    a, b, c = (tuple(v[i, j] - o[j] for j in range(3)) for i in range(3))
    box = screen_boxes(a, b, c, frame)[:4]
    inf = jnp.full((n - m,), jnp.inf, pl.dtype)
    xmin, xmax, ymin, ymax = (jnp.concatenate([x, s * inf]) for x, s in zip(box, (1, -1, 1, -1), strict=True))
    dead = inv == 0
    xmin, ymin = jnp.where(dead, jnp.inf, xmin), jnp.where(dead, jnp.inf, ymin)
    xmax, ymax = jnp.where(dead, -jnp.inf, xmax), jnp.where(dead, -jnp.inf, ymax)
    # silhouette edges: no neighbour, or a neighbour facing the camera the other way (the sign of V)
    adj = jnp.full((n, 3), -1, jnp.int32).at[:m].set(tri_adj[:m])
    side = jnp.sign(inv)
    nb = side[jnp.maximum(adj, 0)]
    sil = (adj < 0) | (nb != side[:, None])
    bits = jnp.sum(sil.astype(jnp.int32) << jnp.arange(3, dtype=jnp.int32), axis=1)
    if lights is not None and lights[0].shape[0] > 0:
        # light creases: both triangles face the camera alike and some light lies on the camera's side of one
        # plane only (the sign of n . (L - v0), or n . -direction, against n . (o - v0): uniform over a plane)
        tv = geom.tri_verts[:m]
        nrm = jnp.cross(tv[:, 1] - tv[:, 0], tv[:, 2] - tv[:, 0])  # [m, 3]
        cam = jnp.sum(nrm * (o - tv[:, 0]), axis=-1) > 0
        pos, direction, is_point = lights
        to = jnp.where(is_point[None, :, None], pos[None] - tv[:, None, 0], -direction[None])  # [m, L, 3]
        faces = (jnp.sum(nrm[:, None] * to, axis=-1) > 0) == cam[:, None]  # [m, L]
        faces = jnp.concatenate([faces, jnp.zeros((n - m, faces.shape[1]), bool)])
        other = faces[jnp.maximum(adj, 0)]  # [n, 3, L]
        crease = (adj >= 0) & ~sil & jnp.any(other != faces[:, None, :], axis=-1)
        bits = bits | jnp.sum(crease.astype(jnp.int32) << jnp.arange(3, 6, dtype=jnp.int32), axis=1)
    obj = jnp.full((n,), -1, jnp.int32).at[:m].set(geom.tri_obj[:m])
    slopes = jnp.stack(g + [gk, xmin, xmax, ymin, ymax], axis=1)
    return CoverageTable(slopes, (obj << _OBJ_SHIFT) | bits)


def _directions(frame: CameraFrame, xy):
    """Unnormalised camera directions forward + sx right + sy up through `xy` [..., 2] (forward component 1)."""
    sx = 2.0 * xy[..., 0] / frame.size[0] - 1.0
    sy = 1.0 - 2.0 * xy[..., 1] / frame.size[1]
    return frame.forward + sx[..., None] * frame.right + sy[..., None] * frame.up


def _edges(pl, d):
    """Edge values e_0, e_1, e_2 of planes `pl` [..., 10] along directions `d` (broadcast)."""
    return [
        (pl[..., j] * d[..., 0] + pl[..., j + 1] * d[..., 1] + pl[..., j + 2] * d[..., 2]) * pl[..., 9]
        for j in (0, 3, 6)
    ]


@partial(jax.jit, static_argnames=("half", "chunk"))
def camera_coverage(
    tiles: CameraTiles,
    table: CoverageTable,
    frame: CameraFrame,
    xy: Float[Array, "B R 2"],
    obj: Int[Array, "B R"],
    tri: Int[Array, "B R"],
    block_tile: Int[Array, " B"] | None,
    groups=None,
    *,
    half: float,
    chunk: int = CAMERA_CHUNK,
) -> Int[Array, "B R"]:
    """Coverage bits of the squares of half-size `half` around `xy`, each against its lane's sample (module doc).

    Args:
        tiles: the camera's tiles.
        table: their `coverage_table`.
        frame: the camera.
        xy: [B, R] square centres in pixels; each block's squares lie in its tile (or its groups' tiles).
        obj: [B, R] the object of each lane's sample (-1: it missed).
        tri: [B, R] its triangle (-1: it missed).
        block_tile: [B] the tile of each block (-1: none; ignored with `groups`).
        groups: optional (group_tile, group_block, ray_tile) as `camera_closest_hit` takes them.
        half: the squares' half-size in pixels (static: 1/4 for quadrants, 1/8 for 1/4-pixel cells).
        chunk: static (block, item) pairs per loop iteration.

    Returns:
        int32 [B, R]: `OTHER_OBJECT` | `SILHOUETTE` | `LIGHT_CREASE` bits.
    """
    b, r = xy.shape[0], xy.shape[1]
    hh = half + COVERAGE_MARGIN_PX * jnp.maximum(1.0, jnp.max(frame.size) / 512.0)
    d = _directions(frame, xy)  # [B, R, 3]
    own = tiles.planes[jnp.maximum(tri, 0)]
    k_own = sum(_edges(own, d))
    k_far = k_own - hh * table.slopes[jnp.maximum(tri, 0), 3]  # the sample's plane at its farthest in the square
    k_far = jnp.where(tri >= 0, k_far - DEPTH_SLACK * jnp.abs(k_far), -jnp.inf)
    if groups is None:
        g_tile, owner = block_tile, None
    else:
        g_tile, owner, ray_tile = groups
    safe = jnp.maximum(g_tile, 0)
    begin = tiles.tile_start[safe]
    n_items = jnp.where(g_tile >= 0, tiles.tile_start[safe + 1] - begin, 0)
    dummy = tiles.planes.shape[0] - 1

    def test(item, pb, valid):
        ids = jnp.where(valid[:, None], tiles.item_tris[item], dummy)  # [P, C]
        pl = tiles.planes[ids][:, :, None, :]  # [P, C, 1, 10]
        sl = table.slopes[ids][:, :, None, :]
        code = table.code[ids][:, :, None]
        e = _edges(pl, d[pb][:, None])  # 3 x [P, C, R]
        bias = [hh * sl[..., i] for i in range(3)]
        cx, cy = xy[pb][:, None, :, 0], xy[pb][:, None, :, 1]
        over = (e[0] + bias[0] >= 0) & (e[1] + bias[1] >= 0) & (e[2] + bias[2] >= 0)
        over &= (sl[..., 4] <= cx + hh) & (sl[..., 5] >= cx - hh) & (sl[..., 6] <= cy + hh) & (sl[..., 7] >= cy - hh)
        over &= e[0] + e[1] + e[2] + hh * sl[..., 3] >= k_far[pb][:, None, :]
        if groups is not None:  # each lane against its own tile's items only (items are tile-contiguous)
            item_tile = jnp.searchsorted(tiles.tile_start, item, side="right").astype(jnp.int32) - 1
            over &= (ray_tile[pb] == item_tile[:, None])[:, None, :]
        other = (code >> _OBJ_SHIFT) != obj[pb][:, None, :]
        crossing = (((code & 1) > 0) & (e[0] <= bias[0])) | (((code & 2) > 0) & (e[1] <= bias[1]))
        crossing |= ((code & 4) > 0) & (e[2] <= bias[2])
        crease = (((code & 8) > 0) & (e[0] <= bias[0])) | (((code & 16) > 0) & (e[1] <= bias[1]))
        crease |= ((code & 32) > 0) & (e[2] <= bias[2])
        # one value per pair and lane, OR-reduced over the item's triangles: one consumer, so XLA computes the
        # edge values once (two reductions, one per bit, made it recompute them for each)
        mine = jnp.where(crossing, SILHOUETTE, 0) | jnp.where(crease, LIGHT_CREASE, 0)
        v = jnp.where(over, jnp.where(other, OTHER_OBJECT, mine), 0)
        return jax.lax.reduce(v, jnp.int32(0), jax.lax.bitwise_or, (1,))

    acc, _, _ = pair_loop(begin, n_items, test, jnp.zeros((b, r), jnp.int32), chunk, owner=owner, bits=3)
    return acc
