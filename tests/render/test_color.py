"""The device sRGB transfer functions agree with colour-science; 8-bit quantisation rounds half up, exactly."""

import math
from fractions import Fraction

import colour
import jax.numpy as jnp
import numpy as np

from jaxss.render import display, to_uint8
from jaxss.scene import linear_to_srgb, srgb_to_linear


def test_srgb_encoding_matches_colour_science():
    x = np.concatenate([np.linspace(0, 1, 2001), np.random.default_rng(0).uniform(0, 1, 5000), [0.0031308]])
    ours = np.asarray(linear_to_srgb(jnp.asarray(x, jnp.float32), jnp), np.float64)
    ref = colour.models.eotf_inverse_sRGB(x)
    np.testing.assert_allclose(ours, ref, atol=2e-6)
    back = np.asarray(srgb_to_linear(jnp.asarray(ref, jnp.float32), jnp), np.float64)
    np.testing.assert_allclose(back, colour.models.eotf_sRGB(ref), atol=2e-6)


def _round_half_up_exactly(v: float) -> int:
    """floor(255 v + 1/2) in exact rational arithmetic, clipped to [0, 255]."""
    if math.isinf(v):
        return 255 if v > 0 else 0
    return min(255, max(0, math.floor(Fraction(v) * 255 + Fraction(1, 2))))


def test_display_clips_out_of_range_values():
    x = np.array([[-1.0, 0.5, 7.0]])
    img = np.asarray(display(jnp.asarray(x, jnp.float32)))
    assert img[0, 0] == 0.0 and abs(img[0, 2] - 1.0) < 1e-6
    ref = 255.0 * colour.models.eotf_inverse_sRGB(np.clip(x, 0.0, 1.0))  # 0, 187.52, 255
    assert np.all(np.abs(ref - np.floor(ref) - 0.5) > 0.01)  # far from a rounding boundary at float32 precision
    assert to_uint8(img).tolist() == np.floor(ref + 0.5).astype(int).tolist() == [[0, 188, 255]]


def test_to_uint8_rounds_half_up_like_exact_arithmetic():
    k = np.arange(255)
    half = ((k + 0.5) / 255).astype(np.float32)  # the float32 values nearest the half-way points
    below, above = np.nextafter(half, np.float32(-1)), np.nextafter(half, np.float32(2))
    # display images are float32: their products with 255 are exact in float64, so exact rounding is the answer
    rng = np.random.default_rng(0)
    out_of_range = [-1.0, -1e-30, -0.0, 1.0 + 2**-23, 1.5, 7.0, 1e30, np.inf, -np.inf]
    x = np.concatenate(
        [(np.arange(256) / 255).astype(np.float32), half, below, above, rng.uniform(-0.1, 1.1, 2000)]
    ).astype(np.float32)
    x = np.concatenate([x, np.array(out_of_range, np.float32)])
    ref = np.array([_round_half_up_exactly(float(v)) for v in x])
    got = to_uint8(x)
    assert got.dtype == np.uint8 and got.shape == x.shape
    np.testing.assert_array_equal(got, ref)
    # the neighbours straddle each half-way point: one rounds down to k, the other up to k + 1
    np.testing.assert_array_equal(to_uint8(below), k)
    np.testing.assert_array_equal(to_uint8(above), k + 1)
    assert to_uint8(np.array(out_of_range)).tolist() == [0, 0, 0, 255, 255, 255, 255, 255, 0]
    # float64 values whose product with 255 is exactly half-way round up (round-half-to-even would give k for
    # even k)
    ties = (k + 0.5) / 255
    assert np.all(ties * 255.0 == k + 0.5)
    np.testing.assert_array_equal(to_uint8(ties), k + 1)
    assert not np.array_equal(np.round(ties * 255.0), k + 1)
    # any shape: [2, 3, 3] in, [2, 3, 3] out, element by element
    img = rng.uniform(-0.5, 1.5, (2, 3, 3)).astype(np.float32)
    np.testing.assert_array_equal(to_uint8(img), np.vectorize(lambda v: _round_half_up_exactly(float(v)))(img))


def test_host_and_device_run_one_srgb_formula():
    x = np.linspace(0.0, 1.0, 4097)
    host = srgb_to_linear(x)  # NumPy, float64 (scene images are decoded this way)
    assert host.dtype == np.float64
    dev = np.asarray(srgb_to_linear(jnp.asarray(x, jnp.float32), jnp), np.float64)
    np.testing.assert_allclose(dev, host, atol=2e-6)
    np.testing.assert_allclose(linear_to_srgb(host), x, atol=1e-12)  # the two directions invert each other
