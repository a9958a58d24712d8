"""Camera-tile binning on the device: the jitted stages that `prepare` runs for a new camera.

`camera_tiles` computes the same per-tile triangle lists as the host reference `build_camera_tiles` (which
stays the tested reference) as device passes: edge planes and screen boxes of every triangle, an exact count of
the (tile, triangle) entries, then the shared binning stage of `jaxss.trace._bundle`. `trace_camera` is the
public call that traces a camera's rays (every pixel, any sub-pixel offsets) through this path.
"""

from __future__ import annotations

from functools import lru_cache, partial

import jax
import jax.numpy as jnp
import numpy as np

from jaxss.trace._bundle import bin_ranges, canonical_edge_normal_xyz, count_entries
from jaxss.trace._camera import CameraFrame
from jaxss.trace._geometry import Geometry, Hit
from jaxss.trace._pad import bucket, fine_bucket
from jaxss.trace._precision import real_dtype
from jaxss.trace._status import status_names
from jaxss.trace._tiles import (
    _MARGIN_PX,
    RAYS_PER_BLOCK,
    TILE,
    CameraTiles,
    TileStats,
    camera_closest_hit,
    image_blocks,
)


@partial(jax.jit, static_argnames=("n_rows",))
def _camera_ranges(tri_verts, frame: CameraFrame, n_rows: int | None = None):
    # The image size is traced (frame.size): one program serves every resolution. Only the first `n_rows`
    # triangle rows are set up and binned (None: all): the rest are padding, degenerate, never listed, and their
    # planes are zero rows. The setup runs on struct-of-arrays columns ([T] per vertex component): XLA vectorises
    # those, where [T, 3] rows and [T, 3] @ [3] products ran 1.7x slower (experiments/bench_binning.py).
    width, height = frame.size[0], frame.size[1]
    ntx = jnp.ceil(width / TILE).astype(jnp.int32)
    nty = jnp.ceil(height / TILE).astype(jnp.int32)
    n_all = tri_verts.shape[0]
    v = tri_verts if n_rows is None else tri_verts[:n_rows]  # [T, 3, 3] world space
    t = v.shape[0]
    vt = jnp.transpose(v, (1, 2, 0))  # [vertex, component, T]
    wa, wb, wc = ((vt[i, 0], vt[i, 1], vt[i, 2]) for i in range(3))
    o = frame.origin
    a, b, c = (tuple(w[j] - o[j] for j in range(3)) for w in (wa, wb, wc))  # relative to the camera
    normals = (
        canonical_edge_normal_xyz(b, c, wb, wc)
        + canonical_edge_normal_xyz(c, a, wc, wa)
        + canonical_edge_normal_xyz(a, b, wa, wb)
    )
    e1, e2 = [wb[j] - wa[j] for j in range(3)], [wc[j] - wa[j] for j in range(3)]
    nrm = (e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0])
    vol = a[0] * nrm[0] + a[1] * nrm[1] + a[2] * nrm[2]
    ok = (vol != 0) & jnp.isfinite(vol)
    inv = jnp.where(ok, 1.0 / jnp.where(ok, vol, 1.0), 0.0)
    # The ten columns stored once: without the barrier XLA recomputed every normal in each column's consumer.
    cols = jax.lax.optimization_barrier(jnp.stack(normals + (inv,), 0))  # [10, T]
    bad = ~jnp.isfinite(cols[9]) | (cols[9] == 0) | ~jnp.all(jnp.isfinite(cols[:9]), 0)
    planes = jnp.zeros((n_all + 1, 10), cols.dtype).at[:t].set(jnp.where(bad, 0.0, cols).T)
    xmin, xmax, ymin, ymax, behind = screen_boxes(a, b, c, frame)
    keep = ~behind & ~bad
    keep &= (xmax >= -_MARGIN_PX) & (xmin <= width + _MARGIN_PX)
    keep &= (ymax >= -_MARGIN_PX) & (ymin <= height + _MARGIN_PX)
    # Samples of tile k lie in [k * TILE, (k + 1) * TILE]: the tile range below covers that closed interval.
    cell = lambda u, n: jnp.clip(jnp.floor(u / TILE), 0, n - 1).astype(jnp.int32)  # noqa: E731
    x0, x1 = cell(xmin - _MARGIN_PX, ntx), cell(xmax + _MARGIN_PX, ntx)
    y0, y1 = cell(ymin - _MARGIN_PX, nty), cell(ymax + _MARGIN_PX, nty)
    # dropped although the camera does not lie in its plane (vol = 0 exactly: seen edge-on, never hit): its float32
    # planes or 1/V overflow or underflow, so this path cannot test it
    lost = jnp.sum(bad & (vol != 0), dtype=jnp.int32)
    return planes, (jnp.zeros((t,), jnp.int32), x0, x1, y0, y1, jnp.arange(t, dtype=jnp.int32), keep), lost


def screen_boxes(a, b, c, frame: CameraFrame):
    """Screen bounding boxes of triangles, in pixels; a triangle crossing the camera plane covers the whole screen.

    Args:
        a, b, c: the corners relative to the camera, each a tuple of three [T] columns (x, y, z).
        frame: the camera.

    Returns:
        (xmin, xmax, ymin, ymax, behind) [T]: the box (-inf / inf where a corner is not in front of the camera
        plane) and whether every corner lies at or behind that plane.
    """
    width, height = frame.size[0], frame.size[1]
    k2r = frame.right[0] ** 2 + frame.right[1] ** 2 + frame.right[2] ** 2
    k2u = frame.up[0] ** 2 + frame.up[1] ** 2 + frame.up[2] ** 2
    dot = lambda p, u: p[0] * u[0] + p[1] * u[1] + p[2] * u[2]  # noqa: E731
    z = [dot(p, frame.forward) for p in (a, b, c)]
    zs = [jnp.where(zz > 0, zz, 1.0) for zz in z]
    x = [(dot(p, frame.right) / (s * k2r) + 1.0) * 0.5 * width for p, s in zip((a, b, c), zs, strict=True)]
    y = [(1.0 - dot(p, frame.up) / (s * k2u)) * 0.5 * height for p, s in zip((a, b, c), zs, strict=True)]
    front = (z[0] > 0) & (z[1] > 0) & (z[2] > 0)
    behind = (z[0] <= 0) & (z[1] <= 0) & (z[2] <= 0)
    inf = jnp.inf
    lo = lambda u: jnp.minimum(jnp.minimum(u[0], u[1]), u[2])  # noqa: E731  (NaN-propagating, as jnp.min)
    hi = lambda u: jnp.maximum(jnp.maximum(u[0], u[1]), u[2])  # noqa: E731
    xmin, xmax = jnp.where(front, lo(x), -inf), jnp.where(front, hi(x), inf)
    ymin, ymax = jnp.where(front, lo(y), -inf), jnp.where(front, hi(y), inf)
    return xmin, xmax, ymin, ymax, behind


def camera_tiles(geom: Geometry, frame: CameraFrame, width: int, height: int) -> tuple[CameraTiles, TileStats]:
    """Bin the scene's triangles into the camera's screen tiles on the device: the binning `prepare` uses.

    The same lists as `build_camera_tiles` (the host reference: each triangle, in ascending order, in every
    8 x 8-pixel tile its screen bounding box touches, cut into items of 16), computed as jitted stages: edge
    planes and screen boxes, the (tile, triangle) count (read back once to size the entry capacity, rounded up
    in fine steps for the sort, and the item table to a power of two so similar cameras share the programs that
    read it), then expansion, one sort of packed keys and segment
    offsets (`jaxss.trace._bundle.bin_ranges`). Edge planes are computed in the working precision on the
    device, once per edge and negated for its twin, so the test stays watertight.

    Args:
        geom: the scene geometry on the device (its `tri_verts` in triangle order).
        frame: the camera, from `camera_frame`.
        width, height: the image size in pixels.

    Returns:
        (tiles, stats) as `build_camera_tiles` returns them, except that `tile_start` is padded with empty tiles
        to a bucket of tiles (its first NT + 1 entries are the host reference's); `stats.seconds` is the wall
        time of the binning.
    """
    import time

    t0 = time.perf_counter()
    # the real triangles only (their count read back once), in fine steps so similar scenes share the program
    rows = min(fine_bucket(int(geom.n_triangles)), geom.tri_verts.shape[0])
    planes, ranges, lost = _camera_ranges(geom.tri_verts, frame, rows)
    need = int(count_entries(*ranges[1:5], ranges[6]))
    ntx, nty = -(-width // TILE), -(-height // TILE)
    t = geom.tri_verts.shape[0]
    # Cells padded to a bucket (the extra ones stay empty), so images of similar size share the program.
    n_cells = bucket(ntx * nty, minimum=16)
    need = max(need, 1)
    cap, items = fine_bucket(need), bucket(need)
    bins = bin_ranges(*ranges, n_cells=n_cells, grid_w=ntx, n_tris=t, capacity=cap, item_capacity=items)
    tiles = CameraTiles(planes=planes, item_tris=bins.item_tris, tile_start=bins.cell_start, origin=frame.origin)
    if int(bins.status):  # planned from an exact count, so this is a bug, never a quietly incomplete list
        raise RuntimeError(f"camera binning: status {status_names(int(bins.status))} with a planned capacity")
    start = np.asarray(bins.cell_start)[: ntx * nty + 1]
    per_tile = np.diff(start)
    stats = TileStats(
        ntx * nty, int(start[-1]), need, int(per_tile.max(initial=0)), time.perf_counter() - t0, int(lost)
    )
    return tiles, stats


def trace_camera(
    geom: Geometry,
    frame: CameraFrame,
    width: int,
    height: int,
    offsets,
    tiles: CameraTiles | None = None,
) -> Hit:
    """Closest hits of a camera's rays through every pixel at the sub-pixel `offsets`, on the camera-tile path.

    The one call for camera rays: bins the triangles on the device (unless `tiles` are given), lays the rays
    out in tile blocks and traces every (block, item) pair; nothing is dropped. The layout for offsets shared
    by every pixel ([S, 2]) is made once per image size and offsets and kept (the last 8, on the device); the
    samples go back to pixel order in one program.

    Args:
        geom: the scene geometry on the device.
        frame: the camera, from `camera_frame(camera, width, height)`.
        width, height: the image size in pixels.
        offsets: sub-pixel positions in [0, 1)^2: [S, 2] for every pixel, or [H * W, S, 2] per pixel.
        tiles: this camera's tiles, from `camera_tiles` (binned here when None).

    Returns:
        A `Hit` with leaves [H, W, S] (normal [H, W, S, 3]): sample s of pixel (x, y) at [y, x, s]; t along the
        unit direction from the camera position.
    """
    if tiles is None:
        tiles, _ = camera_tiles(geom, frame, width, height)
    offsets = np.asarray(offsets, real_dtype())
    if offsets.ndim == 2:  # the same offsets in every pixel: the layout is made once per image size and offsets
        xy, bt, idx, s = _shared_layout(width, height, offsets.tobytes(), offsets.shape)
    else:
        xy, bt, idx, s = _layout(width, height, offsets)
    hit = camera_closest_hit(geom, tiles, frame, xy, bt)
    return _to_pixels(hit, idx, shape=(height, width, s))


def _layout(width: int, height: int, offsets: np.ndarray):
    """The tile blocks of `image_blocks` on the device, and where sample s of each pixel lands in them."""
    xy, bt, pix = image_blocks(width, height, offsets)
    s = xy.shape[0] // (-(-width // TILE) * -(-height // TILE))
    # Block b holds sample b % S, lane l pixel pix[b, l].
    b, lane = np.nonzero(pix >= 0)
    where = np.empty(width * height * s, np.int32)
    where[pix[b, lane].astype(np.int64) * s + b % s] = b * RAYS_PER_BLOCK + lane
    return jnp.asarray(xy), jnp.asarray(bt), jnp.asarray(where), s


@lru_cache(maxsize=8)
def _shared_layout(width: int, height: int, key: bytes, shape: tuple):
    return _layout(width, height, np.frombuffer(key, real_dtype()).reshape(shape))


@partial(jax.jit, static_argnames=("shape",))
def _to_pixels(hit: Hit, idx, *, shape):
    return jax.tree.map(lambda a: a.reshape((-1,) + a.shape[2:])[idx].reshape(shape + a.shape[2:]), hit)
