"""The camera-ray fast path (screen tiles + brute force) against the BVH reference."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import geometry

from jaxss.scene import Camera
from jaxss.trace import (
    RAYS_PER_BLOCK,
    TILE,
    build_camera_tiles,
    camera_closest_hit,
    camera_frame,
    camera_tiles,
    closest_hit,
    image_blocks,
    pairs_needed,
    project_points,
    ray_directions,
    trace_camera,
)

REF_RAYS = 8192  # every BVH reference query below traces this many rays: one compiled program per geometry


def bvh_hits(g, frame, dirs):
    """The BVH reference hits of camera rays `dirs` [N, 3] (N <= REF_RAYS), the batch padded to REF_RAYS with
    repeats so that every image size shares one compiled program."""
    n = dirs.shape[0]
    pad = jnp.asarray(dirs)[jnp.arange(REF_RAYS) % n]
    ref = closest_hit(g, jnp.broadcast_to(frame.origin, pad.shape), pad)
    return jax.tree.map(lambda a: a[:n], ref)


def tile_hits(v, f, cam, w, h, offsets, chunk=None, device=True):
    """Tile-path hits (device binning, as `prepare` does; `device=False`: the host reference) and BVH hits."""
    g = geometry(v, f)
    frame = camera_frame(cam, w, h)
    tiles = camera_tiles(g, frame, w, h)[0] if device else build_camera_tiles(v, f, cam, w, h)[0]
    xy, bt, pix = image_blocks(w, h, offsets)
    need = pairs_needed(np.asarray(tiles.tile_start), bt)
    kw = {} if chunk is None else {"chunk": chunk}
    hit = camera_closest_hit(g, tiles, frame, jnp.asarray(xy), jnp.asarray(bt), **kw)
    ref = bvh_hits(g, frame, ray_directions(frame, jnp.asarray(xy)).reshape(-1, 3))
    return hit, ref, pix, need


def compare(hit, ref, max_mismatch=1e-3):
    a, b = np.asarray(hit.tri).ravel(), np.asarray(ref.tri).ravel()
    ta, tb = np.asarray(hit.t).ravel(), np.asarray(ref.t).ravel()
    np.testing.assert_array_equal(a >= 0, b >= 0)
    same = a == b
    # Where the ids differ, both must be ties: hits at the same distance (shared edges, touching surfaces).
    np.testing.assert_allclose(ta[~same], tb[~same], rtol=1e-5)
    assert (~same).mean() <= max_mismatch
    both = same & (a >= 0)
    # Barycentrics of sub-pixel triangles are ill-conditioned in float32; programs fused differently (FMA
    # contraction) differ by up to ~1e-3 there.
    np.testing.assert_allclose(ta[both], tb[both], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(hit.b1).ravel()[both], np.asarray(ref.b1).ravel()[both], atol=2e-3)


@pytest.fixture(scope="module")
def bunny_mesh():
    import trimesh

    from jaxss.scene import SCENES_DIR

    m = trimesh.load(SCENES_DIR / "assets" / "bunny.ply", process=False)
    v = np.asarray(m.vertices, np.float64)
    v = (v - v.mean(0)) / np.ptp(v, axis=0).max()
    return v, np.asarray(m.faces)


def test_tiles_equal_bvh_on_the_bunny(bunny_mesh):
    v, f = bunny_mesh
    cam = Camera(position=(0.3, 0.2, 1.6), look_at=(0.0, 0.0, 0.0), fov_deg=40)
    offsets = np.array([[0.5, 0.5], [0.125, 0.875]])
    hit, ref, _, _ = tile_hits(v, f, cam, 64, 48, offsets)  # 48 is not a multiple of the tile size
    assert (np.asarray(ref.tri) >= 0).mean() > 0.2
    compare(hit, ref)


def test_tiles_equal_bvh_with_triangles_behind_and_around_the_camera(icosphere):
    v, f = icosphere
    # Camera inside the sphere: every triangle straddles or lies behind the image plane somewhere.
    cam = Camera(position=(0.1, 0.05, 0.2), look_at=(0.0, 0.0, -1.0), fov_deg=100)
    hit, ref, _, _ = tile_hits(v, f, cam, 40, 40, np.array([[0.5, 0.5]]))
    assert np.all(np.asarray(ref.tri) >= 0)
    compare(hit, ref)


def test_tiles_are_watertight_at_projected_vertices_and_edges(icosphere):
    v, f = icosphere
    v = v + np.array([0.0, 0.0, -4.0])
    cam = Camera(position=(0.0, 0.0, 0.0), look_at=(0.0, 0.0, -1.0), fov_deg=40)
    w = h = 64
    x, y, z = project_points(cam, w, h, v)
    # Sample positions exactly at the projections of vertices and edge points of the front half.
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    s = np.linspace(0, 1, 7)
    ex = (x[edges[:, 0], None] * (1 - s) + x[edges[:, 1], None] * s).ravel()
    ey = (y[edges[:, 0], None] * (1 - s) + y[edges[:, 1], None] * s).ravel()
    px = np.concatenate([x, ex])
    py = np.concatenate([y, ey])
    # Keep positions well inside the silhouette (the sphere's image has radius ~ 0.25 W / tan(20 deg)).
    r = np.hypot(px - w / 2, py - h / 2)
    keep = r < 0.8 * (w / 2) * (1 / 4) / np.tan(np.radians(20))
    px, py = px[keep], py[keep]
    g = geometry(v, f)
    tiles, _ = build_camera_tiles(v, f, cam, w, h)
    frame = camera_frame(cam, w, h)
    tx = np.clip(np.floor(px / TILE), 0, w // TILE - 1).astype(np.int32)
    ty = np.clip(np.floor(py / TILE), 0, h // TILE - 1).astype(np.int32)
    tile = ty * (w // TILE) + tx
    order = np.argsort(tile, kind="stable")
    # One block per position (padded with copies): simple, and every position lies in its block's tile.
    xy = np.repeat(np.stack([px, py], -1)[order][:, None, :], RAYS_PER_BLOCK, axis=1).astype(np.float32)
    bt = tile[order]
    hit = camera_closest_hit(g, tiles, frame, jnp.asarray(xy), jnp.asarray(bt))
    assert xy.shape[0] > 500
    assert np.all(np.asarray(hit.tri) >= 0), "camera rays through vertices or edges leaked"


def straddled(g, tiles, frame, w, h, shift=20):
    """Hits of the pixel-centre rays as a stream sorted by tile, cut into blocks of 64 that straddle tiles (work
    groups), and the same rays' hits in one block per tile; both flat, in stream order."""
    xy, bt, _ = image_blocks(w, h, np.array([[0.5, 0.5]]))
    flat_xy = xy.reshape(-1, 2)[shift:]  # shifted, so no block starts at a tile
    flat_t = np.repeat(bt, RAYS_PER_BLOCK)[shift:]
    n = flat_xy.shape[0]
    pad = (-n) % RAYS_PER_BLOCK
    sxy = np.concatenate([flat_xy, np.repeat(flat_xy[-1:], pad, 0)]).reshape(-1, RAYS_PER_BLOCK, 2)
    st = np.concatenate([flat_t, np.full(pad, flat_t[-1])]).astype(np.int32)
    j = np.arange(st.shape[0])
    start = (j % RAYS_PER_BLOCK == 0) | (st != np.concatenate([[-1], st[:-1]]))
    g_tile, g_block = st[start], (j[start] // RAYS_PER_BLOCK).astype(np.int32)
    assert len(g_tile) > sxy.shape[0]  # some blocks do straddle tiles
    groups = (jnp.asarray(g_tile), jnp.asarray(g_block), jnp.asarray(st.reshape(sxy.shape[:2])))
    packed = camera_closest_hit(g, tiles, frame, jnp.asarray(sxy), None, groups=groups)
    whole = camera_closest_hit(g, tiles, frame, jnp.asarray(xy), jnp.asarray(bt))
    flat = lambda hit, k: [np.asarray(a).reshape((-1,) + a.shape[2:])[k] for a in hit]  # noqa: E731
    return flat(packed, slice(0, n)), flat(whole, slice(shift, None))


def test_chunking_and_blocks_that_straddle_tiles_give_the_same_hits(bunny_mesh):
    """The pair loop's result does not depend on how pairs fall into chunks, nor on how rays fall into blocks."""
    v, f = bunny_mesh
    cam = Camera(position=(0.3, 0.2, 1.6), look_at=(0.0, 0.0, 0.0), fov_deg=40)
    w = h = 32
    hit, ref, pix, need = tile_hits(v, f, cam, w, h, np.array([[0.5, 0.5]]))
    assert need > 7
    for chunk in (1, 7):  # every pair its own iteration; chunks that cut blocks' pairs apart
        other, _, _, _ = tile_hits(v, f, cam, w, h, np.array([[0.5, 0.5]]), chunk=chunk)
        for a, b in zip(hit, other, strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    g = geometry(v, f)
    frame = camera_frame(cam, w, h)
    packed, whole = straddled(g, camera_tiles(g, frame, w, h)[0], frame, w, h)
    for a, b in zip(packed, whole, strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_straddling_block_keeps_each_rays_tie_of_its_own_tile():
    """X and Y overlap exactly (equal t). Tile A lists [F, X, Y]: X wins on the lower slot. Tile B lists
    [F, X, G1 ... G14, Y]: Y sits in slot 0 of the second item. A block with rays of both tiles must still give
    A's rays X, as a block of tile A alone does."""
    w, h = 16, 8
    cam = Camera(position=(0.0, 0.0, 5.0), look_at=(0.0, 0.0, 0.0), fov_deg=30)
    frame = camera_frame(cam, w, h)
    big = lambda z, s=1: [[-4 * s, -4, z], [4 * s, -4, z], [0, 6, z]]  # noqa: E731
    tris = [
        big(-3.0),
        big(0.0),
    ]  # F (behind), X
    for k in range(14):  # G: small, behind, seen only in tile B (the right half)
        x = 0.2 + 0.05 * k
        tris.append([[x, -0.05, -1.0], [x + 0.02, -0.05, -1.0], [x, 0.0, -1.0]])
    tris.append([[-5.0, -5.0, 0.0], [5.0, -5.0, 0.0], [0.0, 7.0, 0.0]])  # Y: coplanar with X, other corners
    v = np.asarray(tris, np.float64).reshape(-1, 3)
    f = np.arange(len(v)).reshape(-1, 3)
    g = geometry(v, f)
    tiles, _ = camera_tiles(g, frame, w, h)
    ts = np.asarray(tiles.tile_start)
    lists = [np.asarray(tiles.item_tris)[ts[k] : ts[k + 1]].ravel() for k in (0, 1)]
    assert [x for x in lists[0] if x < 17] == [0, 1, 16]  # Y is triangle 16
    assert list(lists[1][:17]) == list(range(17))  # ... in tile B the first slot of the second item
    packed, whole = straddled(g, tiles, frame, w, h, shift=20)
    tile_a = (np.arange(w * h - 20) + 20) < RAYS_PER_BLOCK  # the stream's rays of tile A
    assert np.mean(whole[1][tile_a] == 1) > 0.5  # mostly X, on the lower slot (else 1/t straddles a bucket)
    for a, b in zip(packed, whole, strict=True):
        np.testing.assert_array_equal(a, b)


def test_device_binning_lists_what_the_host_reference_lists(bunny_mesh):
    """The jitted binning `prepare` uses gives the host reference's tile lists, entry for entry."""
    v, f = bunny_mesh
    g = geometry(v, f)
    for cam, (w, h) in [
        (Camera(position=(0.3, 0.2, 1.6), look_at=(0.0, 0.0, 0.0), fov_deg=40), (40, 24)),
        (Camera(position=(0.0, 0.05, 0.12), look_at=(0.0, 0.1, 0.0), fov_deg=70), (33, 17)),  # inside the bounds
    ]:
        host, hs = build_camera_tiles(v, f, cam, w, h)
        dev, ds = camera_tiles(g, camera_frame(cam, w, h), w, h)
        assert (hs.n_tiles, hs.n_items, hs.n_pairs_listed, hs.max_items_per_tile) == (
            ds.n_tiles, ds.n_items, ds.n_pairs_listed, ds.max_items_per_tile,
        )  # fmt: skip
        nt = hs.n_tiles
        np.testing.assert_array_equal(np.asarray(host.tile_start), np.asarray(dev.tile_start)[: nt + 1])
        assert np.all(np.asarray(dev.tile_start)[nt:] == ds.n_items)  # padding tiles are empty
        n, t = ds.n_items, f.shape[0]
        a, b = np.asarray(host.item_tris)[:n], np.asarray(dev.item_tris)[:n]
        np.testing.assert_array_equal(np.where(a < t, a, -1), np.where(b < t, b, -1))  # dummy rows differ in index


def test_trace_camera_gives_every_sample_of_every_pixel(bunny_mesh):
    v, f = bunny_mesh
    g = geometry(v, f)
    cam = Camera(position=(0.3, 0.2, 1.6), look_at=(0.0, 0.0, 0.0), fov_deg=40)
    w, h = 20, 12
    offsets = np.array([[0.25, 0.25], [0.75, 0.5]])
    frame = camera_frame(cam, w, h)
    hit = trace_camera(g, frame, w, h, offsets)
    assert hit.tri.shape == (h, w, 2) and hit.normal.shape == (h, w, 2, 3)
    ys, xs = np.mgrid[0:h, 0:w]
    xy = np.stack([xs[..., None] + offsets[None, None, :, 0], ys[..., None] + offsets[None, None, :, 1]], -1)
    ref = bvh_hits(g, frame, ray_directions(frame, jnp.asarray(xy, jnp.float32)).reshape(-1, 3))
    compare(jax_flat(hit), ref)
    assert (np.asarray(hit.tri) >= 0).mean() > 0.2
    # The layout of shared offsets is kept per image size and offsets: other offsets of the same shape get their
    # own (a stale layout would trace the first call's rays), and per-pixel offsets give the same samples.
    other = offsets[::-1] * 0.5
    moved = trace_camera(g, frame, w, h, other)
    xy2 = np.stack([xs[..., None] + other[None, None, :, 0], ys[..., None] + other[None, None, :, 1]], -1)
    compare(jax_flat(moved), bvh_hits(g, frame, ray_directions(frame, jnp.asarray(xy2, jnp.float32)).reshape(-1, 3)))
    per_pixel = trace_camera(g, frame, w, h, np.broadcast_to(offsets, (h * w, 2, 2)))
    for a, b in zip(jax.tree.leaves(per_pixel), jax.tree.leaves(hit), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def jax_flat(hit):
    return jax.tree.map(lambda a: a.reshape((-1,) + a.shape[3:]), hit)
