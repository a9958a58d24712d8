"""The temporal error (`jaxss.metrics.temporal_error`): zero for images that change as their references do,
blind to a constant bias, zero after motion compensation for a pure translation, and equal to a per-pixel loop."""

from __future__ import annotations

import numpy as np
import pytest

from jaxss.metrics import NonFiniteError, temporal_error


def frames(t=4, h=12, w=16, seed=0):
    return np.random.default_rng(seed).uniform(0.1, 0.9, (t, h, w, 3))


def test_zero_for_the_reference_itself_and_blind_to_a_constant_bias():
    r = frames()
    assert temporal_error(r, r)["te"] == 0.0
    noisy = r + np.random.default_rng(1).normal(0, 0.05, r.shape)
    te = temporal_error(noisy, r)
    assert te["te"] > 0.01 and te["pixels"] == 3 * 12 * 16 and te["left_out"] == 0
    assert temporal_error(noisy + 0.03, r)["te"] == pytest.approx(te["te"], abs=1e-12)
    # a static error (the same in every frame) does not flicker
    static = r + np.random.default_rng(2).normal(0, 0.05, r.shape[1:])
    assert temporal_error(static, r)["te"] == pytest.approx(0.0, abs=1e-12)


def shift(img, dx, dy):
    """img moved by (dx, dy) whole pixels, edges repeated."""
    h, w = img.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w]
    return img[np.clip(ys - dy, 0, h - 1), np.clip(xs - dx, 0, w - 1)]


def test_motion_compensation_makes_a_pure_translation_zero():
    base = frames(1, 20, 24)[0]
    noise = np.random.default_rng(3).normal(0, 0.05, base.shape)
    dx, dy = 2, 1
    r = np.stack([shift(base, dx * t, dy * t) for t in range(4)])
    i = np.stack([shift(base + noise, dx * t, dy * t) for t in range(4)])  # the same error, carried along
    h, w = base.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w]
    prev = np.stack([xs + 0.5 - dx, ys + 0.5 - dy], -1).astype(np.float64)
    motion = np.broadcast_to(prev, (4, h, w, 2))
    plain, comp = temporal_error(i, r), temporal_error(i, r, motion=motion)
    assert plain["te"] > 0.01 and not plain["compensated"]
    assert comp["compensated"] and comp["te"] == pytest.approx(0.0, abs=1e-12)
    assert comp["left_out"] == 3 * (dx * h + dy * w - dx * dy)  # pixels that came in from outside the frame
    # a linear ramp moved by a fraction of a pixel: bilinear reading is exact for it
    ramp = (xs * 0.02 + ys * 0.01)[..., None] * np.ones(3)
    seq = np.stack([ramp + 0.3 * 0.02 * t for t in range(3)])  # moved left by 0.3 px per frame
    sub = np.broadcast_to(np.stack([xs + 0.5 + 0.3, ys + 0.5], -1), (3, h, w, 2))
    bias = seq + 0.01 * np.sin(xs)[None, ..., None]  # a fixed pattern in the image: it does not move with it
    still = np.zeros_like(seq)  # against still references, the moving ramp is all change, and the warp removes it
    assert temporal_error(seq, still)["te"] == pytest.approx(0.006)
    assert temporal_error(seq, still, motion=sub)["te"] == pytest.approx(0.0, abs=1e-12)
    assert temporal_error(bias, seq, motion=sub)["te"] > 1e-4


def test_equals_a_per_pixel_loop_with_motion_and_disocclusions():
    t, h, w = 3, 7, 9
    i, r = frames(t, h, w, 4), frames(t, h, w, 5)
    rng = np.random.default_rng(6)
    motion = rng.uniform(-1.0, w + 1.0, (t, h, w, 2))
    motion[..., 1] = rng.uniform(-1.0, h + 1.0, (t, h, w))
    valid = rng.uniform(size=(t, h, w)) > 0.2
    got = temporal_error(i, r, motion=motion, valid=valid)

    def read(f, u, v):  # bilinear at (u, v) in pixel coordinates (centres at +0.5), or None outside the centres
        x, y = u - 0.5, v - 0.5
        if not (0 <= x <= w - 1 and 0 <= y <= h - 1):
            return None
        x0, y0 = min(int(np.floor(x)), w - 2), min(int(np.floor(y)), h - 2)
        fx, fy = x - x0, y - y0
        return (
            f[y0, x0] * (1 - fx) * (1 - fy)
            + f[y0, x0 + 1] * fx * (1 - fy)
            + f[y0 + 1, x0] * (1 - fx) * fy
            + f[y0 + 1, x0 + 1] * fx * fy
        )

    terms = []
    for k in range(1, t):
        for y in range(h):
            for x in range(w):
                pa, pr = read(i[k - 1], *motion[k, y, x]), read(r[k - 1], *motion[k, y, x])
                if pa is None or not valid[k, y, x]:
                    continue
                terms.append(np.abs((i[k, y, x] - pa) - (r[k, y, x] - pr)).mean())
    assert got["pixels"] == len(terms) > 0 and got["left_out"] == (t - 1) * h * w - len(terms)
    assert got["te"] == pytest.approx(np.mean(terms), rel=1e-12)


def test_bad_input_is_named():
    r = frames(3, 12, 16)
    with pytest.raises(ValueError, match="differ in shape"):
        temporal_error(r[:2], r)
    with pytest.raises(ValueError, match="T >= 2"):
        temporal_error(r[:1], r[:1])
    bad = r.copy()
    bad[1, 2, 3, 0] = np.nan
    with pytest.raises(NonFiniteError, match="images have 1 non-finite"):
        temporal_error(bad, r)
    with pytest.raises(ValueError, match="motion: expected"):
        temporal_error(r, r, motion=np.zeros((3, 12, 16)))
    # a NaN position is an error where it is read, and ignored where it is not (frame 0, pixels left out)
    ys, xs = np.mgrid[0:12, 0:16]
    motion = np.broadcast_to(np.stack([xs + 0.5, ys + 0.5], -1), (3, 12, 16, 2)).copy()
    motion[0] = np.nan
    motion[2, 4, 5] = np.nan
    with pytest.raises(NonFiniteError, match="motion has 1 non-finite"):
        temporal_error(r, r, motion=motion)
    valid = np.ones((3, 12, 16), bool)
    valid[2, 4, 5] = False
    out = temporal_error(r, r, motion=motion, valid=valid)
    assert out["te"] == 0.0 and out["left_out"] == 1
    with pytest.raises(ValueError, match="every pixel is left out"):
        temporal_error(r, r, valid=np.zeros((3, 12, 16), bool))
