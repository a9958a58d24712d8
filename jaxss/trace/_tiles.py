"""Fast closest hit for camera rays: triangles binned into screen tiles, brute force inside each tile.

Camera rays (pixel centres and every sub-pixel sample of supersampling) share one origin, so the image itself
is the acceleration structure. On the host, triangles are projected and each is listed in the 8 x 8-pixel
tiles its screen bounding box touches; each tile's list is cut into work items of `C` triangles. On the
device, rays come in blocks of `R` rays that lie in one tile (or in a few, as groups); every (block, item) pair
tests all C x R combinations at once, in a loop over chunks of pairs, and a segment max combines the items of
a block.

The shared origin removes the division from the test: with the vertices a, b, c relative to the camera, each
triangle stores its three edge-plane normals b x c, c x a, a x b and 1 / V, V = a . (b x c). A unit direction d
hits when the three products (d . n) / V are all >= 0; they are the unnormalised barycentrics and their sum is
1 / t. Edge normals are computed once per edge direction in float64 and rounded, so an edge shared by two
triangles has exactly negated normals in both and its sign tests agree: the test is watertight.

Contract: the same `Hit` record as `jaxss.trace.closest_hit`, with t along the unit direction. Ties: the
lowest triangle index among the hits whose float32 1/t fall in the nearest one's bucket of width 2**-19
(relative; the key's low bits hold the slot), so exact ties (a triangle and its copy, equal 1/t) always go
to the lower index and near ties that straddle a bucket boundary to the nearer; closest_hit breaks ties at
exactly equal t. This module knows cameras and geometry, nothing of shading or sampling methods.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from jaxss.scene import Camera
from jaxss.trace import _intersect as ix
from jaxss.trace._bundle import ITEM, pair_loop
from jaxss.trace._camera import CameraFrame, project_points, ray_directions
from jaxss.trace._geometry import Geometry, Hit
from jaxss.trace._pad import bucket
from jaxss.trace._precision import real_dtype

TILE = 8  # tile edge in pixels
RAYS_PER_BLOCK = TILE * TILE
_SLOT_BITS = 4  # log2(ITEM): the slot index lives in the low bits of the packed key
_MARGIN_PX = 1e-3
CAMERA_CHUNK = 256  # (block, item) pairs per loop iteration: 256 x 16 x 64 ray-triangle tests


class CameraTiles(NamedTuple):
    """Per-camera tile lists (traced arrays). T triangles (+1 dummy row), I items, NT tiles."""

    planes: Float[Array, "T1 10"]  # b x c, c x a, a x b (camera-relative), 1 / V; the last row never hits
    item_tris: Int[Array, "I C"]  # triangle index per slot; padding slots name the dummy row
    tile_start: Int[Array, " NT1"]  # items of tile k are [tile_start[k], tile_start[k + 1])
    origin: Float[Array, " 3"]


class TileStats(NamedTuple):
    """Host-side numbers about a binning (for reports)."""

    n_tiles: int
    n_items: int
    n_pairs_listed: int  # (tile, triangle) entries
    max_items_per_tile: int
    seconds: float
    # triangles the path cannot test although the camera is not in their plane (float32 planes or 1/V out of
    # range: a scene far too large or too small around the camera); `jaxss.render.prepare` stops on any
    n_dropped: int = 0


def build_camera_tiles(
    vertices: np.ndarray, faces: np.ndarray, camera: Camera, width: int, height: int
) -> tuple[CameraTiles, TileStats]:
    """Bin the scene's triangles into the camera's screen tiles (host side, NumPy, float64).

    Each triangle is listed, in ascending index order, in every 8 x 8-pixel tile its screen bounding box
    touches (a triangle crossing the camera plane covers the whole screen); each tile's list is cut into work
    items of 16 triangles. Triangles entirely behind the camera plane or off screen are not listed, nor are
    triangles with V = 0 or whose 1 / V under- or overflows in the working precision (they cannot be tested
    reliably).

    Args:
        vertices: [V, 3] world-space vertex positions.
        faces: [T, 3] vertex indices per triangle.
        camera: the camera whose rays the tiles serve.
        width, height: the image size in pixels.

    Returns:
        (tiles, stats): the `CameraTiles` (device arrays: edge-plane rows padded to a bucket plus one dummy row,
        work items padded to a bucket) and the host-side `TileStats` of the binning (counts and seconds taken).
    """
    import time

    t0 = time.perf_counter()
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    n = f.shape[0]
    ntx, nty = -(-width // TILE), -(-height // TILE)
    nt = ntx * nty

    # Edge-plane normals, camera relative, in float64. NumPy rounds each product separately (no fused
    # multiply-add), so the cross product of an edge's two vertices is exactly negated when they swap: twin
    # edges of neighbouring triangles carry bit-for-bit opposite normals, in float64 and after rounding.
    rel = v - np.asarray(camera.position, np.float64)
    ra, rb, rc = rel[f[:, 0]], rel[f[:, 1]], rel[f[:, 2]]
    planes = np.zeros((bucket(n) + 1, 10), real_dtype())
    for col, (p, q) in zip((0, 3, 6), ((rb, rc), (rc, ra), (ra, rb)), strict=True):
        planes[:n, col + 0] = p[:, 1] * q[:, 2] - p[:, 2] * q[:, 1]
        planes[:n, col + 1] = p[:, 2] * q[:, 0] - p[:, 0] * q[:, 2]
        planes[:n, col + 2] = p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]
    n_bc0 = rb[:, 1] * rc[:, 2] - rb[:, 2] * rc[:, 1]
    n_bc1 = rb[:, 2] * rc[:, 0] - rb[:, 0] * rc[:, 2]
    n_bc2 = rb[:, 0] * rc[:, 1] - rb[:, 1] * rc[:, 0]
    vol = ra[:, 0] * n_bc0 + ra[:, 1] * n_bc1 + ra[:, 2] * n_bc2
    ok = (vol != 0) & np.isfinite(vol)
    with np.errstate(over="ignore"):
        planes[:n, 9] = np.where(ok, 1.0 / np.where(ok, vol, 1.0), 0.0)
    # A triangle whose float32 1/V under- or overflows cannot be tested reliably this way: it is dropped.
    bad = ~np.isfinite(planes[:n, 9]) | (planes[:n, 9] == 0)
    lost = int(np.sum(bad & (vol != 0)))  # not edge-on, yet untestable in float32
    planes[:n][bad] = 0.0
    dummy = planes.shape[0] - 1

    # Screen bounding boxes; a triangle crossing the camera plane covers the whole screen.
    x, y, z = project_points(camera, width, height, v)
    fa, fb, fc = f[:, 0], f[:, 1], f[:, 2]
    za, zb, zc = z[fa], z[fb], z[fc]
    front = (za > 0) & (zb > 0) & (zc > 0)
    behind = (za <= 0) & (zb <= 0) & (zc <= 0)
    keep = ~behind & ~bad
    xa, xb, xc = x[fa], x[fb], x[fc]
    ya, yb, yc = y[fa], y[fb], y[fc]
    xmin = np.where(front, np.minimum(np.minimum(xa, xb), xc), -np.inf)
    xmax = np.where(front, np.maximum(np.maximum(xa, xb), xc), np.inf)
    ymin = np.where(front, np.minimum(np.minimum(ya, yb), yc), -np.inf)
    ymax = np.where(front, np.maximum(np.maximum(ya, yb), yc), np.inf)
    keep &= (xmax >= -_MARGIN_PX) & (xmin <= width + _MARGIN_PX)
    keep &= (ymax >= -_MARGIN_PX) & (ymin <= height + _MARGIN_PX)
    # Samples of tile k lie in [k * TILE, (k + 1) * TILE]: the tile range below covers that closed interval.
    x0 = np.clip(np.floor((xmin - _MARGIN_PX) / TILE), 0, ntx - 1).astype(np.int64)
    x1 = np.clip(np.floor((xmax + _MARGIN_PX) / TILE), 0, ntx - 1).astype(np.int64)
    y0 = np.clip(np.floor((ymin - _MARGIN_PX) / TILE), 0, nty - 1).astype(np.int64)
    y1 = np.clip(np.floor((ymax + _MARGIN_PX) / TILE), 0, nty - 1).astype(np.int64)
    tri = np.nonzero(keep)[0]
    wx = (x1 - x0 + 1)[tri]
    cnt = wx * (y1 - y0 + 1)[tri]
    m = int(cnt.sum())
    starts = np.repeat(np.cumsum(cnt) - cnt, cnt)
    k = np.arange(m) - starts
    owner = np.repeat(tri, cnt)
    wxr = np.repeat(wx, cnt)
    tile = (y0[owner] + k // wxr) * ntx + (x0[owner] + k % wxr)
    # Stable, so triangles stay in ascending index order within each tile; 16-bit keys sort by radix.
    key = tile.astype(np.uint16) if nt <= 1 << 16 else tile
    order = np.argsort(key, kind="stable")
    tile = tile[order]
    owner = owner[order]

    per_tile = np.bincount(tile, minlength=nt)
    items_per_tile = -(-per_tile // ITEM)
    tile_start = np.zeros(nt + 1, np.int64)
    np.cumsum(items_per_tile, out=tile_start[1:])
    n_items = int(tile_start[-1])
    first_in_tile = np.zeros(nt + 1, np.int64)
    np.cumsum(per_tile, out=first_in_tile[1:])
    rank = np.arange(m) - first_in_tile[tile]
    item_tris = np.full((bucket(max(n_items, 1)), ITEM), dummy, np.int32)
    item_tris[tile_start[tile] + rank // ITEM, rank % ITEM] = owner

    tiles = CameraTiles(
        planes=jnp.asarray(planes),
        item_tris=jnp.asarray(item_tris),
        tile_start=jnp.asarray(tile_start.astype(np.int32)),
        origin=jnp.asarray(np.asarray(camera.position, real_dtype())),
    )
    stats = TileStats(nt, n_items, m, int(items_per_tile.max(initial=0)), time.perf_counter() - t0, lost)
    return tiles, stats


def image_blocks(width: int, height: int, offsets: np.ndarray):
    """Ray blocks covering the whole image, one block per (tile, sample), for `camera_closest_hit`.

    Args:
        width, height: the image size in pixels.
        offsets: sub-pixel sample offsets in [0, 1)^2: the same [S, 2] in every pixel, or per pixel
            [H * W, S, 2] (row-major pixels).

    Returns:
        (xy [B, 64, 2] float32 (float64 under x64), block_tile [B] int32, pixel [B, 64] int32), B = tiles * S:
        block b holds sample b % S of every pixel of tile b // S; `xy` are image-plane positions in pixel units;
        `pixel` is y * W + x, or -1 for positions outside the image (their `xy` are clamped into the image and
        their results are to be discarded).

    Raises:
        ValueError: per-pixel `offsets` whose first dimension is not H * W.
    """
    offsets = np.asarray(offsets, real_dtype())
    per_pixel = offsets.ndim == 3
    if per_pixel and offsets.shape[0] != width * height:
        raise ValueError(f"offsets: expected [{width * height}, S, 2] per-pixel offsets, got {offsets.shape}")
    offsets = offsets if per_pixel else offsets.reshape(-1, 2)
    s = offsets.shape[-2]
    ntx, nty = -(-width // TILE), -(-height // TILE)
    ly, lx = np.divmod(np.arange(RAYS_PER_BLOCK), TILE)
    ty, tx = np.divmod(np.arange(ntx * nty), ntx)
    px = tx[:, None] * TILE + lx[None, :]  # [NT, 64]
    py = ty[:, None] * TILE + ly[None, :]
    inside = (px < width) & (py < height)
    pixel = np.where(inside, py * width + px, -1).astype(np.int32)
    # Positions outside the image are clamped into it (their results are discarded).
    cx = np.minimum(px, width - 1)
    cy = np.minimum(py, height - 1)
    base = np.stack([cx, cy], -1).astype(real_dtype())[:, None, :, :]  # [NT, 1, 64, 2]
    if per_pixel:
        off = offsets[cy * width + cx]  # [NT, 64, S, 2]
        xy = base + off.transpose(0, 2, 1, 3)
    else:
        xy = base + offsets[None, :, None, :]  # [NT, S, 64, 2]
    block_tile = np.repeat(np.arange(ntx * nty, dtype=np.int32), s)
    return (
        xy.reshape(-1, RAYS_PER_BLOCK, 2).astype(real_dtype()),
        block_tile,
        np.repeat(pixel, s, axis=0).reshape(-1, RAYS_PER_BLOCK),
    )


def pairs_needed(tile_start: np.ndarray, block_tile: np.ndarray) -> int:
    """The (block, item) pairs a camera-tile query needs (host side).

    Args:
        tile_start: [NT + 1] the host copy of `CameraTiles.tile_start`.
        block_tile: [B] the tile of each block of the query.

    Returns:
        The number of pairs `camera_closest_hit` tests for that query.
    """
    start = np.asarray(tile_start)
    bt = np.asarray(block_tile)
    return int((start[bt + 1] - start[bt]).sum())


@partial(jax.jit, static_argnames=("chunk",))
def camera_closest_hit(
    geom: Geometry,
    tiles: CameraTiles,
    frame: CameraFrame,
    xy: Float[Array, "B R 2"],
    block_tile: Int[Array, " B"] | None,
    block_valid=None,
    groups=None,
    chunk: int = CAMERA_CHUNK,
) -> Hit:
    """Closest hit of camera rays through image-plane positions `xy`, block b lying in tile `block_tile[b]`.

    Every (block, work item) pair is tested, `chunk` pairs per loop iteration, in a loop whose trip count is
    the number of pairs (traced): one program serves any camera and any number of pairs, and nothing is dropped.

    Args:
        geom: the scene geometry on the device (its triangle table gives the hit's t, barycentrics, ids and
            normal).
        tiles: the camera's tile lists (`camera_tiles`, or the host reference `build_camera_tiles`).
        frame: the camera, from `camera_frame`.
        xy: [B, R, 2] image-plane positions in pixel units (y down); every position of a block must lie in its
            tile's closed pixel range (or in one of its groups' tiles, with `groups`).
        block_tile: [B] the tile of each block (ignored with `groups`, and may then be None).
        block_valid: optional [B] bool; blocks with False (padding) are not tested and get no hit.
        groups: optional (group_tile [Q], group_block [Q], ray_tile [B, R]) for blocks whose rays lie in
            several tiles: group q pairs block group_block[q] (non-decreasing) with the items of tile
            group_tile[q] (-1: none); each ray is tested against the items of its own tile ray_tile[b, r] only,
            in their order, so its hit is the one a block of its own tile would give (ties included).
        chunk: static (block, item) pairs per loop iteration.

    Returns:
        A `Hit` with [B, R] leaves (normal [B, R, 3]); t along the unit ray direction from the camera position;
        a miss has t = inf, ids -1, barycentrics and normal 0; `steps` is 0.
    """
    b, r = xy.shape[0], xy.shape[1]
    dirs = ray_directions(frame, xy)  # [B, R, 3]
    if groups is None:
        g_tile, owner = block_tile, None
        if block_valid is not None:
            g_tile = jnp.where(block_valid, g_tile, -1)
    else:
        g_tile, owner, ray_tile = groups
        if block_valid is not None:
            g_tile = jnp.where(block_valid[owner], g_tile, -1)
    safe = jnp.maximum(g_tile, 0)
    begin = tiles.tile_start[safe]
    n_items = jnp.where(g_tile >= 0, tiles.tile_start[safe + 1] - begin, 0)
    dummy = tiles.planes.shape[0] - 1
    dt = dirs.dtype
    it = jnp.int64 if dt == jnp.float64 else jnp.int32
    low = (1 << _SLOT_BITS) - 1

    def test(item, pb, valid):
        tri_ids = jnp.where(valid[:, None], tiles.item_tris[item], dummy)  # [P, C]
        pl = tiles.planes[tri_ids]  # [P, C, 10]
        d = dirs[pb]  # [P, R, 3]

        def dots(j):
            return (
                pl[:, :, None, j] * d[:, None, :, 0]
                + pl[:, :, None, j + 1] * d[:, None, :, 1]
                + pl[:, :, None, j + 2] * d[:, None, :, 2]
            )

        inv_v = pl[:, :, None, 9]
        al, be, ga = dots(0) * inv_v, dots(3) * inv_v, dots(6) * inv_v
        s = al + be + ga
        hit = (al >= 0) & (be >= 0) & (ga >= 0) & (s > 0) & jnp.isfinite(s)
        if groups is not None:  # the item's tile (items are tile-contiguous) against each ray's own tile
            item_tile = jnp.searchsorted(tiles.tile_start, item, side="right").astype(jnp.int32) - 1
            hit = hit & (ray_tile[pb] == item_tile[:, None])[:, None, :]
        # Nearest hit, ties to the lowest slot: one max over a key made of 1/t's float bits with the low bits
        # replaced by the (inverted) slot. Hits whose 1/t share the high bits (a 2**-19-wide bucket in float32)
        # tie. A two-pass rule (nearest, then lowest index within a tolerance) was 3x slower here.
        slot = jnp.arange(ITEM, dtype=it)[None, :, None]
        key = jnp.where(hit, (jax.lax.bitcast_convert_type(s, it) & ~low) | (low - slot), 0)
        key = jnp.max(key, axis=1)  # [P, R]
        c = (low - (key & low)).astype(jnp.int32)
        return key, jnp.take_along_axis(tri_ids, c, axis=1)

    init = (jnp.zeros((b, r), it), jnp.full((b, r), -1, jnp.int32))
    (best, tri), _, _ = pair_loop(begin, n_items, test, init, chunk, owner=owner)
    found = best > 0
    tri = jnp.where(found, tri, -1)

    # The shared-origin test decides hit or miss (watertight), but its t and barycentrics are poorly
    # conditioned for triangles that subtend a tiny angle. Recompute them for the winner with the watertight
    # ray-triangle kernel, the same arithmetic as the BVH path, so both report identical values.
    tv = geom.tri_verts[jnp.maximum(tri, 0)]  # [B, R, 3, 3]
    pre = ix.precompute(jnp.broadcast_to(tiles.origin, dirs.shape), dirs)
    ok, t_w, b1_w, b2_w = ix.triangle(pre, tv[..., 0, :], tv[..., 1, :], tv[..., 2, :], jnp.inf)
    # Where the kernel disagrees (a ray through an edge, decided the other way), fall back to the tile values.
    wp = tiles.planes[jnp.maximum(tri, 0)]
    dd = dirs
    a1 = (wp[..., 0] * dd[..., 0] + wp[..., 1] * dd[..., 1] + wp[..., 2] * dd[..., 2]) * wp[..., 9]
    b1 = (wp[..., 3] * dd[..., 0] + wp[..., 4] * dd[..., 1] + wp[..., 5] * dd[..., 2]) * wp[..., 9]
    g1 = (wp[..., 6] * dd[..., 0] + wp[..., 7] * dd[..., 1] + wp[..., 8] * dd[..., 2]) * wp[..., 9]
    ss = jnp.where(found, a1 + b1 + g1, 1.0)
    ss = jnp.where(ss > 0, ss, 1.0)
    inv_s = 1.0 / ss
    t_out = jnp.where(ok, t_w, inv_s)
    b1_out = jnp.where(ok, b1_w, b1 * inv_s)
    b2_out = jnp.where(ok, b2_w, g1 * inv_s)
    safe = jnp.maximum(tri, 0)
    return Hit(
        t=jnp.where(found, t_out, jnp.inf),
        tri=tri,
        obj=jnp.where(found, geom.tri_obj[safe], -1),
        face=jnp.where(found, geom.tri_face[safe], -1),
        b1=jnp.where(found, b1_out, 0.0),
        b2=jnp.where(found, b2_out, 0.0),
        normal=jnp.where(found[..., None], geom.tri_normal[safe], 0.0),
        status=jnp.zeros((b, r), jnp.int32),
        steps=jnp.zeros((b, r), jnp.int32),
    )
