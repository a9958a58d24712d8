"""Mip pyramids, trilinear and contrast lookups, and the box-filtered checker against plain NumPy references."""

from __future__ import annotations

import math
from fractions import Fraction

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxss.render import DeviceScene
from jaxss.render._effects import Effects
from jaxss.render._mip import build_mips, checker_box, mip_contrast, mip_lookup
from jaxss.render._textures import texture
from jaxss.scene import TextureKind

lookup = jax.jit(mip_lookup)
contrast = jax.jit(mip_contrast)
box = jax.jit(checker_box)


def padded(imgs, fill=7.0):
    """[K, hmax, wmax, 3] with each image top-left and `fill` elsewhere, and its [K, 2] (w, h) sizes."""
    hmax = max(i.shape[0] for i in imgs)
    wmax = max(i.shape[1] for i in imgs)
    out = np.full((len(imgs), hmax, wmax, 3), fill, np.float32)
    for k, i in enumerate(imgs):
        out[k, : i.shape[0], : i.shape[1]] = i
    return out, np.array([(i.shape[1], i.shape[0]) for i in imgs], np.int32)


def ref_pyramid(img):
    """The mean pyramid by explicit loops: each texel averages the children that exist (float64)."""
    levels = [np.asarray(img, np.float64)]
    while levels[-1].shape[:2] != (1, 1):
        a = levels[-1]
        h, w = a.shape[:2]
        h2, w2 = max(1, math.ceil(h / 2)), max(1, math.ceil(w / 2))
        b = np.zeros((h2, w2, 3))
        for i in range(h2):
            for j in range(w2):
                kids = [a[y, x] for y in (2 * i, 2 * i + 1) for x in (2 * j, 2 * j + 1) if y < h and x < w]
                b[i, j] = np.mean(kids, axis=0)
        levels.append(b)
    return levels


def level(mips, k, lvl):
    """Level `lvl` of image `k` as [h, w, 3] (texels) and [h, w] (contrast), read back from the tables."""
    off = int(mips.offset[k, lvl])
    w, h = (int(v) for v in mips.size[k, lvl])
    tex = np.asarray(mips.texels)[off : off + w * h].reshape(h, w, 3)
    con = np.asarray(mips.contrast)[off : off + w * h].reshape(h, w)
    return tex, con


def ref_bilinear(img, st):
    """`texture()`'s wrapping bilinear lookup in float64: img [h, w, 3], st [n, 2] -> [n, 3]."""
    h, w = img.shape[:2]
    s, t = np.asarray(st, np.float64).T
    x = (s - np.floor(s)) * w - 0.5
    y = (1.0 - (t - np.floor(t))) * h - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    ax, ay = (x - x0)[:, None], (y - y0)[:, None]
    xi0, yi0 = x0.astype(np.int64) % w, y0.astype(np.int64) % h
    xi1, yi1 = (xi0 + 1) % w, (yi0 + 1) % h
    top = img[yi0, xi0] * (1 - ax) + img[yi0, xi1] * ax
    bottom = img[yi1, xi0] * (1 - ax) + img[yi1, xi1] * ax
    return top * (1 - ay) + bottom * ay


def random_st(rng, n):
    """Texture coordinates of every kind: around 0, negative, and large in both signs (float32)."""
    parts = [rng.uniform(-1, 2, (n, 2)), rng.uniform(-50, 50, (n, 2)), rng.uniform(-1e4, 1e4, (n, 2))]
    return np.concatenate(parts).astype(np.float32)


@pytest.fixture(scope="module")
def images():
    rng = np.random.default_rng(1)
    return [rng.uniform(0, 1, (3, 5, 3)), rng.uniform(0, 1, (8, 8, 3)), rng.uniform(0, 1, (7, 4, 3))]


@pytest.fixture(scope="module")
def mips(images):
    return build_mips(*padded(images))


def test_level_sizes_and_padding(mips):
    assert mips.levels.tolist() == [4, 4, 4]
    assert [tuple(v) for v in np.asarray(mips.size[0])] == [(5, 3), (3, 2), (2, 1), (1, 1)]
    assert [tuple(v) for v in np.asarray(mips.size[2])] == [(4, 7), (2, 4), (1, 2), (1, 1)]
    one = build_mips(*padded([np.ones((3, 5, 3)), np.ones((16, 2, 3))]))
    assert one.levels.tolist() == [4, 5]
    assert [tuple(v) for v in np.asarray(one.size[0])] == [(5, 3), (3, 2), (2, 1), (1, 1), (1, 1)]
    assert one.offset[0, 4] == one.offset[0, 3]
    # levels follow one another without gaps, image after image
    sizes = np.asarray(one.size).prod(-1)
    assert one.offset.tolist()[1] == [24, 56, 64, 68, 70]  # 15 + 6 + 2 + 1, then 32, 8, 4, 2
    assert one.texels.shape[0] == sizes[0, :4].sum() + sizes[1].sum()


def test_dummy_image_and_dtype():
    m = build_mips(np.zeros((1, 1, 1, 3), np.float32), np.ones((1, 2), np.int32))
    assert m.levels.tolist() == [1]
    assert m.texels.shape == (1, 3) and m.contrast.shape == (1,)
    assert m.texels.dtype == jnp.float32 and m.contrast.dtype == jnp.float32
    out = lookup(m, jnp.zeros(2, jnp.int32), jnp.ones((2, 2)) * 0.3, jnp.array([0.0, 50.0]))
    np.testing.assert_array_equal(np.asarray(out), 0.0)


def test_bad_sizes_are_refused():
    img = np.zeros((1, 4, 4, 3), np.float32)
    with pytest.raises(ValueError):
        build_mips(img, np.array([[5, 4]]))
    with pytest.raises(ValueError):
        build_mips(img, np.array([[0, 4]]))


def test_power_of_two_levels_are_block_means():
    rng = np.random.default_rng(2)
    img = rng.uniform(0, 1, (8, 16, 3))
    m = build_mips(*padded([img]))
    assert m.levels.tolist() == [5]
    for lvl in range(5):
        tex, _ = level(m, 0, lvl)
        b = 2**lvl
        h, w = max(1, 8 // b), 16 // b
        want = img.reshape(h, 8 // h, w, b, 3).mean(axis=(1, 3))
        np.testing.assert_allclose(tex, want, atol=2e-7)


def test_odd_levels_average_existing_children(images, mips):
    for k, img in enumerate(images):
        for lvl, want in enumerate(ref_pyramid(img)):
            tex, _ = level(mips, k, lvl)
            np.testing.assert_allclose(tex, want, atol=2e-7, err_msg=f"image {k} level {lvl}")


def test_contrast_is_range_of_covered_texels(images, mips):
    for k, img in enumerate(images):
        for lvl in range(int(mips.levels[k])):
            _, con = level(mips, k, lvl)
            b = 2**lvl
            want = np.zeros(con.shape)
            for i in range(con.shape[0]):
                for j in range(con.shape[1]):
                    block = img[i * b : (i + 1) * b, j * b : (j + 1) * b].reshape(-1, 3)
                    want[i, j] = (block.max(0) - block.min(0)).max()
            np.testing.assert_allclose(con, want, atol=1e-7, err_msg=f"image {k} level {lvl}")


def test_contrast_of_flat_and_two_colour_images():
    flat = np.full((5, 6, 3), (0.2, 0.5, 0.9))
    a, b = np.array([0.1, 0.2, 0.3]), np.array([0.6, 0.25, 0.0])
    two = np.where((np.arange(6) >= 5)[None, :, None], b, a) * np.ones((5, 1, 1))
    m = build_mips(*padded([flat, two]))
    np.testing.assert_array_equal(np.asarray(level(m, 0, int(m.levels[0]) - 1)[1]), 0.0)
    for lvl in range(int(m.levels[0])):
        np.testing.assert_array_equal(level(m, 0, lvl)[1], 0.0)
    top = level(m, 1, int(m.levels[1]) - 1)[1]
    np.testing.assert_allclose(top, np.abs(b - a).max(), rtol=1e-6)


def test_lookup_at_small_width_is_bilinear(images, mips):
    rng = np.random.default_rng(3)
    st = random_st(rng, 200)
    for k, img in enumerate(images):
        width = rng.choice([0.0, 0.3, 1.0], len(st)).astype(np.float32)
        got = np.asarray(lookup(mips, jnp.full(len(st), k), st, width))
        np.testing.assert_allclose(got, ref_bilinear(img.astype(np.float32), st), atol=2e-6)


def test_lookup_at_small_width_equals_texture(images, mips):
    rng = np.random.default_rng(4)
    img, size = padded(images)
    n = len(images)
    # the texture fields of a scene's device arrays (the rest unused here)
    tex = dict(
        tex_kind=jnp.full(n, int(TextureKind.IMAGE), jnp.int32),
        tex_scale=jnp.ones(n, jnp.float32),
        tex_a=jnp.zeros((n, 3)),
        tex_b=jnp.zeros((n, 3)),
        tex_index=jnp.arange(n, dtype=jnp.int32),
        images=jnp.asarray(img),
        image_size=jnp.asarray(size),
    )
    dev = DeviceScene(**(dict.fromkeys(DeviceScene._fields) | tex))
    eff = Effects(0, (), False, False, 0, True, True, False, ())
    st = random_st(rng, 100)
    mat = rng.integers(0, n, len(st)).astype(np.int32)
    want = np.asarray(jax.jit(lambda m, uv: texture(dev, eff, m, uv))(mat, st))
    got = np.asarray(lookup(mips, mat, st, np.ones(len(st), np.float32)))
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)


def test_lookup_at_huge_width_is_the_top_level(images, mips):
    rng = np.random.default_rng(5)
    st = random_st(rng, 10)
    for k, img in enumerate(images):
        top = ref_pyramid(img)[-1].reshape(3)
        for width in (2.0**12, 1e30, np.inf):
            got = np.asarray(lookup(mips, k, st, np.float32(width)))
            np.testing.assert_allclose(got, np.broadcast_to(top, got.shape), atol=2e-7)
    img = images[1]  # 8 x 8: the top level is the image mean
    want = np.broadcast_to(img.mean((0, 1)), (len(st), 3))
    np.testing.assert_allclose(np.asarray(lookup(mips, 1, st, 1e6)), want, atol=2e-7)


def test_lookup_blends_neighbouring_levels(images, mips):
    rng = np.random.default_rng(6)
    st = random_st(rng, 40)
    for k, img in enumerate(images):
        pyr = ref_pyramid(img)
        for lvl in range(len(pyr) - 1):
            lo, hi = ref_bilinear(pyr[lvl], st), ref_bilinear(pyr[lvl + 1], st)
            got = np.asarray(lookup(mips, k, st, np.float32(2.0 ** (lvl + 0.5))))
            assert (got >= np.minimum(lo, hi) - 1e-6).all() and (got <= np.maximum(lo, hi) + 1e-6).all()
            np.testing.assert_allclose(got, (lo + hi) / 2, atol=1e-5)
            at_level = np.asarray(lookup(mips, k, st, np.float32(2.0**lvl)))
            np.testing.assert_allclose(at_level, lo, atol=2e-6)


def test_contrast_lookup_matches_covered_block(images, mips):
    rng = np.random.default_rng(7)
    st = random_st(rng, 30)
    widths = np.float32([0.0, 0.7, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 9.0, 100.0])
    for k, img in enumerate(images):
        n_levels = int(mips.levels[k])
        h, w = img.shape[:2]
        for width in widths:
            got = np.asarray(contrast(mips, k, st, width))
            lvl = min(max(math.ceil(math.log2(max(float(width), 1.0))), 0), n_levels - 1)
            b = 2**lvl
            wl, hl = (int(v) for v in mips.size[k, lvl])
            want = []
            for s, t in st.astype(np.float64):
                j = int(math.floor((s - math.floor(s)) * wl)) % wl
                i = int(math.floor((1 - (t - math.floor(t))) * hl)) % hl
                block = img[i * b : min(h, (i + 1) * b), j * b : min(w, (j + 1) * b)].reshape(-1, 3)
                want.append((block.max(0) - block.min(0)).max())
            np.testing.assert_allclose(got, want, atol=1e-7, err_msg=f"image {k} width {width}")
            if lvl == 0:
                np.testing.assert_array_equal(got, 0.0)


def test_contrast_sees_an_edge_only_where_it_is():
    a, b = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.5, 0.2])
    img = np.where((np.arange(8) >= 5)[None, :, None], b, a) * np.ones((8, 1, 1))  # edge between columns 4, 5
    m = build_mips(*padded([img]))
    s = (np.arange(8) + 0.5) / 8  # the centre of each level-0 column
    st = np.stack([s, np.full(8, 0.3)], -1).astype(np.float32)
    got = np.asarray(contrast(m, 0, st, np.float32(2.0)))  # level 1 pairs columns (4, 5)
    np.testing.assert_allclose(got, [0, 0, 0, 0, 1, 1, 0, 0], atol=1e-7)
    flat = build_mips(*padded([np.full((8, 8, 3), 0.4)]))
    assert np.asarray(contrast(flat, 0, st, np.float32(64.0))).max() == 0.0


def parity(s, t):
    return (np.floor(s) + np.floor(t)) % 2


def exact_wave_mean(x, width):
    """Mean of floor(u) % 2 over [x - width/2, x + width/2], with exact rational arithmetic on the float inputs."""
    lo, hi = Fraction(float(x)) - Fraction(float(width)) / 2, Fraction(float(x)) + Fraction(float(width)) / 2
    total = Fraction(0)
    for n in range(math.floor(lo), math.floor(hi) + 1):
        if n % 2:
            total += min(hi, Fraction(n + 1)) - max(lo, Fraction(n))
    return total / (hi - lo)


def boxes(rng, n):
    centres = np.concatenate([rng.uniform(-3, 3, (n, 2)), rng.uniform(-1.2e4, 1.2e4, (n, 2))])
    centres[:4] = [[1e4 + 0.25, -1e4 - 0.5], [-3.0, 2.0], [0.999, -0.001], [1e4, 1e4 - 1]]
    widths = rng.uniform(0.05, 3.0, centres.shape)
    widths[:6:2, 0] = 0.0  # one axis unfiltered
    return centres.astype(np.float32), widths.astype(np.float32)


def test_checker_box_against_supersampling():
    rng = np.random.default_rng(8)
    st, width = boxes(rng, 8)
    got = np.asarray(box(st, width))
    u = (np.arange(512) + 0.5) / 512 - 0.5
    for (s, t), (ws, wt), g in zip(st.astype(np.float64), width.astype(np.float64), got, strict=True):
        ss, tt = np.meshgrid(s + u * ws, t + u * wt)
        want = parity(ss, tt).mean()
        edges = (ws + wt) * 2 + 2  # each crossing of a square's edge costs the midpoint rule 1/512 at most
        assert abs(g - want) <= edges / 512, (s, t, ws, wt, g, want)


def test_checker_box_against_exact_integral():
    rng = np.random.default_rng(9)
    st, width = boxes(rng, 30)
    width = np.concatenate([width, rng.uniform(1e-3, 0.05, width.shape).astype(np.float32)])
    st = np.concatenate([st, st])
    got = np.asarray(box(st, width))
    for (s, t), (ws, wt), g in zip(st, width, got, strict=True):
        ms = exact_wave_mean(s, ws) if ws > 0 else Fraction(int(np.floor(s)) % 2)
        mt = exact_wave_mean(t, wt) if wt > 0 else Fraction(int(np.floor(t)) % 2)
        want = float(ms + mt - 2 * ms * mt)
        tol = 1e-6 + 1e-6 / min(x for x in (ws, wt, 1.0) if x > 0)
        assert abs(g - want) <= tol, (s, t, ws, wt, g, want)


def test_checker_box_point_value_at_zero_width():
    rng = np.random.default_rng(10)
    st = np.concatenate([random_st(rng, 100), np.float32([[-1e-9, 0.5], [-3.0, 2.0], [2.0, -0.0], [1e4, -1e4]])])
    for w in (0.0, 1e-9, 1e-7):
        got = np.asarray(box(st, np.full_like(st, w)))
        np.testing.assert_array_equal(got, parity(st[:, 0], st[:, 1]), err_msg=f"width {w}")


def test_checker_box_whole_periods_give_one_half():
    rng = np.random.default_rng(11)
    st = random_st(rng, 50)
    for ws, wt in [(2, 2), (4, 2), (6, 10), (2, 1e4), (2.0**20, 8)]:
        got = np.asarray(box(st, np.broadcast_to(np.float32([ws, wt]), st.shape)))
        np.testing.assert_array_equal(got, 0.5)


def test_checker_box_is_a_weight_and_never_nan():
    rng = np.random.default_rng(12)
    st = random_st(rng, 20)
    width = rng.choice(np.float32([0, 1e-30, 1e-8, 1e-6, 3e-6, 1e-4, 0.5, 1.0, 3.0, 1e4, 1e8, 1e30, np.inf]), st.shape)
    with jax.debug_nans(True):
        got = np.asarray(checker_box(jnp.asarray(st), jnp.asarray(width)))
    assert np.isfinite(got).all()
    assert (got >= 0).all() and (got <= 1).all()
    huge = np.asarray(box(st, np.full_like(st, 1e8)))
    np.testing.assert_allclose(huge, 0.5, atol=1e-7)


def test_lookups_never_nan(mips):
    rng = np.random.default_rng(13)
    st = jnp.asarray(random_st(rng, 5))
    width = jnp.asarray(rng.choice(np.float32([0, 1e-30, 0.5, 2.0, 1e8, np.inf, np.nan]), st.shape[0]))
    k = jnp.asarray(rng.integers(0, 3, st.shape[0]), jnp.int32)
    with jax.debug_nans(True):
        col = np.asarray(mip_lookup(mips, k, st, width))
        con = np.asarray(mip_contrast(mips, k, st, width))
    assert np.isfinite(col).all() and np.isfinite(con).all()
