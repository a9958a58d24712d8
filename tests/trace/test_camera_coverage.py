"""Conservative square coverage (`camera_coverage`) against float64 oracles that know nothing of the tile path:
the exact separating-axis test of triangle and square, the nearest depth of the triangle clipped to the square,
and silhouette edges clipped to the square; and the edge neighbours (`edge_neighbours`) on closed meshes."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from jaxss import scene as primitives
from jaxss.scene import Camera
from jaxss.trace import (
    LIGHT_CREASE,
    OTHER_OBJECT,
    SILHOUETTE,
    TILE,
    build_geometry,
    camera_coverage,
    camera_frame,
    camera_tiles,
    coverage_table,
    edge_neighbours,
    project_points,
)
from jaxss.trace._bundle import pair_loop

W, H = 128, 96
CAM = Camera(position=(0.0, 0.0, 0.0), look_at=(0.0, 0.0, -1.0), up=(0.0, 1.0, 0.0), fov_deg=50.0)


def _setup(verts, faces, obj, lights=None):
    geom, _ = build_geometry(verts, faces, obj, np.zeros(len(faces), np.int32))
    frame = camera_frame(CAM, W, H)
    tiles, _ = camera_tiles(geom, frame, W, H)
    adj = np.full((geom.tri_verts.shape[0], 3), -1, np.int32)
    adj[: len(faces)] = edge_neighbours(verts, faces, obj)
    return tiles, coverage_table(geom, jnp.asarray(adj), tiles, frame, lights), frame


def _squares(rng, half, blocks):
    """Random square centres [B, 64, 2], each block's inside one tile, and the tiles."""
    ntx, nty = W // TILE, H // TILE
    bt = rng.integers(0, ntx * nty, blocks)
    lx, ly = (rng.uniform(half, TILE - half, (blocks, 64)) for _ in range(2))
    xy = np.stack([(bt % ntx)[:, None] * TILE + lx, (bt // ntx)[:, None] * TILE + ly], -1).astype(np.float32)
    return xy, bt.astype(np.int32)


def _sat(px, py, cx, cy, h):
    """Exact overlap [L, T] of triangles (px, py [T, 3], screen) and squares (cx, cy [L], half-size h), float64."""
    cx, cy = cx[:, None, None], cy[:, None, None]
    ok = (px.max(1) >= cx[..., 0] - h) & (px.min(1) <= cx[..., 0] + h)
    ok &= (py.max(1) >= cy[..., 0] - h) & (py.min(1) <= cy[..., 0] + h)
    for i in range(3):
        nx, ny = -(py[:, (i + 1) % 3] - py[:, i]), px[:, (i + 1) % 3] - px[:, i]
        proj = nx[:, None] * px + ny[:, None] * py  # [T, 3]
        c = nx * cx[..., 0] + ny * cy[..., 0]
        r = h * (np.abs(nx) + np.abs(ny))
        ok &= (proj.max(1) >= c - r) & (proj.min(1) <= c + r)
    return ok


def _soup(rng, n, obj=None):
    """Triangles in front of the camera, 0.05 to 20 px across, each its own object unless `obj` is given."""
    z = rng.uniform(2.0, 50.0, n)
    px_size = 2 * np.tan(np.radians(25.0)) * z / H
    centre = np.stack([rng.uniform(-0.55, 0.55, n) * z, rng.uniform(-0.42, 0.42, n) * z, -z], 1)
    size = np.exp(rng.uniform(np.log(0.05), np.log(20.0), n)) * px_size
    verts = (centre[:, None, :] + rng.normal(size=(n, 3, 3)) * size[:, None, None]).reshape(-1, 3)
    return verts, np.arange(3 * n).reshape(n, 3), np.arange(n, dtype=np.int32) if obj is None else obj


@pytest.mark.parametrize("half", [0.25, 0.125])
def test_overlap_bit_is_the_exact_separating_axis_test(half):
    rng = np.random.default_rng(7)
    verts, faces, obj = _soup(rng, 200)
    tiles, table, frame = _setup(verts, faces, obj)
    xy, bt = _squares(rng, half, 48)
    missed = -np.ones(xy.shape[:2], np.int32)  # the lanes' samples missed: every triangle counts
    bits = np.asarray(camera_coverage(tiles, table, frame, jnp.asarray(xy), missed, missed, bt, half=half))
    x, y, _ = project_points(CAM, W, H, verts)
    px, py = x.reshape(-1, 3), y.reshape(-1, 3)
    c = xy.reshape(-1, 2).astype(np.float64)
    exact = _sat(px, py, c[:, 0], c[:, 1], half).any(1)
    near = _sat(px, py, c[:, 0], c[:, 1], half + 1e-4).any(1)
    fired = (bits.reshape(-1) & OTHER_OBJECT) > 0
    assert exact.sum() > 500 and (~exact).sum() > 500  # both outcomes are well represented
    assert not (exact & ~fired).any(), "a square that a triangle overlaps was not flagged"
    assert not (fired & ~near).any(), "a square more than 1e-4 px from every triangle was flagged"
    assert not (bits & SILHOUETTE).any()  # no lane's sample is on an object


def test_squares_touching_an_edge_are_flagged_at_1024_px():
    """Squares placed against triangle edges, from 4e-5 px inside to 4e-5 px outside, at 1024 x 1024 where the
    pixel coordinates round most: every one that overlaps (exact, float64) is flagged, none beyond 2e-4 px (the
    margin doubles above 512 px, with the float32 step of the coordinates)."""
    rng = np.random.default_rng(3)
    n, w, h = 64, 1024, 1024
    verts, faces, obj = _soup(rng, n)
    tri = verts.reshape(n, 3, 3)
    c = tri.mean(1, keepdims=True)
    verts = (c + (tri - c) * (8 * H / h)).reshape(-1, 3)  # 0.4 to 160 px across at 1024 x 1024
    geom, _ = build_geometry(verts, faces, obj, np.zeros(n, np.int32))
    frame = camera_frame(CAM, w, h)
    tiles, _ = camera_tiles(geom, frame, w, h)
    adj = np.full((geom.tri_verts.shape[0], 3), -1, np.int32)
    table = coverage_table(geom, jnp.asarray(adj), tiles, frame)
    x, y, _ = project_points(CAM, w, h, verts)
    px, py = x.reshape(-1, 3), y.reshape(-1, 3)
    half = 0.125
    centres = []
    for t in range(n):
        for i in range(3):
            a, b = np.array([px[t, i], py[t, i]]), np.array([px[t, (i + 1) % 3], py[t, (i + 1) % 3]])
            o = np.array([px[t, (i + 2) % 3], py[t, (i + 2) % 3]])
            out = np.array([b[1] - a[1], a[0] - b[0]]) / np.linalg.norm(b - a)
            out = -out if np.dot(o - a, out) > 0 else out
            for s in rng.uniform(0.3, 0.7, 4):  # the square's corner or side on the edge, then moved by d
                d = rng.uniform(-4e-5, 4e-5)
                centres.append(a + s * (b - a) + out * (half * (abs(out[0]) + abs(out[1])) + d))
    cen = np.array([p for p in centres if half < p[0] < w - half and half < p[1] < h - half])
    bt = (np.floor(cen[:, 1] / TILE) * (w // TILE) + np.floor(cen[:, 0] / TILE)).astype(np.int32)
    xy = np.repeat(cen[:, None, :], 64, 1).astype(np.float32)  # one square per block
    missed = -np.ones(xy.shape[:2], np.int32)
    bits = np.asarray(camera_coverage(tiles, table, frame, jnp.asarray(xy), missed, missed, bt, half=half))[:, 0]
    c64 = xy[:, 0].astype(np.float64)
    exact = _sat(px, py, c64[:, 0], c64[:, 1], half).any(1)
    near = _sat(px, py, c64[:, 0], c64[:, 1], half + 2e-4).any(1)
    fired = (bits & OTHER_OBJECT) > 0
    assert exact.sum() > 200 and (~exact).sum() > 200
    assert not (exact & ~fired).any(), f"{int((exact & ~fired).sum())} squares touching an edge were not flagged"
    assert not (fired & ~near).any()


def _clip(poly, cx, cy, h):
    """Sutherland-Hodgman: polygon [N, 3] (x, y, k) clipped to the square; k interpolated linearly."""
    for axis, sign, bound in ((0, 1, cx + h), (0, -1, cx - h), (1, 1, cy + h), (1, -1, cy - h)):
        out = []
        for i in range(len(poly)):
            p, q = poly[i], poly[(i + 1) % len(poly)]
            pin, qin = sign * (p[axis] - bound) <= 0, sign * (q[axis] - bound) <= 0
            if pin:
                out.append(p)
            if pin != qin:
                s = (bound - p[axis]) / (q[axis] - p[axis])
                out.append(p + s * (q - p))
        poly = np.array(out)
        if len(poly) == 0:
            return poly
    return poly


def test_depth_bound_never_misses_a_triangle_that_can_be_in_front():
    """Lanes whose sample lies on a tilted wall: another object's triangle flags the square whenever some point of
    it inside the square is nearer than the wall's farthest point over the square (exact, clipped in float64)."""
    rng = np.random.default_rng(11)
    n = 150
    # the wall: z = -20 + 0.3 x, one big triangle pair behind everything of interest; small triangles around it
    wall = np.array([[-40, -40, -32.0], [40, -40, -8.0], [40, 40, -8.0], [-40, 40, -32.0]])
    verts, faces, obj = _soup(rng, n)
    z = rng.uniform(12.0, 30.0, n)  # small triangles near the wall's depth, in front of and behind it
    tri = verts.reshape(n, 3, 3)
    tri = tri / (-tri[:, :, 2:].mean(1, keepdims=True)) * z[:, None, None]
    verts = np.concatenate([tri.reshape(-1, 3), wall])
    faces = np.concatenate([faces, 3 * n + np.array([[0, 1, 2], [0, 2, 3]])])
    obj = np.concatenate([obj, [n, n]]).astype(np.int32)
    tiles, table, frame = _setup(verts, faces, obj)
    half = 0.25
    xy, bt = _squares(rng, half, 48)
    # each lane's sample: the wall triangle its centre ray hits
    x, y, depth = project_points(CAM, W, H, verts)
    wpx, wpy = x[3 * n :].reshape(1, 4), y[3 * n :].reshape(1, 4)
    c = xy.reshape(-1, 2).astype(np.float64)
    in_first = _sat(wpx[:, [0, 1, 2]], wpy[:, [0, 1, 2]], c[:, 0], c[:, 1], 0.0)[:, 0]
    wall_tri = np.where(in_first, n, n + 1).astype(np.int32).reshape(xy.shape[:2])
    bits = camera_coverage(
        tiles, table, frame, jnp.asarray(xy), np.full(wall_tri.shape, n, np.int32), wall_tri, bt, half=half
    )
    fired = (np.asarray(bits).reshape(-1) & OTHER_OBJECT) > 0
    # 1 / depth is linear on the screen over a plane: k at the corners of each shape
    k = 1.0 / depth
    kx, ky, kk = (a[: 3 * n].reshape(n, 3) for a in (x, y, k))
    corners = np.array([[-1, -1], [1, -1], [-1, 1], [1, 1]]) * half

    def wall_k(px_, py_):  # the wall plane's 1 / depth at screen points (from its first triangle's corners)
        a = np.c_[wpx[0, :3], wpy[0, :3], np.ones(3)]
        coef = np.linalg.solve(a, k[3 * n : 3 * n + 3])
        return coef[0] * px_ + coef[1] * py_ + coef[2]

    exact = np.zeros(len(c), bool)
    hits = _sat(kx, ky, c[:, 0], c[:, 1], half)
    for lane, t in zip(*np.nonzero(hits), strict=True):
        poly = _clip(np.c_[kx[t], ky[t], kk[t]], c[lane, 0], c[lane, 1], half)
        if len(poly) and poly[:, 2].max() >= wall_k(c[lane, 0] + corners[:, 0], c[lane, 1] + corners[:, 1]).min():
            exact[lane] = True
    behind_only = hits.any(1) & ~exact
    assert exact.sum() > 100 and behind_only.sum() > 20  # both cases occur
    assert not (exact & ~fired).any(), "a triangle that can show in front of the sample's surface was not flagged"
    # the bound is a bound: it lets most triangles that lie wholly behind the wall go
    assert (behind_only & ~fired).sum() >= 0.5 * behind_only.sum()


def _crosses(p, q, cx, cy, h):
    """Liang-Barsky: whether segment p -> q (screen, float64) meets the square."""
    t0, t1 = 0.0, 1.0
    d = q - p
    for dim, lo, hi in ((0, cx - h, cx + h), (1, cy - h, cy + h)):
        if d[dim] == 0:
            if p[dim] < lo or p[dim] > hi:
                return False
            continue
        a, b = (lo - p[dim]) / d[dim], (hi - p[dim]) / d[dim]
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    return t0 <= t1


def test_silhouette_bit_catches_every_silhouette_edge_crossing_the_square():
    """A sphere (a closed mesh): every square that a silhouette edge crosses (faces turned differently to the
    camera, by float64 facing) is flagged on the sphere's own object; squares far inside its disc are not."""
    rng = np.random.default_rng(3)
    v, f, _, _ = primitives.sphere(1.0, segments=24, rings=12)
    v = np.asarray(v, np.float64) + [0.2, -0.1, -4.0]
    f = np.asarray(f)
    obj = np.zeros(len(f), np.int32)
    tiles, table, frame = _setup(v, f, obj)
    half = 0.125
    xy, bt = _squares(rng, half, 64)
    none = -np.ones(xy.shape[:2], np.int32)  # the sample on the sphere, no depth bound (no triangle)
    bits = camera_coverage(tiles, table, frame, jnp.asarray(xy), np.zeros_like(none), none, bt, half=half)
    fired = (np.asarray(bits).reshape(-1) & SILHOUETTE) > 0
    assert not (np.asarray(bits) & OTHER_OBJECT).any()
    # silhouette edges in float64: neighbours across the edge face the camera differently
    adj = edge_neighbours(v, f, obj)
    tri = v[f]
    facing = np.einsum("ij,ij->i", np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), tri[:, 0]) > 0
    x, y, _ = project_points(CAM, W, H, v)
    scr = np.c_[x, y]
    edges = [
        (f[t, (i + 1) % 3], f[t, (i + 2) % 3])
        for t in range(len(f))
        for i in range(3)
        if adj[t, i] < 0 or facing[adj[t, i]] != facing[t]
    ]
    assert len(edges) > 20
    c = xy.reshape(-1, 2).astype(np.float64)
    exact = np.array([any(_crosses(scr[a], scr[b], cx, cy, half) for a, b in edges) for cx, cy in c])
    assert exact.sum() > 5, "too few squares on the silhouette to test"
    assert not (exact & ~fired).any(), "a square that a silhouette edge crosses was not flagged"
    centre = np.array(project_points(CAM, W, H, np.array([[0.2, -0.1, -4.0]]))[:2])[:, 0]
    deep = np.linalg.norm(c - centre, axis=1) < 0.5 * np.abs(x[f].max() - x[f].min()) / 2
    assert deep.sum() > 10 and not fired[deep].any()  # the sphere's inside holds no silhouette


def _segment_distance(p, a, b):
    """Distance of points p [N, 2] from segment a -> b (float64)."""
    d = b - a
    t = np.clip(((p - a) @ d) / max(float(d @ d), 1e-300), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * d), axis=1)


@pytest.mark.parametrize("light", ["point", "sun"])
def test_light_crease_bit_catches_every_edge_where_the_faces_turn_to_a_light_differently(light):
    """A turned box, three faces towards the camera, lit so that some turn to the light and some away: every
    square that such an edge crosses (both triangles facing the camera, their planes on different sides of the
    light, by float64) is flagged `LIGHT_CREASE` on the box's own object; squares 2 px or more from every edge are
    not, and without lights nothing is."""
    rng = np.random.default_rng(11)
    v, f, _, _ = primitives.box((1.0, 1.0, 1.0))
    m = primitives.transform_matrix(translate=(0.1, -0.1, -3.2), rotate_deg=(25.0, 35.0, 0.0))
    v = np.asarray(primitives.apply_transform(m, np.asarray(v, np.float64))[0], np.float64)
    f = np.asarray(f)
    obj = np.zeros(len(f), np.int32)
    if light == "point":  # beside the camera, on the side of one visible face only
        lights = (np.array([[3.0, 0.5, -1.5]]), np.zeros((1, 3)), np.array([True]))
    else:  # travelling along -x, slightly down: the +x faces lit
        lights = (
            np.zeros((1, 3)),
            np.array([[-1.0, -0.2, 0.1]]) / np.linalg.norm([-1.0, -0.2, 0.1]),
            np.array([False]),
        )
    jl = tuple(jnp.asarray(a, jnp.float32 if a.dtype != bool else bool) for a in lights)
    tiles, table, frame = _setup(v.astype(np.float32), f, obj, jl)
    # light creases in float64
    adj = edge_neighbours(v, f, obj)
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    cam = np.einsum("ij,ij->i", n, -tri[:, 0]) > 0  # the camera at the origin
    to = lights[0][0] - tri[:, 0] if light == "point" else np.broadcast_to(-lights[1][0], tri[:, 0].shape)
    lit = (np.einsum("ij,ij->i", n, to) > 0) == cam
    edges = [
        (f[t, (i + 1) % 3], f[t, (i + 2) % 3])
        for t in range(len(f))
        for i in range(3)
        if adj[t, i] >= 0 and cam[t] and cam[adj[t, i]] and lit[t] != lit[adj[t, i]]
    ]
    assert len(edges) >= 2, "the light turns no visible crease"
    x, y, _ = project_points(CAM, W, H, v)
    scr = np.c_[x, y]
    # half the blocks in tiles the creases pass through, half anywhere
    along = np.concatenate([scr[a] + np.linspace(0, 1, 50)[:, None] * (scr[b] - scr[a]) for a, b in edges])
    on = np.unique((along[:, 1] // TILE).astype(int) * (W // TILE) + (along[:, 0] // TILE).astype(int))
    half = 0.125
    xy, bt = _squares(rng, half, 96)
    pick = rng.choice(on, 48)
    xy[:48] += ((pick - bt[:48]) % (W // TILE) * TILE)[:, None, None] * [1, 0]
    xy[:48] += ((pick // (W // TILE) - bt[:48] // (W // TILE)) * TILE)[:, None, None] * [0, 1]
    bt[:48] = pick
    none = -np.ones(xy.shape[:2], np.int32)
    bits = np.asarray(camera_coverage(tiles, table, frame, jnp.asarray(xy), np.zeros_like(none), none, bt, half=half))
    fired = (bits.reshape(-1) & LIGHT_CREASE) > 0
    c = xy.reshape(-1, 2).astype(np.float64)
    exact = np.array([any(_crosses(scr[a], scr[b], cx, cy, half) for a, b in edges) for cx, cy in c])
    assert exact.sum() > 30, "too few squares on the creases to test"
    assert not (exact & ~fired).any(), "a square that a light crease crosses was not flagged"
    every = {(f[t, (i + 1) % 3], f[t, (i + 2) % 3]) for t in range(len(f)) for i in range(3)}
    far = np.min([_segment_distance(c, scr[a], scr[b]) for a, b in every], axis=0) >= 2.0
    assert far.sum() > 100 and not fired[far].any()
    # without lights the table marks no crease, and the bit never fires
    tiles, table, frame = _setup(v.astype(np.float32), f, obj)
    bits = np.asarray(camera_coverage(tiles, table, frame, jnp.asarray(xy), np.zeros_like(none), none, bt, half=half))
    assert not (bits & LIGHT_CREASE).any() and ((np.asarray(table.code) >> 3) & 7).sum() == 0


def test_edge_neighbours_pair_every_edge_of_closed_meshes_once():
    for v, f, *_ in (primitives.box((1.0, 2.0, 0.5)), primitives.sphere(1.0, segments=12, rings=6)):
        v, f = np.asarray(v, np.float64), np.asarray(f)
        adj = edge_neighbours(v, f, np.zeros(len(f), np.int32))
        tri = v[f]
        area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        live = area > 0
        assert (adj[live] >= 0).all()  # closed: every edge of a real triangle has a neighbour
        for t, i in zip(*np.nonzero(adj >= 0), strict=True):
            n = adj[t, i]
            assert t in adj[n]  # symmetric
            a, b = {tuple(v[f[t, (i + 1) % 3]])}, {tuple(v[f[t, (i + 2) % 3]])}
            assert (a | b) <= {tuple(p) for p in v[f[n]]}  # the neighbour has the edge's two corners
    # one triangle: no neighbour; an edge shared by three triangles (not a 2-manifold): none either
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1.0]])
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    np.testing.assert_array_equal(edge_neighbours(v, f[:1], np.zeros(1)), -np.ones((1, 3)))
    assert (edge_neighbours(v, f, np.zeros(3))[:, 2] == -1).all()
    # a triangle wound against its neighbour (the edge run the same way by both) has none there
    np.testing.assert_array_equal(edge_neighbours(v, np.array([[0, 1, 2], [0, 1, 3]]), np.zeros(2)), -np.ones((2, 3)))
    # two objects touching along an edge are not neighbours
    two = edge_neighbours(v, f[:2], np.array([0, 1]))
    assert (two == -1).all() and (edge_neighbours(v, f[:2], np.zeros(2))[:, 2] >= 0).all()


def test_pair_loop_ors_bit_sets_per_block():
    """`pair_loop(bits=...)` combines each block's values by OR over its groups' items, across chunk borders."""
    rng = np.random.default_rng(2)
    n_items, r, bits = 40, 8, 3
    table = rng.integers(0, 1 << bits, (n_items, r)).astype(np.int32)
    owner = np.sort(rng.integers(0, 6, 9)).astype(np.int32)  # groups of blocks 0..5 (some blocks without any)
    begin = rng.integers(0, n_items - 8, 9).astype(np.int32)
    count = rng.integers(0, 8, 9).astype(np.int32)
    t = jnp.asarray(table)

    def test(item, pb, valid):
        return jnp.where(valid[:, None], t[item], 0)

    init = jnp.zeros((6, r), jnp.int32)
    got, total, _ = pair_loop(
        jnp.asarray(begin), jnp.asarray(count), test, init, 5, owner=jnp.asarray(owner), bits=bits
    )
    want, by_max = np.zeros((6, r), np.int32), np.zeros((6, r), np.int32)
    for b0, c, o in zip(begin, count, owner, strict=True):
        for i in range(b0, b0 + c):
            want[o] |= table[i]
            by_max[o] = np.maximum(by_max[o], table[i])
    np.testing.assert_array_equal(np.asarray(got), want)
    assert int(total) == count.sum()
    assert (want != by_max).any()  # the data tell OR from max
