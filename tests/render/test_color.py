"""The device sRGB transfer functions agree with colour-science."""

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


def test_display_clips_out_of_range_values():
    img = np.asarray(display(jnp.asarray([[-1.0, 0.5, 7.0]])))
    assert img[0, 0] == 0.0 and abs(img[0, 2] - 1.0) < 1e-6
    assert np.all(to_uint8(img) == to_uint8(np.clip(img, 0, 1)))
    assert to_uint8(np.array([0.0, 1.0, 0.5])).tolist() == [0, 255, 128]


def test_host_and_device_run_one_srgb_formula():
    x = np.linspace(0.0, 1.0, 4097)
    host = srgb_to_linear(x)  # NumPy, float64 (scene images are decoded this way)
    assert host.dtype == np.float64
    dev = np.asarray(srgb_to_linear(jnp.asarray(x, jnp.float32), jnp), np.float64)
    np.testing.assert_allclose(dev, host, atol=2e-6)
    np.testing.assert_allclose(linear_to_srgb(host), x, atol=1e-12)  # the two directions invert each other
