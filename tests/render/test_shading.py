"""Shading hand cases (Lambert, mirror, Snell, total internal reflection) and effects derived from the scene."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxss import scene as primitives
from jaxss.render import compile_scene, derive_effects, reflect, shade
from jaxss.render._shading import _fresnel_refract
from jaxss.scene import Camera, Light, Material, Object, Scene
from jaxss.trace import LOOPS_PER_QUERY, closest_hit


def plane_scene(material, lights, background=(0.0, 0.0, 0.0), extra=(), max_depth=2, ambient=(0, 0, 0)):
    v, f, uv, n = primitives.plane((10.0, 10.0))
    objs = [Object("floor", v, f, material, uvs=uv, normals=n), *extra]
    cam = Camera(position=(0, 3, 3), look_at=(0, 0, 0))
    return Scene("t", cam, tuple(objs), tuple(lights), ambient=ambient, background=background, max_depth=max_depth)


def shade_rays(scene, o, d):
    dev, eff, _ = compile_scene(scene)
    o = jnp.asarray(o, jnp.float32)
    d = jnp.asarray(d, jnp.float32)
    d = d / jnp.linalg.norm(d, axis=1, keepdims=True)
    h = closest_hit(dev.geom, o, d)
    return shade(dev, eff, o, d, h), eff


@pytest.mark.parametrize("theta_deg", [0.0, 30.0, 60.0, 80.0])
def test_lambert_cosine_law(theta_deg):
    th = np.radians(theta_deg)
    light = Light("directional", color=(1.0, 1.0, 1.0), direction=(np.sin(th), -np.cos(th), 0.0), shadows=False)
    sc = plane_scene(Material("phong", color=(0.5, 0.5, 0.5)), [light])
    res, _ = shade_rays(sc, [[0.3, 2.0, 0.1]], [[0.0, -1.0, 0.0]])
    expect = 0.5 * np.cos(th)
    np.testing.assert_allclose(np.asarray(res.rgb)[0], expect, rtol=1e-5, atol=1e-6)


def test_point_light_falls_off_with_squared_distance():
    sc1 = plane_scene(Material("phong", color=(1, 1, 1)), [Light("point", position=(0, 2, 0), shadows=False)])
    sc2 = plane_scene(Material("phong", color=(1, 1, 1)), [Light("point", position=(0, 4, 0), shadows=False)])
    r1, _ = shade_rays(sc1, [[0, 1, 0]], [[0, -1, 0]])
    r2, _ = shade_rays(sc2, [[0, 1, 0]], [[0, -1, 0]])
    np.testing.assert_allclose(np.asarray(r1.rgb) / np.asarray(r2.rgb), 4.0, rtol=1e-4)


def test_mirror_reflects_at_the_mirror_angle():
    # A mirror floor; a red box hangs where the reflection of a 45-degree ray must go.
    bv, bf, _, _ = primitives.box((0.5, 0.5, 0.5))
    bv = bv + np.array([2.0, 2.0, 0.0])
    red = Object("red", bv, bf, Material("unlit", color=(1.0, 0.0, 0.0)))
    sc = plane_scene(Material("mirror", color=(1, 1, 1), reflectance=1.0), [], extra=[red], background=(0, 0, 1))
    # From (-2, 2, 0) down at 45 degrees: hits the floor at the origin, reflects towards (2, 2, 0).
    res, eff = shade_rays(sc, [[-2.0, 2.0, 0.0], [-2.0, 2.0, 1.5]], [[1.0, -1.0, 0.0], [1.0, -1.0, 0.0]])
    assert eff.reflection and eff.depth == 2
    rgb = np.asarray(res.rgb)
    np.testing.assert_allclose(rgb[0], [1.0, 0.0, 0.0], atol=1e-6)  # sees the red box
    np.testing.assert_allclose(rgb[1], [0.0, 0.0, 1.0], atol=1e-6)  # beside it: the background
    assert int(res.features.reflect_obj[0]) == 1 and int(res.features.reflect_obj[1]) == -1
    d = jnp.asarray([[1.0, -1.0, 0.0]]) / np.sqrt(2)
    np.testing.assert_allclose(
        np.asarray(reflect(d, jnp.asarray([[0.0, 1.0, 0.0]]))), [[1 / np.sqrt(2), 1 / np.sqrt(2), 0]], atol=1e-7
    )


def fresnel_exact(cos_i, n1, n2):
    """Unpolarised dielectric Fresnel reflectance in float64: rs and rp from Snell's law, R = (rs^2 + rp^2) / 2,
    and R = 1 beyond the critical angle. Returns (R, total internal reflection, cos of the refraction angle)."""
    sin_t = n1 / n2 * np.sqrt(np.maximum(0.0, 1.0 - cos_i**2))
    tir = sin_t >= 1.0
    cos_t = np.sqrt(np.maximum(0.0, 1.0 - sin_t**2))
    rs = (n1 * cos_i - n2 * cos_t) / (n1 * cos_i + n2 * cos_t)
    rp = (n2 * cos_i - n1 * cos_t) / (n2 * cos_i + n1 * cos_t)
    return np.where(tir, 1.0, 0.5 * (rs**2 + rp**2)), tir, cos_t


@pytest.mark.parametrize("ior", [1.33, 1.5, 2.4])
@pytest.mark.parametrize("entering", [True, False], ids=["entering", "leaving"])
def test_fresnel_and_snell_against_the_exact_formula(ior, entering):
    # incidence angles from normal to grazing, each about its own random normal and plane of incidence
    theta = np.radians(np.concatenate([np.arange(0.0, 90.0, 0.25), [89.9, 89.99]]))
    rng = np.random.default_rng(int(ior * 100) + entering)
    n = rng.normal(size=(len(theta), 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    a = rng.normal(size=n.shape)
    tangent = a - np.sum(a * n, axis=1, keepdims=True) * n
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    d32 = (np.sin(theta)[:, None] * tangent - np.cos(theta)[:, None] * n).astype(np.float32)
    n32 = n.astype(np.float32)
    n1, n2 = (1.0, ior) if entering else (ior, 1.0)
    eta = jnp.full(len(theta), n1 / n2, jnp.float32)
    f, t, tir = (np.asarray(v) for v in _fresnel_refract(jnp.asarray(d32), jnp.asarray(n32), eta))
    # the reference sees the float32 directions the function saw, unit length in float64
    d64 = d32 / np.linalg.norm(d32.astype(np.float64), axis=1, keepdims=True)
    n64 = n32 / np.linalg.norm(n32.astype(np.float64), axis=1, keepdims=True)
    cos_i = -np.sum(d64 * n64, axis=1)
    ref, ref_tir, cos_t = fresnel_exact(cos_i, n1, n2)
    np.testing.assert_array_equal(tir, ref_tir)
    assert ref_tir.any() != entering  # leaving glass passes the critical angle, entering never does
    # float32 carries about 1e-7 in sin^2 of the refraction angle; near the critical angle its cosine, and so R,
    # magnify that by 1 / cos_t
    tol = 3e-7 + 1e-6 / np.maximum(cos_t, 1e-3)
    err = np.abs(f.astype(np.float64) - ref)
    assert np.all(err <= tol), f"worst at {np.degrees(theta[np.argmax(err / tol)]):.2f} deg: {err.max():.3g}"
    np.testing.assert_allclose(f[0], ((n1 - n2) / (n1 + n2)) ** 2, rtol=1e-5)  # normal incidence
    assert np.all(f[ref_tir] == 1.0) and np.all(t[ref_tir] == 0.0) and np.all(f[~ref_tir] < 1.0)
    t = t[~ref_tir].astype(np.float64)
    dn, nn = d64[~ref_tir], n64[~ref_tir]
    np.testing.assert_allclose(np.linalg.norm(t, axis=1), 1.0, atol=1e-6)  # unit
    sin_i, sin_t = np.linalg.norm(np.cross(dn, nn), axis=1), np.linalg.norm(np.cross(t, nn), axis=1)
    np.testing.assert_allclose(n1 * sin_i, n2 * sin_t, atol=1e-6)  # Snell: n1 sin(theta_i) = n2 sin(theta_t)
    np.testing.assert_allclose(np.sum(t * np.cross(dn, nn), axis=1), 0.0, atol=1e-6)  # in the plane of incidence
    assert np.all(np.sum(t * nn, axis=1) < 0)  # through the surface, not back
    assert np.all(np.sum(np.cross(dn, nn) * np.cross(t, nn), axis=1) >= 0)  # on the far side of the normal


def test_total_internal_reflection_beyond_the_critical_angle():
    ior = 1.5
    crit = np.degrees(np.arcsin(1 / ior))
    for theta_deg, expect_tir in [(crit - 1.0, False), (crit + 1.0, True), (89.9, True)]:
        th = np.radians(theta_deg)
        d = jnp.asarray([[np.sin(th), -np.cos(th), 0.0]], jnp.float32)
        n = jnp.asarray([[0.0, 1.0, 0.0]], jnp.float32)
        f, t, tir = _fresnel_refract(d, n, jnp.asarray([ior], jnp.float32))  # leaving glass into air
        assert bool(tir[0]) == expect_tir
        if expect_tir:
            assert float(f[0]) == 1.0 and np.all(np.asarray(t) == 0)
        assert np.all(np.isfinite(np.asarray(t))) and np.isfinite(float(f[0]))


def _count_loops(scene):
    from jaxss.render import ShadeConfig, prepare, trace_blocks
    from jaxss.trace import image_blocks

    prep = prepare(scene, 16, 16)
    xy, bt, pix = image_blocks(16, 16, np.array([[0.5, 0.5]]))
    fn = functools.partial(trace_blocks, effects=prep.effects, config=ShadeConfig(), n_pixels=256)
    jaxpr = jax.make_jaxpr(fn)(prep.dev, prep.tiles, prep.frame, jnp.asarray(xy), jnp.asarray(bt), jnp.asarray(pix))
    return count_while_loops(jaxpr.jaxpr), prep.effects


def count_while_loops(jaxpr) -> int:
    """While loops executed by a traced program, counted per call site (nested jitted calls included)."""
    n = 0
    for eqn in jaxpr.eqns:
        if eqn.primitive.name == "while":
            n += 1
        for v in eqn.params.values():
            for sub in v if isinstance(v, (tuple, list)) else (v,):
                inner = getattr(sub, "jaxpr", None)
                if inner is not None and hasattr(inner, "eqns"):
                    n += count_while_loops(inner)
                elif hasattr(sub, "eqns"):
                    n += count_while_loops(sub)
    return n


def test_program_has_no_secondary_or_shadow_traversal_unless_the_scene_calls_for_it():
    """Counted from the traced program itself: the camera rays' tile query is one loop (its pair loop), every BVH
    query LOOPS_PER_QUERY while loops, every shadow query through a point light's cells one (its pair loop), and
    every ray-tree level after the first one (its loop over chunks of live slots)."""
    diffuse = Material("phong", color=(0.5, 0.5, 0.5))
    shadowless = plane_scene(diffuse, [Light("point", position=(0, 3, 0), shadows=False)])
    shadowed = plane_scene(diffuse, [Light("point", position=(0, 3, 0), shadows=True)])
    mirror = plane_scene(
        Material("mirror", reflectance=0.9), [Light("point", position=(0, 3, 0), shadows=True)], max_depth=3
    )
    glass_v, glass_f, _, _ = primitives.sphere(0.5, 12, 6)
    glass = plane_scene(
        diffuse,
        [Light("point", position=(0, 3, 0), shadows=False)],
        max_depth=2,
        extra=[Object("g", glass_v + [0, 1, 0], glass_f, Material("glass"))],
    )
    n0, e0 = _count_loops(shadowless)
    n1, e1 = _count_loops(shadowed)
    n2, e2 = _count_loops(mirror)
    n3, e3 = _count_loops(glass)
    bvh = LOOPS_PER_QUERY
    cam = 1  # camera rays use the tile path: its pair loop, no BVH
    assert (e0.depth, e0.any_shadows) == (0, False) and n0 == cam
    assert (e1.depth, e1.shadow_paths) == (0, ("light_tiles",)) and n1 == cam + 1  # one shadow query, no BVH
    # mirror, depth 3: level 0 and the last level unrolled, levels 1 and 2 one loop body (the same number of
    # streams): shadow rays at 3 call sites, secondary traversals at 2, chunk loops at 2 (the loop body, the last)
    assert (e2.depth, e2.reflection, e2.refraction) == (3, True, False) and n2 == cam + 3 + 2 * bvh + 2
    # no shadows: the 2 secondary levels; glass grows the streams, so level 1 is unrolled too: 2 chunk loops
    assert (e3.depth, e3.refraction) == (2, True) and n3 == cam + 2 * bvh + 2


def test_effects_follow_the_materials_and_lights():
    diffuse = Material("phong")
    e = derive_effects(plane_scene(diffuse, []))
    assert e == derive_effects(plane_scene(Material("phong", color=(0.1, 0.2, 0.3)), []))  # data, not effects
    assert not e.lit and not e.any_shadows and e.depth == 0
    e = derive_effects(plane_scene(Material("unlit"), [Light("point", position=(0, 1, 0))]))
    assert not e.lit and e.shadows == (False,)  # unlit surfaces need no shadow rays
    e = derive_effects(plane_scene(Material("phong", reflectance=0.2), [], max_depth=3))
    assert e.reflection and not e.refraction and e.depth == 3


def test_shading_is_jit_stable_across_scenes_with_the_same_effects():
    """A different scene with the same effects and sizes reuses the compiled shading program."""
    from jaxss.render import ShadeConfig, prepare, shade_blocks, trace_blocks
    from jaxss.trace import image_blocks

    l1 = [Light("point", position=(0, 3, 0), shadows=True)]
    l2 = [Light("point", position=(1, 2, 1), color=(0.5, 0.5, 0.5), shadows=True)]
    s1 = plane_scene(Material("phong", color=(0.5, 0.5, 0.5)), l1)
    s2 = plane_scene(Material("phong", color=(0.9, 0.1, 0.1)), l2)
    xy, bt, pix = image_blocks(16, 16, np.array([[0.5, 0.5]]))
    args = (jnp.asarray(xy), jnp.asarray(bt), jnp.asarray(pix))
    kw = dict(config=ShadeConfig(), n_pixels=256)
    p1, p2 = prepare(s1, 16, 16), prepare(s2, 16, 16)
    out1 = trace_blocks(p1.dev, p1.tiles, p1.frame, *args, effects=p1.effects, **kw)
    size = shade_blocks._cache_size()
    out2 = trace_blocks(p2.dev, p2.tiles, p2.frame, *args, effects=p2.effects, **kw)
    assert shade_blocks._cache_size() == size
    assert not np.allclose(np.asarray(out1[0]), np.asarray(out2[0]))
    jax.block_until_ready(out2)


def test_kinds_are_one_table_from_scene_files_to_device_codes():
    from jaxss.scene import LIGHT_KINDS, MATERIAL_KINDS, TEXTURE_KINDS, LightKind, MaterialKind, TextureKind, get_scene

    assert MATERIAL_KINDS == ("unlit", "phong", "mirror", "glass")
    assert TEXTURE_KINDS == ("checker", "image") and LIGHT_KINDS == ("point", "directional")
    assert MaterialKind.parse("glass") is MaterialKind.GLASS and MaterialKind.GLASS.label == "glass"
    with pytest.raises(ValueError, match="unknown MaterialKind 'metal'"):
        MaterialKind.parse("metal")
    for name in ("whitted", "duck", "shadows"):
        scene = get_scene(name)
        dev, eff, _ = compile_scene(scene)
        mats = [o.material for o in scene.objects]
        n = len(mats)
        # the compiler writes each kind's enum value, and the shader compares against the same enum
        assert np.asarray(dev.mat_kind)[:n].tolist() == [int(MaterialKind[m.kind.upper()]) for m in mats]
        tex = [int(TextureKind.NONE) if m.texture is None else int(TextureKind[m.texture.kind.upper()]) for m in mats]
        assert np.asarray(dev.tex_kind)[:n].tolist() == tex
        points = [lt.code is LightKind.POINT for lt in scene.lights]
        assert np.asarray(dev.light_is_point).tolist() == points and points == [
            lt.kind == "point" for lt in scene.lights
        ]
        assert eff.image_textures == any(m.texture is not None and m.texture.kind == "image" for m in mats)


def test_chunked_ray_tree_levels_equal_whole_levels():
    """From level 1 on the tree runs over its live slots in chunks; against whole levels (`level_chunk=0`), on a
    mirror, a glass sphere, a reflective floor and shadows, with two streams so that branches are dropped too: the
    same light (to rounding), the same rays by kind, the same dropped branches and the same status bits."""
    from jaxss.render import ShadeConfig

    sv, sf, _, _ = primitives.sphere(0.5, 12, 6)
    scene = plane_scene(
        Material("phong", color=(0.6, 0.6, 0.6), reflectance=0.3),
        [Light("point", position=(1, 3, 1), shadows=True)],
        max_depth=2,
        extra=[
            Object("glass", sv + [0.6, 0.5, 0], sf, Material("glass")),
            Object("mirror", sv + [-0.6, 0.5, 0], sf, Material("mirror", reflectance=0.9)),
        ],
    )
    dev, eff, _ = compile_scene(scene)
    rng = np.random.default_rng(5)
    o = np.tile(np.float32([0, 3, 3]), (512, 1))
    target = rng.uniform([-1.2, 0.0, -0.6], [1.2, 1.0, 0.6], (512, 3))
    d = jnp.asarray(target - o, jnp.float32)
    d = d / jnp.linalg.norm(d, axis=1, keepdims=True)
    o = jnp.asarray(o)
    h = closest_hit(dev.geom, o, d)
    run = jax.jit(lambda c: shade(dev, eff, o, d, h, config=c), static_argnums=0)
    whole = run(ShadeConfig(max_streams=2, level_chunk=0))
    assert int(whole.counts.refraction) > 50 and int(whole.counts.dropped) > 0  # both paths are exercised
    got = run(ShadeConfig(max_streams=2))  # 512 samples: chunks of 256 slots, several per level
    np.testing.assert_allclose(np.asarray(got.rgb), np.asarray(whole.rgb), atol=1e-6, rtol=1e-5)
    for name in ("primary", "shadow", "reflection", "refraction", "dropped"):
        assert int(getattr(got.counts, name)) == int(getattr(whole.counts, name)), name
    assert float(got.counts.dropped_weight) == pytest.approx(float(whole.counts.dropped_weight), rel=1e-5)
    np.testing.assert_array_equal(np.asarray(got.status), np.asarray(whole.status))
    np.testing.assert_array_equal(np.asarray(got.features.refract_obj), np.asarray(whole.features.refract_obj))
