"""Pinned SSIM against scikit-image, PSNR, edge masks; colour measures against colour-science."""

from __future__ import annotations

import colour
import jax.numpy as jnp
import numpy as np
import pytest
from skimage.metrics import structural_similarity

from jaxss.color_measures import COLOR_MEASURES, delta_e2000, lab, luminance, luminance_contrast, max_channel
from jaxss.metrics import PSNR_CAP, edge_mask, psnr, ssim, ssim_masked


def _pair(seed, h=40, w=56):
    rng = np.random.default_rng(seed)
    a = rng.uniform(0, 1, (h, w, 3)).astype(np.float32)
    b = np.clip(a + rng.normal(0, 0.1, a.shape), 0, 1).astype(np.float32)
    return a, b


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ssim_matches_scikit_image(seed):
    a, b = _pair(seed)
    ref = structural_similarity(
        a, b, gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=1.0, channel_axis=-1
    )
    assert ssim(a, b) == pytest.approx(ref, abs=1e-5)


def test_ssim_and_psnr_on_identical_constant_and_black_images():
    a, _ = _pair(3)
    assert ssim(a, a) == pytest.approx(1.0, abs=1e-6)
    value, capped = psnr(a, a)
    assert value == PSNR_CAP and capped and np.isfinite(value)
    black = np.zeros((20, 20, 3), np.float32)
    assert ssim(black, black) == pytest.approx(1.0)
    assert psnr(black, black) == (PSNR_CAP, True)
    grey = np.full((20, 20, 3), 0.5, np.float32)
    assert np.isfinite(ssim(black, grey)) and ssim(black, grey) < 0.1
    v, capped = psnr(black, grey)
    assert v == pytest.approx(10 * np.log10(1 / 0.25)) and not capped


def test_psnr_against_formula_and_mask():
    a, b = _pair(4)
    mse = np.mean((a.astype(np.float64) - b) ** 2)
    assert psnr(a, b)[0] == pytest.approx(10 * np.log10(1 / mse), rel=1e-9)
    m = np.zeros(a.shape[:2], bool)
    m[5:9, 7:20] = True
    mse_m = np.mean((a[m].astype(np.float64) - b[m]) ** 2)
    assert psnr(a, b, m)[0] == pytest.approx(10 * np.log10(1 / mse_m), rel=1e-9)


def test_edge_mask_and_masked_ssim():
    obj = np.zeros((20, 20), np.int32)
    obj[:, 10:] = 1
    m = edge_mask(obj)
    # columns 9 and 10 differ from a neighbour; dilated by one: columns 8 to 11
    assert np.all(m[:, 8:12]) and not m[:, :8].any() and not m[:, 12:].any()
    a, b = _pair(5, 20, 20)
    full = np.ones((20, 20), bool)
    assert ssim_masked(a, b, full) == pytest.approx(ssim(a, b), abs=1e-6)
    assert np.isnan(ssim_masked(a, b, np.zeros((20, 20), bool)))


def test_bad_shapes_are_clear_errors():
    a, b = _pair(6)
    with pytest.raises(ValueError, match="shape"):
        ssim(a, b[:-1])
    with pytest.raises(ValueError, match="11 x 11"):
        ssim(a[:8, :8], b[:8, :8])


def _colours(n, seed):
    rng = np.random.default_rng(seed)
    c = rng.uniform(0, 1, (n, 3))
    # include black, near-black, white and saturated primaries
    special = np.array(
        [[0, 0, 0], [1e-6, 0, 0], [1, 1, 1], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [0, 1e-7, 1e-7]]
    )
    return np.concatenate([special, c])


def test_lab_and_luminance_match_colour_science():
    c = _colours(500, 0)
    xyz = colour.sRGB_to_XYZ(c)
    np.testing.assert_allclose(np.asarray(luminance(jnp.asarray(c, jnp.float32))), xyz[:, 1], atol=2e-5)
    ref = colour.XYZ_to_Lab(xyz, colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"])
    np.testing.assert_allclose(np.asarray(lab(jnp.asarray(c, jnp.float32))), ref, atol=2e-3)


def test_delta_e2000_matches_colour_science():
    c1, c2 = _colours(500, 1), _colours(500, 2)
    # also pairs that are close (the regime the test thresholds live in) and identical
    c3 = np.clip(c1 + np.random.default_rng(3).normal(0, 0.01, c1.shape), 0, 1)
    for a, b in ((c1, c2), (c1, c3), (c1, c1)):
        ill = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]
        ref = colour.delta_E(
            colour.XYZ_to_Lab(colour.sRGB_to_XYZ(a), ill),
            colour.XYZ_to_Lab(colour.sRGB_to_XYZ(b), ill),
            method="CIE 2000",
        )
        ours = np.asarray(delta_e2000(jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32)))
        assert np.all(np.isfinite(ours))
        np.testing.assert_allclose(ours, ref, atol=5e-3)


def test_max_channel_and_luminance_contrast_formulas_and_black():
    a, b = _colours(300, 4), _colours(300, 5)
    np.testing.assert_allclose(np.asarray(max_channel(jnp.asarray(a), jnp.asarray(b))), np.abs(a - b).max(1), atol=1e-6)
    ya = colour.sRGB_to_XYZ(a)[:, 1]
    yb = colour.sRGB_to_XYZ(b)[:, 1]
    expect = np.abs(ya - yb) / np.maximum(ya + yb, 1e-4)
    ours = np.asarray(luminance_contrast(jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32)))
    np.testing.assert_allclose(ours, expect, atol=1e-4, rtol=1e-3)
    black = jnp.zeros((4, 3))
    near = jnp.full((4, 3), 1e-7)
    for fn, _ in COLOR_MEASURES.values():
        v = np.asarray(fn(black, black))
        assert np.all(v == 0)
        assert np.all(np.isfinite(np.asarray(fn(black, near)))) and np.all(np.asarray(fn(black, near)) >= 0)


def test_flip_when_installed():
    from jaxss.metrics import flip

    a, b = _pair(7)
    try:
        import flip_evaluator  # noqa: F401
    except ImportError:
        assert flip(a, b) is None
        return
    assert flip(a, a) == pytest.approx(0.0, abs=1e-6)
    assert flip(a, b) > 0.01
