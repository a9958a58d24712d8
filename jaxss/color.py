"""Colour conversions used on the device: the sRGB transfer function and display encoding.

SPEC section 1: shading is linear RGB; the display image is clip(linear, 0, 1) encoded with the sRGB transfer
function (IEC 61966-2-1). colour-science is the reference these are tested against.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np


def linear_to_srgb(x):
    """sRGB encoding (OETF) of linear values in [0, 1]; input is clipped to [0, 1] first."""
    x = jnp.clip(x, 0.0, 1.0)
    lo = 12.92 * x
    hi = 1.055 * jnp.power(jnp.maximum(x, 0.0031308), 1.0 / 2.4) - 0.055
    return jnp.where(x <= 0.0031308, lo, hi)


def srgb_to_linear(v):
    """Inverse of `linear_to_srgb` on [0, 1]."""
    v = jnp.clip(v, 0.0, 1.0)
    return jnp.where(v <= 0.04045, v / 12.92, jnp.power((jnp.maximum(v, 0.04045) + 0.055) / 1.055, 2.4))


def display(linear):
    """The display image of a linear-RGB image: clip to [0, 1], then sRGB-encode."""
    return linear_to_srgb(linear)


def to_uint8(display_image) -> np.ndarray:
    """Quantise a display image in [0, 1] to 8 bits (round half up)."""
    return np.clip(np.floor(np.asarray(display_image, np.float64) * 255.0 + 0.5), 0, 255).astype(np.uint8)
