"""The feature tests of SAS against an independent float64 NumPy oracle, on scenes with mirrors, glass, a texture
and a crease: the pass-1 feature record (shadow mask, reflected and refracted ObjectIDs, textured, normal) and
the quadrant flags of each feature test, and the normal-angle threshold at its edge."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest
from oracle import closest_hit_f64

from jaxss.render import prepare
from jaxss.sampling.sas import TESTS, enabled_mask, flag_quadrants, pass1
from jaxss.scene import Camera, Material, Object, Scene, get_scene

W, H = 40, 30
SIGNS = ((-1, -1), (1, -1), (-1, 1), (1, 1))  # quadrant q = 2 * (sy > 0) + (sx > 0)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def camera_rays(cam: Camera, w: int, h: int):
    """Pixel-centre rays of the pinhole camera (vertical field of view, y down), in float64."""
    pos, at, up = (np.asarray(x, np.float64) for x in (cam.position, cam.look_at, cam.up))
    fwd = _unit(at - pos)
    right = _unit(np.cross(fwd, up))
    upv = np.cross(right, fwd)
    th = np.tan(np.radians(cam.fov_deg) / 2)
    xs, ys = np.meshgrid((np.arange(w) + 0.5) / w, (np.arange(h) + 0.5) / h)
    d = fwd + ((2 * xs - 1) * th * w / h)[..., None] * right + ((1 - 2 * ys) * th)[..., None] * upv
    return np.broadcast_to(pos, (h * w, 3)), _unit(d.reshape(-1, 3))


class Tris:
    """The scene's triangles in float64 with their object, vertex normals and material per object."""

    def __init__(self, scene: Scene):
        v0, v1, v2, obj, vn = [], [], [], [], []
        for k, o in enumerate(scene.objects):
            f = np.asarray(o.faces)
            v = np.asarray(o.vertices, np.float64)
            v0.append(v[f[:, 0]])
            v1.append(v[f[:, 1]])
            v2.append(v[f[:, 2]])
            obj.append(np.full(len(f), k))
            n = np.asarray(o.normals, np.float64)[f] if o.normals is not None else np.zeros((len(f), 3, 3))
            vn.append(n)
        self.v0, self.v1, self.v2 = (np.concatenate(a) for a in (v0, v1, v2))
        self.obj, self.vn = np.concatenate(obj), np.concatenate(vn)
        self.scene = scene

    def hit(self, o, d, t_max=np.inf):
        return closest_hit_f64(self.v0, self.v1, self.v2, o, d, t_max)


def oracle_record(scene: Scene, w: int, h: int, eps: float = 1e-4):
    """The pass-1 feature record of every pixel centre in float64, and which pixels are safe to compare.

    A pixel is safe when every ray it casts (camera, shadow, reflection, refraction) crosses its triangle at
    least 1e-3 (barycentric) inside its edges or misses everything, and no light grazes its surface.
    """
    tr = Tris(scene)
    mats = [o.material for o in scene.objects]
    o, d = camera_rays(scene.camera, w, h)
    t, tri, b1, b2, margin = tr.hit(o, d)
    found = tri >= 0
    ti = np.maximum(tri, 0)
    safe = ~found | (margin > 1e-3)
    p = o + np.where(found, t, 0.0)[:, None] * d
    ng = _unit(np.cross(tr.v1[ti] - tr.v0[ti], tr.v2[ti] - tr.v0[ti]))
    sgn = np.where(np.einsum("ij,ij->i", ng, d) < 0, 1.0, -1.0)[:, None]
    b0 = 1 - b1 - b2
    ns = tr.vn[ti, 0] * b0[:, None] + tr.vn[ti, 1] * b1[:, None] + tr.vn[ti, 2] * b2[:, None]
    has_n = np.linalg.norm(ns, axis=1) > 0
    ns = np.where(has_n[:, None], ns / np.where(has_n, np.linalg.norm(ns, axis=1), 1)[:, None], ng) * sgn
    entering = sgn[:, 0] > 0
    ng = ng * sgn
    obj = np.where(found, tr.obj[ti], -1)
    kind = np.array([mats[k].kind if k >= 0 else "" for k in obj])
    textured = found & np.array([k >= 0 and mats[k].texture is not None for k in obj])
    lit = found & np.isin(kind, ["phong", "mirror", "glass"])
    mask = np.zeros(len(o), np.int64)
    for i, light in enumerate(scene.lights):
        if light.position is not None:
            to_l = np.asarray(light.position, np.float64) - p
            dist = np.linalg.norm(to_l, axis=1)
        else:
            to_l = -np.broadcast_to(np.asarray(light.direction, np.float64), p.shape)
            dist = np.full(len(p), np.inf)
        ld = _unit(to_l)
        cos_l, cos_g = np.einsum("ij,ij->i", ns, ld), np.einsum("ij,ij->i", ng, ld)
        facing = lit & (cos_l > 0) & (cos_g > 0)
        safe &= ~found | ((np.abs(cos_l) > 1e-3) & (np.abs(cos_g) > 1e-3))
        blocked = np.zeros(len(p), bool)
        if light.shadows:
            ts, tsi, _, _, ms = tr.hit(p + eps * ng, ld, dist * (1 - 1e-4))
            blocked = tsi >= 0
            safe &= ~facing | ~blocked | (ms > 1e-3)
        mask |= np.where(found & ~(facing & ~blocked), 1 << i, 0)
    # reflection: mirror, glass, and phong with a mirror coat; about the shading normal, or the geometric one
    # where the shading normal would send it under the surface
    dn = np.einsum("ij,ij->i", d, ns)
    r = d - 2 * dn[:, None] * ns
    under = np.einsum("ij,ij->i", r, ng) <= 0
    r = np.where(under[:, None], d - 2 * np.einsum("ij,ij->i", d, ng)[:, None] * ng, r)
    refl = found & np.array(
        [k >= 0 and (mats[k].kind == "glass" or (mats[k].kind in ("mirror", "phong") and mats[k].reflectance > 0))
         for k in obj]
    )  # fmt: skip
    _, rt, _, _, rm = tr.hit(p + eps * ng, _unit(r))
    reflect_obj = np.where(refl & (rt >= 0), tr.obj[np.maximum(rt, 0)], -1)
    safe &= ~refl | (rt < 0) | (rm > 1e-3)
    # refraction: Snell at the shading normal, into the surface; total internal reflection refracts nothing
    ior = np.array([mats[k].ior if k >= 0 else 1.0 for k in obj])
    eta = np.where(entering, 1 / ior, ior)
    cos_i = np.clip(-dn, 0, 1)
    sin2 = eta**2 * (1 - cos_i**2)
    tir = sin2 >= 1
    tdir = eta[:, None] * d + (eta * cos_i - np.sqrt(np.where(tir, 0, 1 - sin2)))[:, None] * ns
    glass = found & (kind == "glass") & ~tir & (np.einsum("ij,ij->i", tdir, ng) < 0)
    safe &= ~(found & (kind == "glass")) | (np.abs(sin2 - 1) > 1e-3)
    _, ft, _, _, fm = tr.hit(p - eps * ng, _unit(np.where(glass[:, None], tdir, d)))
    refract_obj = np.where(glass & (ft >= 0), tr.obj[np.maximum(ft, 0)], -1)
    safe &= ~glass | (ft < 0) | (fm > 1e-3)
    rec = dict(obj=obj, shadow_mask=mask, reflect_obj=reflect_obj, refract_obj=refract_obj, textured=textured)
    rec = {k: v.reshape(h, w) for k, v in rec.items()}
    rec["normal"] = np.where(found[:, None], ns, 0.0).reshape(h, w, 3)
    return rec, safe.reshape(h, w)


def expected_flags(a, differs):
    """Quadrant (sx, sy) of (x, y) fails when a neighbour inside the image differs by `differs(a[y, x], a[n])`."""
    h, w = a.shape[:2]
    out = np.zeros((h, w, 4), bool)
    for y in range(h):
        for x in range(w):
            for q, (sx, sy) in enumerate(SIGNS):
                for nx, ny in ((x + sx, y), (x, y + sy), (x + sx, y + sy)):
                    if 0 <= nx < w and 0 <= ny < h and differs(a[y, x], a[ny, nx]):
                        out[y, x, q] = True
    return out


def quad_safe(safe):
    """Quadrants whose pixel and three neighbours (those inside the image) are all safe."""
    h, w = safe.shape
    out = np.zeros((h, w, 4), bool)
    for y in range(h):
        for x in range(w):
            for q, (sx, sy) in enumerate(SIGNS):
                ok = safe[y, x]
                for nx, ny in ((x + sx, y), (x, y + sy), (x + sx, y + sy)):
                    ok &= not (0 <= nx < w and 0 <= ny < h) or safe[ny, nx]
                out[y, x, q] = ok
    return out


@pytest.fixture(scope="module")
def whitted():
    # mirror and glass spheres over a textured checker floor, one point light; cut to one bounce, as the record
    # is of the primary hits and their first reflected and refracted rays (the depth-5 program of the whole
    # tree compiles three times as long)
    scene = dataclasses.replace(get_scene("whitted"), max_depth=1)
    assert len({o.material.kind for o in scene.objects} & {"mirror", "glass"}) == 2
    prep = prepare(scene, W, H)
    return pass1(prep), *oracle_record(scene, W, H)


def test_the_feature_record_of_pass_1_equals_the_float64_oracle(whitted):
    p1, rec, safe = whitted
    assert safe.mean() > 0.9
    for key in ("obj", "shadow_mask", "reflect_obj", "refract_obj", "textured"):
        ours = np.asarray(getattr(p1, key))
        bad = safe & (ours != rec[key])
        assert not bad.any(), f"{key}: {int(bad.sum())} safe pixels differ, e.g. at {np.argwhere(bad)[:3].tolist()}"
    # the scene exercises every feature: mirrored and refracted objects, a texture, shadowed and lit pixels
    assert (rec["reflect_obj"][safe] >= 0).sum() > 20 and (rec["refract_obj"][safe] >= 0).sum() > 20
    assert rec["textured"][safe].sum() > 100 and len(np.unique(rec["shadow_mask"][safe & rec["textured"]])) == 2
    n = np.asarray(p1.normal)
    np.testing.assert_allclose(n[safe], rec["normal"][safe], atol=1e-4)


@pytest.mark.parametrize("test", ["shadow", "reflection", "refraction", "texture"])
def test_each_feature_test_flags_what_the_numpy_rule_finds_on_the_oracle_record(whitted, test):
    p1, rec, safe = whitted
    key = {"shadow": "shadow_mask", "reflection": "reflect_obj", "refraction": "refract_obj", "texture": "textured"}
    _, tests = flag_quadrants(p1, jnp.float32(1.0), jnp.float32(-1.0), jnp.asarray(enabled_mask("both", (test,))))
    ours = np.asarray(tests[TESTS.index(test)])
    want = expected_flags(rec[key[test]], lambda a, b: a != b)
    ok = quad_safe(safe)
    np.testing.assert_array_equal(ours[ok], want[ok])
    assert want[ok].sum() > 10  # the test has boundaries to find here


def _crease(angle_deg: float) -> Scene:
    """One object of two flat quads meeting at a ridge: their face normals differ by `angle_deg`."""
    a = np.radians(angle_deg / 2)
    s, c = np.sin(a), np.cos(a)
    # two quads sloping away from the ridge line (the z axis), normals (-s, c, 0) and (s, c, 0)
    v = np.array(
        [[0, 0, -2], [0, 0, 2], [-2 * c, -2 * s, 2], [-2 * c, -2 * s, -2], [2 * c, -2 * s, 2], [2 * c, -2 * s, -2]],
        np.float64,
    )
    f = np.array([[0, 3, 2], [0, 2, 1], [0, 1, 4], [0, 4, 5]])
    roof = Object("roof", v, f, Material("unlit", color=(0.5, 0.5, 0.5)))
    cam = Camera(position=(0.3, 3.0, 0.4), look_at=(0.0, -0.3, 0.0), up=(0, 0, -1), fov_deg=50)
    return Scene("crease", cam, (roof,), (), background=(0.5, 0.5, 0.5))


def test_the_normal_angle_test_flags_a_crease_just_below_its_angle_and_not_just_above():
    angle = 40.0
    scene = _crease(angle)
    p1 = pass1(prepare(scene, W, H))
    o, d = camera_rays(scene.camera, W, H)
    t, tri, *_ = Tris(scene).hit(o, d)
    face = np.where(tri >= 0, tri // 2, -1).reshape(H, W)  # which quad each pixel centre sees
    assert {0, 1} <= set(np.unique(face)) and (face >= 0).mean() > 0.5  # both faces in view
    enabled = jnp.asarray(enabled_mask("both", ("normal",)))
    for threshold, flagged in ((angle - 0.5, True), (angle + 0.5, False)):
        flags, _ = flag_quadrants(p1, jnp.float32(1.0), jnp.float32(np.cos(np.radians(threshold))), enabled)
        # flagged where a neighbour sees the other face (against background the normal test has no say)
        crossing = expected_flags(face, lambda a, b: a >= 0 and b >= 0 and a != b)
        want = crossing if flagged else np.zeros((H, W, 4), bool)
        assert crossing.sum() > 10
        np.testing.assert_array_equal(np.asarray(flags), want, err_msg=f"threshold {threshold} deg")
