"""Pinned SSIM against scikit-image, PSNR, edge masks, FLIP."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import require
from skimage.metrics import structural_similarity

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


def _skimage_ssim64(a, b) -> float:
    """scikit-image's SSIM with the pinned settings, computed in float64."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return structural_similarity(
        a, b, gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=1.0, channel_axis=-1
    )


@pytest.mark.parametrize("target, sigma", [(1e-5, 2e-4), (1e-4, 6.3e-4), (1e-3, 2e-3)])
def test_ssim_matches_scikit_image_near_one(target, sigma):
    # a smooth image and the same plus faint noise: 1 - SSIM where the studies' settings lie
    h, w = 40, 56
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    smooth = np.stack(
        [0.5 + 0.3 * np.sin(2 * np.pi * x / w + c) * np.cos(2 * np.pi * y / h + 0.5 * c) for c in range(3)], -1
    )
    a = smooth.astype(np.float32)
    b = np.clip(smooth + sigma * np.random.default_rng(0).normal(size=smooth.shape), 0, 1).astype(np.float32)
    ref = 1.0 - _skimage_ssim64(a, b)
    assert 0.5 * target < ref < 2.0 * target
    assert 1.0 - ssim(a, b) == pytest.approx(ref, rel=1e-3)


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


def test_flip_when_installed():
    from jaxss.metrics import flip

    a, b = _pair(7)
    try:
        import flip_evaluator  # noqa: F401
    except ImportError:
        assert flip(a, b) is None  # missing: None in every record, never a made-up number
    require("flip_evaluator")
    assert flip(a, a) == pytest.approx(0.0, abs=1e-6)
    assert flip(a, b) > 0.01
