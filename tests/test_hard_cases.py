"""Hard cases stay numerically stable: each test is a promise, checked against an independent answer.

Every test in this module runs with `jax_debug_nans` on (a NaN produced by a jitted program fails it).
The list of promises is in the README ("What the hard-case suite promises"); the band each comparison
leaves out is stated in its test.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import geometry
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from oracle import closest_hit_f64

from jaxss import scene as P
from jaxss.render import ShadeConfig, exact_config, prepare
from jaxss.sampling.sas import pass1
from jaxss.scene import Camera, Light, Material, Object, Scene
from jaxss.scene._primitives import _grid_faces
from jaxss.trace import any_hit, closest_hit

EPS32 = float(np.finfo(np.float32).eps)


@pytest.fixture(autouse=True)
def debug_nans():
    old = jax.config.jax_debug_nans
    jax.config.update("jax_debug_nans", True)
    yield
    jax.config.update("jax_debug_nans", old)


# ---------------------------------------------------------------------------------------------------------
# watertightness: a million rays at shared vertices and edges
# ---------------------------------------------------------------------------------------------------------


def _fan(n=24, radius=1.0):
    """An open triangle fan in the plane z = 0: a centre vertex shared by n triangles."""
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    v = np.concatenate([[[0.0, 0.0, 0.0]], np.stack([radius * np.cos(a), radius * np.sin(a), 0 * a], 1)])
    f = np.array([[0, 1 + i, 1 + (i + 1) % n] for i in range(n)])
    return v, f


def _aimed_at_vertices_and_edges(v, f, n, rng, normal_of):
    """n rays aimed at every vertex and at points along every edge (ends included), crossing the surface
    at least 17 degrees from its tangent plane, from 3 units away."""
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    s = np.linspace(0.0, 1.0, 9)
    targets = np.concatenate(
        [v, (v[edges[:, 0], None] * (1 - s[None, :, None]) + v[edges[:, 1], None] * s[None, :, None]).reshape(-1, 3)]
    )
    targets = np.resize(targets, (n, 3))
    normal = normal_of(targets)
    d = rng.normal(size=targets.shape)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d = np.where((np.einsum("ij,ij->i", d, normal) > 0)[:, None], -d, d)
    d = np.where((np.einsum("ij,ij->i", d, normal) > -0.3)[:, None], d - normal, d)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return targets - 3.0 * d, d


@pytest.mark.parametrize(
    "scale,offset",
    [(1.0, 0.0), (1e-4, 0.0), (1e5, 0.0), (1.0, 1e5)],
    ids=["unit", "scaled 1e-4", "scaled 1e5", "moved 1e5"],
)
def test_no_ray_leaks_through_shared_vertices_and_edges(icosphere, scale, offset):
    # 4 x 262,144 rays (over a million in all) at the icosphere's vertices and edges and at a fan's centre and
    # spokes, for the unit mesh, the mesh scaled by 1e-4 and 1e5 and moved 1e5 from the origin.
    rng = np.random.default_rng(7)
    vs, fs = icosphere
    vf, ff = _fan()
    vf = vf * 0.5 + [0.0, 0.0, 2.0]  # the fan floats above the sphere
    centre = np.array([1.0, -2.0, 3.0]) * offset
    n_sphere, n_fan = 196_608, 65_536
    o1, d1 = _aimed_at_vertices_and_edges(vs, fs, n_sphere, rng, lambda p: p / np.linalg.norm(p, axis=1)[:, None])
    o2, d2 = _aimed_at_vertices_and_edges(vf, ff, n_fan, rng, lambda p: np.tile([0.0, 0.0, 1.0], (len(p), 1)))
    v = np.concatenate([vs, vf]) * scale + centre
    f = np.concatenate([fs, ff + len(vs)])
    obj = np.concatenate([np.zeros(len(fs)), np.ones(len(ff))]).astype(np.int32)
    o = np.concatenate([o1, o2]) * scale + centre
    d = np.concatenate([d1, d2])
    g = geometry(v.astype(np.float32), f, obj)
    h = closest_hit(g, o.astype(np.float32), d.astype(np.float32))
    tri, hobj = np.asarray(h.tri), np.asarray(h.obj)
    assert len(tri) == 262_144
    # Sphere rays all hit (the sphere is closed; a ray may meet the fan above it first). The fan is open: its
    # rays, from above, must hit it wherever they aim inside the rim polygon (the centre vertex and spokes).
    fan_rays = np.arange(len(tri)) >= n_sphere
    target_r = np.linalg.norm((o2 + 3.0 * d2)[:, :2], axis=1)
    inner = target_r < 0.999 * 0.5 * np.cos(np.pi / 24)
    assert np.all(tri[~fan_rays] >= 0), f"{int((tri[~fan_rays] < 0).sum())} sphere rays leaked ({scale=}, {offset=})"
    # ... and hit where they enter, 3 units along (a ray that slipped in at a vertex would hit the far side)
    t = np.asarray(h.t)
    on_sphere = ~fan_rays & (hobj == 0)
    tol = 3.0 * scale * 1e-4 + 8 * EPS32 * np.abs(centre).max()
    assert on_sphere.mean() > 0.5
    assert np.all(np.abs(t[on_sphere] - 3.0 * scale) <= tol), "a ray entered the sphere through a crack"
    assert np.all(hobj[fan_rays][inner] == 1), f"{int((hobj[fan_rays][inner] != 1).sum())} fan rays leaked"
    assert np.all(np.asarray(h.status) == 0)
    assert np.all(np.isfinite(np.asarray(h.t)[tri >= 0]))


# ---------------------------------------------------------------------------------------------------------
# grazing rays against the float64 oracle
# ---------------------------------------------------------------------------------------------------------


def test_grazing_rays_agree_with_float64_outside_a_stated_band():
    # A square [-1, 1]^2 in z = 0 made of 32 triangles (shared interior edges and vertices). Rays cross the plane at a
    # random point q within 1e-4 radians of it, from 0.5-2 units away, both from above and from below.
    # Band: a float32 kernel places the crossing to within about k * eps * L / sin(alpha) along the plane
    # (the triangle's projection across a grazing ray is thinner by sin(alpha)); with k = 8, rays whose float64
    # crossing lies closer than that to the square's border may disagree. Nowhere else may they.
    rng = np.random.default_rng(3)
    gy, gx = np.mgrid[0:5, 0:5] / 2.0 - 1.0
    v = np.stack([gx.ravel(), gy.ravel(), np.zeros(25)], 1)
    f = _grid_faces(4, 4)
    n = 20_000
    alpha = rng.uniform(-1e-4, 1e-4, n)
    alpha = np.where(np.abs(alpha) < 1e-7, 1e-7, alpha)
    phi = rng.uniform(0, 2 * np.pi, n)
    d = np.stack([np.cos(alpha) * np.cos(phi), np.cos(alpha) * np.sin(phi), -np.sin(alpha)], 1)
    q = np.concatenate([rng.uniform(-1.3, 1.3, (n, 2)), np.zeros((n, 1))], 1)
    L = rng.uniform(0.5, 2.0, n)
    o32 = (q - L[:, None] * d).astype(np.float32)
    d32 = d.astype(np.float32)
    g = geometry(v.astype(np.float32), f)
    h = closest_hit(g, o32, d32)
    t64, tri64, *_ = closest_hit_f64(v[f[:, 0]], v[f[:, 1]], v[f[:, 2]], o32, d32)
    hit, hit64 = np.asarray(h.tri) >= 0, tri64 >= 0
    # the float64 crossing of the rounded ray with the plane, and its distance to the square's border
    o64, dd = o32.astype(np.float64), d32.astype(np.float64)
    qq = o64 + (-o64[:, 2] / dd[:, 2])[:, None] * dd
    border = np.abs(np.maximum(np.abs(qq[:, 0]), np.abs(qq[:, 1])) - 1.0)
    sin_a = np.abs(dd[:, 2]) / np.linalg.norm(dd, axis=1)
    band = border < 8 * EPS32 * (np.abs(o64).max(axis=1) + L) / sin_a
    assert band.mean() < 0.35, f"the band covers {band.mean():.1%} of the rays: too wide to test anything"
    bad = (hit != hit64) & ~band
    assert not bad.any(), f"{int(bad.sum())} grazing rays disagree with float64 outside the band"
    both = hit & hit64 & ~band
    assert both.sum() > 5000
    # distances agree to the same relative order (a grazing ray's t is ill-conditioned by 1 / sin(alpha))
    t = np.asarray(h.t)[both]
    assert np.all(np.abs(t - t64[both]) <= 8 * EPS32 * (np.abs(o64[both]).max(axis=1) + L[both]) / sin_a[both])


# ---------------------------------------------------------------------------------------------------------
# rays that start on a surface or inside a node; flat (zero-volume) BVH nodes
# ---------------------------------------------------------------------------------------------------------


def test_rays_starting_on_a_triangle_do_not_hit_it_and_flat_nodes_work():
    # Two flat grids in z = 0 and z = -1: every BVH node around them is zero-thick in z.
    v, f, _, _ = P.plane((2.0, 2.0))
    v = v[:, [0, 2, 1]]
    v2 = v + [0.0, 0.0, -1.0]
    g = geometry(
        np.concatenate([v, v2]).astype(np.float32),
        np.concatenate([f, f + len(v)]),
        np.repeat([0, 1], len(f)).astype(np.int32),
    )
    rng = np.random.default_rng(5)
    n = 4096
    o = np.concatenate([rng.uniform(-0.8, 0.8, (n, 2)), np.zeros((n, 1))], 1).astype(np.float32)  # on z = 0
    down = np.concatenate([rng.normal(0, 0.05, (n, 2)), -np.ones((n, 1))], 1).astype(np.float32)
    h = closest_hit(g, o, down)
    # t > 0 is strict: the surface the ray starts on is not hit; the one below is, at t = 1 (units of d)
    assert np.all(np.asarray(h.obj) == 1)
    np.testing.assert_allclose(np.asarray(h.t), 1.0, rtol=1e-6)
    up = -down
    h_up = closest_hit(g, o, up)
    assert np.all(np.asarray(h_up.tri) < 0)
    occ, st_ = any_hit(g, o, up, jnp.full((n,), 10.0, jnp.float32))
    assert not np.any(np.asarray(occ)) and np.all(np.asarray(st_) == 0)
    # rays lying in the plane of the upper grid and its flat nodes, starting on it (d_z = +0.0 and -0.0):
    # the plane is edge-on to them, never hit
    flat = np.concatenate([rng.normal(size=(n, 2)), np.zeros((n, 1))], 1).astype(np.float32)
    flat[n // 2 :, 2] = -0.0
    assert np.signbit(flat[-1, 2]) and not np.signbit(flat[0, 2])
    h_flat = closest_hit(g, o, flat)
    assert np.all(np.asarray(h_flat.tri) < 0)
    for x in (h.t, h.b1, h.b2, h.normal):
        assert np.all(np.isfinite(np.asarray(x)[np.asarray(h.tri) >= 0]))


# ---------------------------------------------------------------------------------------------------------
# property test: random triangles and rays against the float64 oracle
# ---------------------------------------------------------------------------------------------------------

_coord = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False, width=32)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(_coord, min_size=15, max_size=15))
def test_random_triangle_and_ray_agree_with_float64(vals):
    # Outside a band (the ray within 1e-3 of the triangle's plane, or its crossing within 1e-3 barycentric
    # of an edge, or t below 1e-4 of the scene size) a float32 hit is a float64 hit at the same distance.
    a = np.asarray(vals, np.float32).reshape(5, 3)
    tri, o, d = a[:3], a[3], a[4]
    assume(np.linalg.norm(d) >= 1e-2)
    g = geometry(tri, np.array([[0, 1, 2]]))
    h = closest_hit(g, o[None], d[None])
    t64, tri64, *_ = closest_hit_f64(tri[0:1], tri[1:2], tri[2:3], o[None], d[None])
    e1, e2 = tri[1].astype(np.float64) - tri[0], tri[2].astype(np.float64) - tri[0]
    nrm = np.cross(e1, e2)
    area2 = np.linalg.norm(nrm)
    dd = d.astype(np.float64) / np.linalg.norm(d)
    if area2 < 1e-3:  # (near-)degenerate: a hit, if any, is a finite one
        assert int(h.tri[0]) < 0 or np.isfinite(float(h.t[0]))
        return
    cos = abs(float(nrm @ dd)) / area2
    assume(cos >= 1e-2)
    # barycentrics of the plane crossing, and t
    tt = float(nrm @ (tri[0] - o.astype(np.float64))) / float(nrm @ d)
    p = o + tt * d.astype(np.float64)
    w1 = float(np.cross(p - tri[0], e2) @ nrm) / area2**2  # p - v0 = w1 e1 + w2 e2
    w2 = float(np.cross(e1, p - tri[0]) @ nrm) / area2**2
    margin = min(w1, w2, 1 - w1 - w2)
    # float32 rounding of coordinates up to C moves barycentrics by ~eps C L / (2 area) and t by
    # ~eps C / (cos dist): a band 256 times that (and at least 1e-3) is left out
    c = float(np.abs(a).max())
    edge = max(np.linalg.norm(e1), np.linalg.norm(e2), np.linalg.norm(tri[2].astype(np.float64) - tri[1]))
    dist = abs(tt) * np.linalg.norm(d)
    assume(abs(margin) >= max(1e-3, 256 * EPS32 * c * edge / area2) and dist >= 1e-3 * c)
    assert (int(h.tri[0]) >= 0) == (int(tri64[0]) >= 0), (vals, margin, tt)
    if int(tri64[0]) >= 0:
        assert float(h.t[0]) == pytest.approx(float(t64[0]), rel=1e-4 + 256 * EPS32 * c / (cos * dist))


def test_rays_aimed_at_random_triangles_hit_them_at_the_float64_distance():
    # Rays aimed at a point inside a random triangle (barycentrics at least 0.02 from every edge, from 0.5 to 20
    # away, not grazing): at least 150 of the 200 cases must be hits whose float32 t matches float64's.
    compared = []

    @settings(
        max_examples=200,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
    )
    @given(
        st.lists(_coord, min_size=12, max_size=12),
        st.floats(0.02, 0.96),
        st.floats(0.02, 0.96),
        st.floats(0.5, 20.0),
    )
    def check(vals, u, v, dist):
        a = np.asarray(vals, np.float32).reshape(4, 3)
        tri, d = a[:3], a[3].astype(np.float64)
        assume(u + v <= 0.98 and np.linalg.norm(d) >= 1e-2)
        e1, e2 = tri[1].astype(np.float64) - tri[0], tri[2].astype(np.float64) - tri[0]
        nrm = np.cross(e1, e2)
        assume(np.linalg.norm(nrm) >= 1e-2 * max(np.linalg.norm(e1), np.linalg.norm(e2)) ** 2)  # not a sliver
        d /= np.linalg.norm(d)
        assume(abs(nrm @ d) / np.linalg.norm(nrm) >= 0.05)  # not grazing
        p = tri[0] + u * e1 + v * e2
        o = (p - dist * d).astype(np.float32)
        t64, tri64, *_ = closest_hit_f64(tri[0:1], tri[1:2], tri[2:3], o[None], d[None].astype(np.float32))
        assume(int(tri64[0]) == 0)  # the float32 origin and direction still aim inside in float64
        h = closest_hit(geometry(tri, np.array([[0, 1, 2]])), o[None], d[None].astype(np.float32))
        assert int(h.tri[0]) == 0, (vals, u, v, dist)
        assert float(h.t[0]) == pytest.approx(float(t64[0]), rel=1e-4)
        compared.append(1)

    check()
    assert len(compared) >= 150


# ---------------------------------------------------------------------------------------------------------
# extreme scales: ObjectIDs and shadow acne against the float64 oracle
# ---------------------------------------------------------------------------------------------------------

SIZE = 48


def _boxes_scene(scale: float, offset: float) -> Scene:
    """A floor, an upright box and a rotated box under a low point light (flat faces only), scaled and moved."""
    c = np.array([1.0, 0.5, -2.0]) * offset

    def place(m, matrix):
        vv, ff, _, _ = m
        vv, _ = P.apply_transform(matrix, vv)
        return vv * scale + c, ff

    floor = place(P.plane((8.0, 8.0)), P.transform_matrix())
    box_a = place(P.box((1.0, 1.0, 1.0)), P.transform_matrix(translate=(-0.8, 0.5, 0.0)))
    box_b = place(P.box((0.6, 1.4, 0.6)), P.transform_matrix(translate=(0.9, 0.7, 0.4), rotate_deg=(0, 35, 12)))
    mat = Material("phong", color=(0.8, 0.8, 0.8))
    objs = tuple(Object(n, vv, ff, mat) for n, (vv, ff) in zip(("floor", "a", "b"), (floor, box_a, box_b), strict=True))
    s = lambda p: tuple(np.asarray(p, float) * scale + c)  # noqa: E731
    return Scene(
        f"boxes-{scale:g}-{offset:g}",
        Camera(position=s((0.3, 2.2, 5.0)), look_at=s((0.0, 0.5, 0.0)), fov_deg=40.0),
        objs,
        lights=(Light("point", position=s((3.0, 1.6, 2.0)), color=(1.0, 1.0, 1.0)),),
        max_depth=0,
    )


def _oracle_pass1(scene: Scene, prep):
    """Float64 ObjectIDs and shadow bits of the pixel-centre rays (same float32 vertices as the device)."""
    v = prep.host.vertices.astype(np.float32).astype(np.float64)
    f = prep.host.faces
    obj_of_tri = np.repeat(np.arange(len(scene.objects)), [o.faces.shape[0] for o in scene.objects])
    right, up, fwd = scene.camera.basis()
    tan = np.tan(np.radians(scene.camera.fov_deg) / 2)
    ys, xs = np.mgrid[0:SIZE, 0:SIZE]
    sx = 2 * (xs + 0.5) / SIZE - 1
    sy = 1 - 2 * (ys + 0.5) / SIZE
    d = fwd + sx[..., None] * right * tan + sy[..., None] * up * tan
    d = (d / np.linalg.norm(d, axis=-1, keepdims=True)).reshape(-1, 3)
    o = np.tile(np.asarray(scene.camera.position, np.float32).astype(np.float64), (len(d), 1))
    t, tri, *_ = closest_hit_f64(v[f[:, 0]], v[f[:, 1]], v[f[:, 2]], o, d)
    hit = tri >= 0
    obj = np.where(hit, obj_of_tri[np.maximum(tri, 0)], -1)
    p = o + np.where(hit, t, 0)[:, None] * d
    nrm = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])[np.maximum(tri, 0)]
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.where((np.einsum("ij,ij->i", nrm, d) > 0)[:, None], -nrm, nrm)
    lpos = np.asarray(scene.lights[0].position, np.float32).astype(np.float64)
    to_l = lpos - p
    cos = np.einsum("ij,ij->i", nrm, to_l) / np.linalg.norm(to_l, axis=1)
    scale = np.linalg.norm(v.max(0) - v.min(0))
    t_s, tri_s, *_ = closest_hit_f64(v[f[:, 0]], v[f[:, 1]], v[f[:, 2]], p + 1e-9 * scale * nrm, to_l, t_max=1 - 1e-5)
    shadowed = hit & ((cos <= 0) | (tri_s >= 0))
    return obj.reshape(SIZE, SIZE), shadowed.reshape(SIZE, SIZE), np.abs(cos).reshape(SIZE, SIZE)


def _near_change(a):
    """Pixels whose value differs from one of their 8 neighbours' (the band along edges; no wrap-around)."""
    h, w = a.shape
    p = np.pad(a, 1, mode="edge")
    return np.any([p[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w] != a for dy in (-1, 0, 1) for dx in (-1, 0, 1)], axis=0)


@pytest.fixture(scope="module")
def unit_boxes():
    scene = _boxes_scene(1.0, 0.0)
    prep = prepare(scene, SIZE, SIZE)
    return scene, prep, _oracle_pass1(scene, prep)


def test_a_scene_too_large_for_the_float32_camera_path_stops_with_a_clear_error():
    # At 1e30 the camera path's float32 edge planes and 1/volume overflow: rather than dropping every triangle
    # and rendering background with a clear status, `prepare` stops and says why.
    from jaxss.scene import SceneError

    with pytest.raises(SceneError, match=r"triangles cannot be traced in float32 from this camera.*rescale"):
        prepare(dataclasses.replace(_boxes_scene(1e30, 0.0), lights=()), SIZE, SIZE)
    # with its light, the light's shadow records overflow first (a far light alone does not: its records are
    # products of the triangle's size and its distance, not of the distance cubed)
    with pytest.raises(SceneError, match=r"cannot be tested for the shadows of light 0 \(light_tiles\).*rescale"):
        prepare(_boxes_scene(1e30, 0.0), SIZE, SIZE)
    far = dataclasses.replace(_boxes_scene(1.0, 0.0), lights=(Light("point", position=(0.0, 1e20, 0.0)),))
    assert prepare(far, SIZE, SIZE).dev.light_tiles[0].n_lost == 0


@pytest.mark.parametrize(
    "scale,offset",
    [(1.0, 0.0), (1e-4, 0.0), (1e5, 0.0), (1.0, 1e5)],
    ids=["unit", "scaled 1e-4", "scaled 1e5", "moved 1e5"],
)
def test_extreme_scales_keep_objectids_and_have_no_shadow_acne(unit_boxes, scale, offset):
    # Band: pixels next to an ObjectID or shadow change in the float64 oracle's image (one pixel each way),
    # and surfaces within 1e-3 of edge-on to the light (the terminator). Outside it, the float32 image must
    # match the oracle and the unit scene exactly: no acne (shadowed where the oracle is lit), no leaks.
    scene = _boxes_scene(scale, offset)
    prep = prepare(scene, SIZE, SIZE)
    p1 = pass1(prep)
    obj = np.asarray(p1.obj)
    shadow = (np.asarray(p1.shadow_mask) & 1) > 0
    _, _, (obj_u, _, _) = unit_boxes
    obj64, shadow64, cos64 = _oracle_pass1(scene, prep)
    band = _near_change(obj64) | _near_change(obj_u)
    assert band.mean() < 0.25
    assert np.array_equal(obj[~band], obj64[~band]), f"{int((obj != obj64)[~band].sum())} ObjectIDs differ"
    assert np.array_equal(obj[~band], obj_u[~band]), "the ObjectID image changed with scale"
    sband = band | _near_change(shadow64) | (cos64 < 1e-3)
    acne = shadow & ~shadow64 & ~sband
    leak = ~shadow & shadow64 & ~sband
    assert shadow64[~sband].any() and (~shadow64 & (obj64 >= 0))[~sband].any()  # both states are tested
    assert not acne.any(), f"{int(acne.sum())} acne pixels at {scale=}, {offset=}"
    assert not leak.any(), f"{int(leak.sum())} light-leak pixels at {scale=}, {offset=}"
    assert np.all(np.isfinite(np.asarray(p1.linear))) and np.all(np.asarray(p1.linear) >= 0)


# ---------------------------------------------------------------------------------------------------------
# coplanar overlapping triangles: the tie rule, and a deterministic image
# ---------------------------------------------------------------------------------------------------------


def test_coplanar_overlapping_objects_follow_the_tie_rule_and_render_deterministically():
    # Object 0: a quad [-1, 1]^2; object 1: the very same triangles (exact ties); object 2: a larger coplanar
    # quad [-2, 2]^2 with other triangles (equal 1/t up to rounding). The tie rule (jaxss.trace.camera_closest_hit): the
    # lowest index among hits whose float32 1/t share the nearest one's 2**-19 bucket; a near tie across a
    # bucket edge goes to the nearer. So the copy never shows, 0 shows inside [-1, 1]^2 except where 2's
    # 1/t rounds into a higher bucket, 2 shows around it, and two renders are identical bit for bit.
    def quad(h):
        v, f, _, _ = P.plane((2 * h, 2 * h))
        return P.apply_transform(P.transform_matrix(rotate_deg=(90, 0, 0)), v)[0], f

    v0, f0 = quad(1.0)
    v2, f2 = quad(2.0)
    objs = (
        Object("a", v0, f0, Material("unlit", color=(1.0, 0.0, 0.0))),
        Object("a_copy", v0.copy(), f0, Material("unlit", color=(0.0, 0.0, 1.0))),
        Object("big", v2, f2, Material("unlit", color=(0.0, 1.0, 0.0))),
    )
    scene = Scene("coplanar", Camera(position=(0.1, 0.2, 6.0), look_at=(0.0, 0.0, 0.0), fov_deg=50.0), objs)
    prep = prepare(scene, 40, 40)
    a, b = pass1(prep), pass1(prep)
    assert np.array_equal(np.asarray(a.obj), np.asarray(b.obj))
    assert np.array_equal(np.asarray(a.linear), np.asarray(b.linear))
    obj = np.asarray(a.obj)
    from jaxss.trace import project_points

    ys, xs = np.mgrid[0:40, 0:40] + 0.5

    def box_of(h):  # the projected square [-h, h]^2, as pixel bounds
        px, py, _ = project_points(scene.camera, 40, 40, np.array([[-h, -h, 0], [h, h, 0]], float))
        return (*sorted(px), *sorted(py))

    x_lo, x_hi, y_lo, y_hi = box_of(1.0)
    bx_lo, bx_hi, by_lo, by_hi = box_of(2.0)
    inside = (xs > x_lo + 1) & (xs < x_hi - 1) & (ys > y_lo + 1) & (ys < y_hi - 1)
    in_big = (xs > bx_lo + 1) & (xs < bx_hi - 1) & (ys > by_lo + 1) & (ys < by_hi - 1)
    outside = in_big & ((xs < x_lo - 1) | (xs > x_hi + 1) | (ys < y_lo - 1) | (ys > y_hi + 1))
    assert outside.sum() > 100 and np.all(obj[outside] == 2)
    assert not np.any(obj == 1)  # the exact copy never wins
    assert inside.sum() > 100 and np.all(np.isin(obj[inside], [0, 2])) and np.mean(obj[inside] == 0) > 0.95


# ---------------------------------------------------------------------------------------------------------
# glass: total internal reflection, depth exhaustion, nested and touching dielectrics
# ---------------------------------------------------------------------------------------------------------


def _glass_scene(depth: int) -> Scene:
    sv, sf, _, sn = P.sphere(1.0, 24, 12)
    iv, if_, _, in_ = P.sphere(0.45, 16, 8)
    bv, bf, _, _ = P.box((0.8, 0.8, 0.8))
    wall, wf, _, _ = P.plane((12.0, 12.0))
    wall = P.apply_transform(P.transform_matrix(translate=(0, 0, -3), rotate_deg=(90, 0, 0)), wall)[0]
    checker = Material("unlit", color=(1.0, 1.0, 1.0))
    objs = (
        Object("wall", wall, wf, checker),
        Object("outer", sv + [-0.9, 0, 0], sf, Material("glass", ior=1.5), normals=sn),
        Object("inner", iv + [-0.9, 0, 0], if_, Material("glass", ior=1.33), normals=in_),  # nested
        Object("box_a", bv + [1.0, -0.4, 0], bf, Material("glass", ior=1.5)),
        Object("box_b", bv + [1.0, 0.4, 0], bf, Material("glass", ior=1.9)),  # touches box_a along a face
    )
    return Scene(
        f"glass-{depth}",
        Camera(position=(0.0, 0.3, 5.0), look_at=(0.0, 0.0, 0.0), fov_deg=45.0),
        objs,
        lights=(),  # glass has no local term and the wall is unlit: a light would only add shadow queries to compile
        max_depth=depth,
    )


@pytest.mark.slow(seconds=20)  # a program per depth
def test_glass_stays_finite_and_non_negative_and_depth_limits_are_black():
    # Rays that exhaust the depth limit contribute black, so a deeper limit can only add light; every colour
    # is finite and non-negative, through nested spheres, touching boxes and total internal reflection.
    from jaxss.sampling import render_grid

    imgs, rays = {}, {}
    for depth in (0, 1, 2):
        r = render_grid(prepare(_glass_scene(depth), 24, 24), 1, repeats=0)
        lin = np.asarray(r.linear)
        assert np.all(np.isfinite(lin)) and np.all(lin >= 0), depth
        # energy: the only light is the unlit white wall (radiance 1) and Fresnel splits conserve throughput,
        # so no pixel may exceed 1 at any depth (the shader does not clamp: this checks its sums)
        assert lin.max() <= 1.0 + 1e-6, depth
        assert r.extra["dropped_branches"] == 0  # up to depth 2, four streams hold every branch
        imgs[depth], rays[depth] = lin, r.rays
    assert rays[0]["refraction"] == 0 and rays[0]["reflection"] == 0
    assert rays[2]["refraction"] > rays[1]["refraction"] > 0
    from jaxss.sampling import centre_object_ids

    glass = np.isin(centre_object_ids(prepare(_glass_scene(2), 24, 24)), [1, 2, 3, 4])
    assert glass.mean() > 0.2
    assert imgs[1][glass].mean() < imgs[2][glass].mean()
    assert np.all(imgs[2] >= imgs[1] - 1e-6) and np.all(imgs[1] >= imgs[0] - 1e-6)  # pixel by pixel
    # Fresnel weights sum to at most one along every path and glass itself emits nothing, so no pixel outgrows
    # the brightest surface, the unlit white wall (1.0)
    assert imgs[2].max() <= 1.0 + 1e-5


def test_branches_beyond_the_stream_limit_are_counted_not_dropped_silently():
    from jaxss.sampling import render_grid

    # Depth 2 at the size of the test above (its four-stream program is shared): level 1 needs four streams.
    prep = prepare(_glass_scene(2), 24, 24)
    two = render_grid(prep, 1, repeats=0, config=ShadeConfig(max_streams=2))
    four = render_grid(prep, 1, repeats=0)
    assert two.extra["dropped_branches"] > 0 and four.extra["dropped_branches"] == 0
    # ... and named: a sample that lost a branch carries the stream_limit bit, and one with enough streams not
    assert "stream_limit" in two.status_names and "stream_limit" not in four.status_names
    assert exact_config(prep.effects).max_streams == 4  # 2**2: the whole tree of depth 2
    # and weighed: the dropped branches' throughput is in the record (zero when nothing was dropped)
    assert two.extra["dropped_weight_per_ray"] > 0 and four.extra["dropped_weight_per_ray"] == 0
    # what two streams left out, four streams traced: one secondary ray per dropped branch
    traced = lambda r: r.rays["reflection"] + r.rays["refraction"]  # noqa: E731
    assert traced(four) - traced(two) >= two.extra["dropped_branches"]
    assert np.all(four.linear >= two.linear - 1e-6)  # a dropped branch only takes light away


def test_glass_truncated_by_its_streams_stays_within_its_dropped_weight_of_the_untruncated_tree():
    # Depth 2 through nested and touching glass, at the size of the two tests above (their programs): two streams
    # drop the lighter branches at level 1, four (2**2) hold the whole tree. Here every ray's radiance is at most
    # 1 (the only light a glass path gathers is the unlit white wall's; glass has no local term), so the light a
    # dropped branch of throughput w carries is at most w: per pixel the truncated image is never brighter, and
    # over the image the light lost is at most the recorded dropped weight (summed over pixels, mean over RGB).
    from jaxss.sampling import render_grid

    prep = prepare(_glass_scene(2), 24, 24)
    cut = render_grid(prep, 1, repeats=0, config=ShadeConfig(max_streams=2))
    full = render_grid(prep, 1, repeats=0, config=ShadeConfig(max_streams=4))
    assert cut.extra["dropped_branches"] > 0 and full.extra["dropped_branches"] == 0
    assert float(full.linear.max()) <= 1.0 + 1e-6  # the premise of the bound
    lost = full.linear - cut.linear
    assert lost.min() >= -1e-6
    w = cut.extra["dropped_weight_per_ray"] * cut.rays["primary"]
    assert 0.0 < float(lost.mean(-1).sum()) <= w + 1e-4


def test_total_internal_reflection_inside_glass_is_finite_and_reflects():
    # From inside a glass slab, rays beyond the critical angle (41.8 degrees at ior 1.5) are reflected whole.
    from jaxss.render._shading import _fresnel_refract

    theta = np.radians(np.array([0.0, 30.0, 41.0, 41.9, 60.0, 89.9999]))
    d = jnp.asarray(np.stack([np.sin(theta), np.zeros_like(theta), -np.cos(theta)], 1), jnp.float32)
    n = jnp.tile(jnp.float32([0, 0, 1]), (len(theta), 1))
    fres, t_dir = _fresnel_refract(d, n, jnp.full((len(theta),), 1.5, jnp.float32))[:2]
    fres, t_dir = np.asarray(fres), np.asarray(t_dir)
    assert np.all(np.isfinite(fres)) and np.all(np.isfinite(t_dir))
    assert np.all((fres >= 0) & (fres <= 1))
    assert np.all(fres[theta > np.arcsin(1 / 1.5)] == 1.0) and np.all(fres[theta < np.radians(41.0) + 1e-9] < 1)


# ---------------------------------------------------------------------------------------------------------
# the colour test on black, near-black and saturated colours
# ---------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("measure", ["max_channel", "luminance", "delta_e2000"])
def test_colour_test_on_black_near_black_and_saturated(measure):
    from jaxss.render import display
    from jaxss.sampling.sas import COLOR_MEASURES, Pass1, enabled_mask, flag_quadrants

    # four 4x4 blocks: black | near-black (1e-7) / saturated 50 | saturated 5 (same display: white)
    lin = np.zeros((8, 8, 3), np.float32)
    lin[:4, 4:] = 1e-7
    lin[4:, :4] = 50.0
    lin[4:, 4:] = 5.0
    lin = jnp.asarray(lin)
    z = jnp.zeros((8, 8), jnp.int32)
    p1 = Pass1(
        lin,
        display(lin),
        z,
        z,
        z - 1,
        z - 1,
        jnp.zeros((8, 8), bool),
        jnp.zeros((8, 8, 3)),
        jnp.zeros((8, 8, 2)),
        z - 1,
        z - 1,
        jnp.zeros(4),
    )
    tau = COLOR_MEASURES[measure].default_tau
    flags, tests = flag_quadrants(
        p1, jnp.float32(tau), jnp.float32(0.5), jnp.asarray(enabled_mask("color")), measure=measure
    )
    f = np.asarray(flags).any(-1)
    # Black against near-black, and two colours that both display as white, are equal; dark against white
    # differs. A pixel is flagged iff one of its 8 neighbours lies on the other side: rows 3 and 4 exactly.
    white = np.zeros((8, 8), bool)
    white[4:] = True
    assert np.array_equal(f, _near_change(white)), f"{measure}: flags\n{f.astype(int)}"
    assert np.all(np.isfinite(np.asarray(COLOR_MEASURES[measure].fn(p1.display, p1.display[::-1]))))
