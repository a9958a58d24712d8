"""The footprint test and the filtered-texture baseline: texture coordinates and ray-differential steps against
independent answers, the test's flags against a NumPy rule, flat textures never flagged, filtering that helps."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from oracle import closest_hit_f64

from jaxss import metrics
from jaxss.render import prepare
from jaxss.render._surface import _uv_steps
from jaxss.render._textures import texture, texture_filtered
from jaxss.sampling import render_filtered, render_grid
from jaxss.sampling.sas import TESTS, SASSetting, enabled_mask, flag_quadrants, pass1, render_sas
from jaxss.scene import Camera, Light, Material, Object, Scene, Texture, get_scene, plane
from jaxss.trace import closest_hit, ray_directions

CHECKER = Path(__file__).resolve().parents[2] / "experiments" / "scenes" / "checker_plane.toml"
W = H = 32


@pytest.fixture(scope="module")
def checker():
    return prepare(get_scene(CHECKER), W, H)


def _centre_rays(prep):
    ys, xs = np.mgrid[0:H, 0:W]
    xy = jnp.asarray(np.stack([xs + 0.5, ys + 0.5], -1).reshape(-1, 2), jnp.float32)
    d = ray_directions(prep.frame, xy)
    return xy, jnp.broadcast_to(prep.frame.origin, d.shape), d


def test_texture_coordinates_and_ray_differential_steps_are_the_planes(checker):
    p1 = pass1(checker)
    st, tex = np.asarray(p1.st, np.float64), np.asarray(p1.tex)
    xy, o, d = _centre_rays(checker)
    # the plane: s = x + 300, t = 20 - z (600 squares over 600 units, uv of `plane`, translated by -280 in z)
    obj = get_scene(CHECKER).objects[0]
    tri = np.asarray(obj.vertices)[np.asarray(obj.faces)]
    t, hit_tri, *_ = closest_hit_f64(tri[:, 0], tri[:, 1], tri[:, 2], np.asarray(o), np.asarray(d))
    on = (hit_tri >= 0).reshape(H, W)
    assert 0.3 < on.mean() < 1 and np.array_equal(tex >= 0, on)
    p = (np.asarray(o, np.float64) + t[:, None] * np.asarray(d, np.float64)).reshape(H, W, 3)
    # float32 texture coordinates of a point hundreds of units out: a few ulps of 300 and of the hit point
    np.testing.assert_allclose(st[on][:, 0], p[on][:, 0] + 300, atol=1e-3)
    np.testing.assert_allclose(st[on][:, 1], 20 - p[on][:, 2], rtol=1e-4, atol=1e-3)

    # A pixel step's ray differential on a plane lands where the neighbouring pixel's centre ray hits it.
    @jax.jit
    def steps(dev, o, d, xy):
        hit = closest_hit(dev.geom, o, d)
        k = jnp.maximum(hit.tri, 0)
        tv, uvs = dev.geom.tri_verts[k], dev.uv[k]
        b0 = (1 - hit.b1 - hit.b2)[:, None]
        pt = tv[:, 0] * b0 + tv[:, 1] * hit.b1[:, None] + tv[:, 2] * hit.b2[:, None]
        diff = tuple(ray_directions(checker.frame, xy + jnp.asarray(s, jnp.float32)) for s in ((1, 0), (0, 1)))
        return _uv_steps(tv, uvs, pt, hit.normal, o, diff) * dev.tex_scale[0]

    dst = np.asarray(steps(checker.dev, o, d, xy), np.float64).reshape(H, W, 2, 2)
    both_x = on[:, :-1] & on[:, 1:]
    both_y = on[:-1, :] & on[1:, :]
    fd_x = (st[:, 1:] - st[:, :-1])[both_x]
    fd_y = (st[1:, :] - st[:-1, :])[both_y]
    # both in float32: differences of coordinates near 300 (ulp 3e-5), and the step from the plane's equation
    np.testing.assert_allclose(dst[:, :-1, 0][both_x], fd_x, atol=1e-3, rtol=1e-3)
    np.testing.assert_allclose(dst[:-1, :, 1][both_y], fd_y, atol=1e-3, rtol=1e-3)
    assert np.all(np.isfinite(dst)) and np.all(np.abs(dst[on]) < 1e6)  # no miss sentinel where the plane is hit


def expected_footprint_flags(st, tex, obj, threshold):
    """A quadrant fails when a neighbour (x+sx, y), (x, y+sy), (x+sx, y+sy) inside the image on the same
    checker-textured object lies more than `threshold` squares away along s or t (the checkers differ)."""
    h, w = tex.shape
    out = np.zeros((h, w, 4), bool)
    for y in range(h):
        for x in range(w):
            for q, (sx, sy) in enumerate(((-1, -1), (1, -1), (-1, 1), (1, 1))):
                for nx, ny in ((x + sx, y), (x, y + sy), (x + sx, y + sy)):
                    if not (0 <= nx < w and 0 <= ny < h) or tex[y, x] < 0:
                        continue
                    same = tex[ny, nx] == tex[y, x] and obj[ny, nx] == obj[y, x]
                    if same and np.abs(st[ny, nx] - st[y, x]).max() > threshold:
                        out[y, x, q] = True
    return out


def test_footprint_flags_follow_the_numpy_rule_and_the_threshold_is_traced(checker):
    p1 = pass1(checker)
    only = jnp.asarray(enabled_mask("footprint", ("footprint",)))
    st, tex, obj = np.asarray(p1.st), np.asarray(p1.tex), np.asarray(p1.obj)
    size = flag_quadrants._cache_size()
    counts = []
    for thr in (0.5, 1.0, 4.0):
        flags, tests = flag_quadrants(p1, jnp.float32(0.1), jnp.float32(0.5), only, jnp.float32(thr))
        np.testing.assert_array_equal(np.asarray(flags), expected_footprint_flags(st, tex, obj, thr))
        assert np.array_equal(np.asarray(tests[TESTS.index("footprint")]), np.asarray(flags))
        counts.append(int(np.asarray(flags).sum()))
    assert counts[0] > counts[1] > counts[2] > 0
    assert flag_quadrants._cache_size() <= size + 1  # one program for every threshold (none if compiled before)
    # the paper's variants do not hold the footprint test; the footprint variant adds it to both
    assert not enabled_mask("features")[TESTS.index("footprint")]
    r = render_sas(checker, SASSetting("footprint"), repeats=0)
    b = render_sas(checker, SASSetting("both"), repeats=0)
    assert r.method["footprint"] == 1.0 and "footprint" not in b.method
    assert r.extra["flagged_quadrants"] > b.extra["flagged_quadrants"]


def _equations(jaxpr):
    """Every equation of `jaxpr` and of the jaxprs nested in its equations (jit, cond branches, loops)."""
    for e in jaxpr.eqns:
        yield e
        for v in e.params.values():
            for sub in v if isinstance(v, (tuple, list)) else (v,):
                inner = getattr(sub, "jaxpr", sub)
                if hasattr(inner, "eqns"):
                    yield from _equations(inner)


def test_the_footprint_lookups_run_only_where_the_test_is_enabled(checker):
    # One program serves every variant (the enabled tests are traced), yet the footprint test's texture lookups,
    # several times the cost of the other tests together on a textured scene, sit in one branch of a `cond` on
    # its switch: a variant without it does not pay for them.
    p1 = pass1(checker)
    args = (jnp.float32(0.1), jnp.float32(0.5), jnp.asarray(enabled_mask("both")), jnp.float32(1.0))
    conds = [e for e in _equations(jax.make_jaxpr(flag_quadrants)(p1, *args).jaxpr) if e.primitive.name == "cond"]
    gathers = [
        [sum(q.primitive.name == "gather" for q in _equations(b.jaxpr)) for b in c.params["branches"]] for c in conds
    ]
    assert [0, 0] not in gathers and any(off == 0 < on for off, on in gathers), gathers  # (disabled, enabled)


def _image_plane(image):
    v, f, uv, n = plane((600.0, 600.0))
    tex = Texture("image", scale=300.0, image=image.astype(np.float32))
    ground = Object("ground", v + [0.0, 0.0, -280.0], f, Material("unlit", color=(1, 1, 1), texture=tex), uv, n)
    cam = Camera(position=(0, 1, 0), look_at=(0, 0.55, -10), fov_deg=50)
    return Scene("image_plane", cam, (ground,), (Light("directional", direction=(0, -1, 0), shadows=False),))


def test_flat_image_regions_never_trigger_the_footprint_test():
    grid = np.zeros((16, 16, 3))
    grid[::8] = 1.0  # one-texel lines every 8 texels, flat in between
    flat = np.full((16, 16, 3), 0.4)
    only = jnp.asarray(enabled_mask("footprint", ("footprint",)))
    n = {}
    for name, img in (("lines", grid), ("flat", flat)):
        p1 = pass1(prepare(_image_plane(img), W, H))
        flags, _ = flag_quadrants(p1, jnp.float32(0.1), jnp.float32(0.5), only, jnp.float32(1.0))
        n[name] = int(np.asarray(flags).sum())
    assert n["flat"] == 0 < n["lines"]


def test_filtered_lookups_and_the_filtered_baseline(checker):
    rng = np.random.default_rng(3)
    uv = jnp.asarray(rng.uniform(-2, 2, (500, 2)), jnp.float32)
    # no footprint: the unfiltered lookup (for image textures, test_mip checks the mip lookup against `texture`)
    mat = jnp.zeros((500,), jnp.int32)
    a = texture(checker.dev, checker.effects, mat, uv)
    b = texture_filtered(checker.dev, checker.effects, mat, uv, jnp.zeros((500, 2, 2), jnp.float32))
    np.testing.assert_allclose(np.asarray(b), np.asarray(a), atol=1e-6)
    # filtering the texture at 1 spp beats point-sampling it at 1 spp, against a 64-spp grid
    ref = render_grid(checker, 64, repeats=0, samples_per_call=1).image  # one sample a call: g1's program
    f1 = render_filtered(checker, 1, repeats=0)
    g1 = render_grid(checker, 1, repeats=0)
    assert f1.method == {"name": "filtered", "spp": 1} and f1.rays_per_pixel == 1.0
    assert np.all(np.isfinite(f1.linear))
    assert metrics.ssim(f1.image, ref) > metrics.ssim(g1.image, ref) + 0.05
    assert not np.array_equal(f1.image, g1.image)  # the footprint reached the lookups: not the grid's image
