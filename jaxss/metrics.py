"""Image quality metrics, pinned (SPEC section 6): SSIM, PSNR, their edge-restricted forms, and FLIP.

This module owns how images are scored; it knows nothing of rays, scenes or sampling. Inputs are display
images (sRGB-encoded, clipped to [0, 1]) as [H, W, 3] arrays.

SSIM is pinned to scikit-image's `structural_similarity(a, b, gaussian_weights=True, sigma=1.5,
use_sample_covariance=False, data_range=1.0, channel_axis=-1)`: an 11 x 11 Gaussian window with sigma 1.5
(scipy's truncate 3.5), K1 = 0.01, K2 = 0.03, population covariance, averaged over the valid region (pixels
at least 5 from the border) and then over the three channels, in float64. `SSIM_SETTINGS` is recorded with every
result.
PSNR of identical images is not infinite: the MSE is floored so that PSNR is at most `PSNR_CAP` dB, and results
say so (`psnr_capped`).
The temporal error of a frame sequence (`temporal_error`) is the mean of |(I_t - I_{t-1}) - (R_t - R_{t-1})| over
frames, pixels and channels: how differently the images change from frame to frame than their references do,
optionally after moving the previous frame along given motion (motion-compensated, disocclusions left out).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "PSNR_CAP",
    "SSIM_SETTINGS",
    "NonFiniteError",
    "edge_mask",
    "flip",
    "psnr",
    "score",
    "ssim",
    "ssim_map",
    "ssim_masked",
    "temporal_error",
]

SSIM_SETTINGS = {
    "window": "gaussian 11x11",
    "sigma": 1.5,
    "K1": 0.01,
    "K2": 0.03,
    "data_range": 1.0,
    "covariance": "population",
    "region": "valid (5-pixel border excluded)",
    "channels": "mean over RGB",
    "image": "display (sRGB, clipped)",
    "precision": "float64",
}
PSNR_CAP = 100.0
_RADIUS = 5
_SIGMA = 1.5


def _gauss_1d() -> np.ndarray:
    x = np.arange(-_RADIUS, _RADIUS + 1, dtype=np.float64)
    k = np.exp(-0.5 * (x / _SIGMA) ** 2)
    return k / k.sum()


def _filter_valid(x):
    """Separable 11-tap Gaussian over [H, W, C], valid region only: [H - 10, W - 10, C]."""
    k = _gauss_1d()
    h, w = x.shape[0], x.shape[1]
    rows = sum(float(k[i]) * x[i : h - 2 * _RADIUS + i] for i in range(2 * _RADIUS + 1))
    return sum(float(k[j]) * rows[:, j : w - 2 * _RADIUS + j] for j in range(2 * _RADIUS + 1))


def ssim_map(a, b) -> np.ndarray:
    """Per-pixel, per-channel SSIM map over the valid region (pinned settings, see the module docstring).

    Computed in float64 (NumPy): the studies live at 1 - SSIM of 1e-5 to 1e-3, where float32 moments
    (E[x^2] - E[x]^2) lose the digits that matter. The shapes are not checked here (`ssim` and `ssim_masked` do).

    Args:
        a: [H, W, 3] display image (sRGB-encoded, in [0, 1]).
        b: [H, W, 3] display reference, the same shape.

    Returns:
        [H - 10, W - 10, 3] float64 SSIM values (pixels at least 5 from the border).
    """
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    c1 = (0.01 * 1.0) ** 2
    c2 = (0.03 * 1.0) ** 2
    ux, uy = _filter_valid(a), _filter_valid(b)
    uxx, uyy, uxy = _filter_valid(a * a), _filter_valid(b * b), _filter_valid(a * b)
    vx = uxx - ux * ux
    vy = uyy - uy * uy
    vxy = uxy - ux * uy
    return ((2 * ux * uy + c1) * (2 * vxy + c2)) / ((ux * ux + uy * uy + c1) * (vx + vy + c2))


def ssim(a, b) -> float:
    """Mean SSIM of two display images (pinned settings, see the module docstring).

    Args:
        a: [H, W, 3] display image (sRGB-encoded, in [0, 1]).
        b: [H, W, 3] display reference, the same shape.

    Returns:
        The SSIM map averaged over the valid region and the three channels.

    Raises:
        ValueError: the images differ in shape, are not [H, W, 3], or are not larger than 11 x 11.
    """
    _check(a, b)
    return float(np.mean(ssim_map(a, b)))


def psnr(a, b, mask=None) -> tuple[float, bool]:
    """PSNR in dB (data range 1) of two display images, over all pixels or over `mask`.

    The MSE (float64, mean over the channels and the pixels) is floored so that the PSNR is at most `PSNR_CAP`.

    Args:
        a: [H, W, 3] display image (sRGB-encoded, in [0, 1]).
        b: [H, W, 3] display reference, the same shape.
        mask: optional [H, W] bool, the pixels to score.

    Returns:
        (value, capped): the PSNR in dB, and whether the MSE was floored (value = `PSNR_CAP`); (NaN, False)
        when `mask` selects no pixel.

    Raises:
        ValueError: the images differ in shape, are not [H, W, 3], or are not larger than 11 x 11.
    """
    _check(a, b)
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    se = (d * d).mean(axis=-1)
    if mask is not None:
        m = np.asarray(mask, bool)
        if not m.any():
            return float("nan"), False
        se = se[m]
    mse = float(se.mean())
    floor = 10.0 ** (-PSNR_CAP / 10.0)
    return float(10.0 * np.log10(1.0 / max(mse, floor))), mse <= floor


def edge_mask(obj_ids) -> np.ndarray:
    """The edge pixels of an ObjectID image: those whose ObjectID differs from one of their eight neighbours'.

    Args:
        obj_ids: [H, W] ObjectID per pixel; the image border is not an edge (the image is extended beyond it by
            repeating its border pixels).

    Returns:
        [H, W] bool: the edge pixels, dilated by one pixel (8-neighbourhood).
    """
    o = np.asarray(obj_ids)
    h, w = o.shape
    p = np.pad(o, 1, mode="edge")
    edge = np.zeros((h, w), bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy or dx:
                edge |= p[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w] != o
    pe = np.pad(edge, 1)
    out = np.zeros_like(edge)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            out |= pe[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]
    return out


def ssim_masked(a, b, mask) -> float:
    """Mean SSIM of two display images over the `mask` pixels inside the valid region.

    Args:
        a: [H, W, 3] display image (sRGB-encoded, in [0, 1]).
        b: [H, W, 3] display reference, the same shape.
        mask: [H, W] bool, the pixels to score (pixels fewer than 5 from the border are ignored).

    Returns:
        The SSIM map, averaged over the three channels, then over the masked pixels of the valid region; NaN
        when there are none.

    Raises:
        ValueError: the images differ in shape, are not [H, W, 3], or are not larger than 11 x 11.
    """
    _check(a, b)
    m = np.asarray(mask, bool)[_RADIUS:-_RADIUS, _RADIUS:-_RADIUS]
    if not m.any():
        return float("nan")
    s = np.asarray(ssim_map(a, b)).mean(axis=-1)
    return float(s[m].mean())


def flip(a, b) -> float | None:
    """Mean FLIP (LDR) of a display image against a display reference, through `flip-evaluator`.

    Args:
        a: [H, W, 3] display image, the test image.
        b: [H, W, 3] display reference.

    Returns:
        The mean FLIP error when `flip-evaluator` is installed, else None.
    """
    try:
        import flip_evaluator as flip_mod
    except ImportError:
        return None
    # flip-evaluator needs writable, C-ordered float32 arrays (cached images load read-only).
    ref = np.array(b, dtype=np.float32, order="C", copy=True)
    test = np.array(a, dtype=np.float32, order="C", copy=True)
    _, mean, _ = flip_mod.evaluate(ref, test, "LDR")
    return float(mean)


def score(image, reference, obj_ids=None) -> dict:
    """All metrics of a display image against a display reference (and edge metrics given ObjectIDs).

    Args:
        image: [H, W, 3] display image (sRGB-encoded, in [0, 1]).
        reference: [H, W, 3] display reference, the same shape.
        obj_ids: optional [H, W] ObjectID per pixel, for the edge metrics (`edge_mask`).

    Returns:
        A dict: ``ssim``, ``psnr``, ``psnr_capped``, ``flip`` (None without `flip-evaluator`) and
        ``ssim_settings`` (`SSIM_SETTINGS`); given `obj_ids` also ``edge_fraction`` (the fraction of edge
        pixels), ``ssim_edges`` and ``psnr_edges`` (NaN when there are no edge pixels).

    Raises:
        NonFiniteError: an image holds NaN or Inf, or a score is not finite.
        ValueError: the images differ in shape, are not [H, W, 3], or are not larger than 11 x 11.
    """
    out = {"ssim": ssim(image, reference)}
    out["psnr"], out["psnr_capped"] = psnr(image, reference)
    if obj_ids is not None:
        em = edge_mask(obj_ids)
        out["edge_fraction"] = float(em.mean())
        out["ssim_edges"] = ssim_masked(image, reference, em)
        out["psnr_edges"], _ = psnr(image, reference, em)
    out["flip"] = flip(image, reference)
    for k in ("ssim", "psnr", "flip"):  # finite images give finite scores; anything else is a fault, never a number
        if out[k] is not None and not np.isfinite(out[k]):
            raise NonFiniteError(f"score {k} is {out[k]!r} for finite images")
    out["ssim_settings"] = SSIM_SETTINGS
    return out


def temporal_error(images, references, motion=None, valid=None) -> dict:
    """Temporal error of frames against their references: how differently they change from frame to frame.

    TE = mean over frames t >= 1, pixels and channels of |(I_t - I_{t-1}) - (R_t - R_{t-1})| (display values). It
    is zero when the images change exactly as the references do, whatever their error in each frame (a constant
    bias cancels), and grows with flicker: error that moves or pops between frames.

    With `motion`, the previous frames are first moved to the current one: pixel (x, y) of frame t was at
    motion[t, y, x] = (u, v) (pixels; pixel centres at +0.5) in frame t - 1, where I_{t-1} and R_{t-1} are read
    bilinearly (the motion-compensated form, for a moving camera). Pixels whose previous position is not
    between four pixel centres of frame t - 1, or where `valid` is False (disocclusions: the caller knows them
    from the hits), are left out and counted.

    Args:
        images, references: [T, H, W, 3] display images (T >= 2).
        motion: optional [T, H, W, 2] previous positions (entry 0 is not read).
        valid: optional [T, H, W] bool; pixels to leave out are False (entry 0 is not read).

    Returns:
        {"te": the mean, "pixels": the (frame, pixel) terms averaged, "left_out": those left out,
        "compensated": whether `motion` was applied}.

    Raises:
        ValueError: shapes that do not fit, fewer than two frames, or no pixel left to average.
        NonFiniteError: a NaN or infinite value in the images or references, or in a motion position that is read
            (entry 0 and pixels where `valid` is False are not).
    """
    a, r = np.asarray(images, np.float64), np.asarray(references, np.float64)
    if a.shape != r.shape:
        raise ValueError(f"images and references differ in shape: {a.shape} vs {r.shape}")
    if a.ndim != 4 or a.shape[-1] != 3 or a.shape[0] < 2:
        raise ValueError(f"expected [T, H, W, 3] frames with T >= 2, got {a.shape}")
    t, h, w = a.shape[:3]
    for name, x in (("images", a), ("references", r)):
        bad = ~np.isfinite(x)
        if bad.any():
            raise NonFiniteError(f"the {name} have {int(bad.sum())} non-finite values (NaN or Inf)")
    keep = np.ones((t - 1, h, w), bool)
    if valid is not None:
        valid = np.asarray(valid, bool)
        if valid.shape != (t, h, w):
            raise ValueError(f"valid: expected [{t}, {h}, {w}], got {valid.shape}")
        keep &= valid[1:]
    prev_a, prev_r = a[:-1], r[:-1]
    if motion is not None:
        m = np.asarray(motion, np.float64)
        if m.shape != (t, h, w, 2):
            raise ValueError(f"motion: expected [{t}, {h}, {w}, 2], got {m.shape}")
        bad = keep & ~np.isfinite(m[1:]).all(-1)  # only the positions that are read must be finite
        if bad.any():
            raise NonFiniteError(f"the motion has {int(bad.sum())} non-finite positions (NaN or Inf) that are read")
        (prev_a, prev_r), inside = _bilinear((a[:-1], r[:-1]), np.where(keep[..., None], m[1:], 0.0) - 0.5)
        keep &= inside
    n = int(keep.sum())
    if n == 0:
        raise ValueError("temporal_error: every pixel is left out (motion outside the frames, or valid all False)")
    d = np.abs((a[1:] - prev_a) - (r[1:] - prev_r)).mean(-1)
    return {"te": float(d[keep].mean()), "pixels": n, "left_out": int(keep.size - n), "compensated": motion is not None}


def _bilinear(frames, pos):
    """Each of `frames` [T, H, W, C] read at pos [T, H, W, 2] (x, y in pixel-centre units), and whether each
    position lies between four pixel centres."""
    _, h, w = pos.shape[:3]
    x, y = pos[..., 0], pos[..., 1]
    inside = (x >= 0) & (x <= w - 1) & (y >= 0) & (y <= h - 1)
    x0 = np.clip(np.floor(x), 0, max(w - 2, 0)).astype(np.int64)
    y0 = np.clip(np.floor(y), 0, max(h - 2, 0)).astype(np.int64)
    fx, fy = (np.clip(x - x0, 0, 1)[..., None], np.clip(y - y0, 0, 1)[..., None])
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    k = np.arange(pos.shape[0])[:, None, None]
    out = []
    for f in frames:
        top = f[k, y0, x0] * (1 - fx) + f[k, y0, x1] * fx
        bottom = f[k, y1, x0] * (1 - fx) + f[k, y1, x1] * fx
        out.append(top * (1 - fy) + bottom * fy)
    return out, inside


class NonFiniteError(ValueError):
    """An image or a score is NaN or infinite: nothing is scored from it (a study records the run as failed)."""


def _check(a, b):
    for name, x in (("image", a), ("reference", b)):
        bad = ~np.isfinite(np.asarray(x, np.float64))
        if bad.any():
            raise NonFiniteError(f"the {name} has {int(bad.sum())} non-finite values (NaN or Inf); it cannot be scored")
    sa, sb = np.shape(a), np.shape(b)
    if sa != sb:
        raise ValueError(f"images differ in shape: {sa} vs {sb}")
    if len(sa) != 3 or sa[-1] != 3:
        raise ValueError(f"expected [H, W, 3] images, got {sa}")
    if sa[0] <= 2 * _RADIUS or sa[1] <= 2 * _RADIUS:
        raise ValueError(f"images must be larger than 11 x 11 for SSIM, got {sa[0]} x {sa[1]}")
