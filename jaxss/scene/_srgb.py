"""The sRGB transfer function (IEC 61966-2-1), one formula for the host and the device.

Scene images are decoded from 8-bit sRGB with `srgb_to_linear` (NumPy, on the host); display images are
encoded with `linear_to_srgb` (jax.numpy, inside jitted code). Both take the array module as `xp`, so the same
arithmetic runs in either place; colour-science is the reference in the tests. This module imports no JAX.
"""

from __future__ import annotations

import numpy as np

_LINEAR_KNEE = 0.0031308  # linear values at or below this are encoded linearly
_ENCODED_KNEE = 0.04045  # its encoded value (12.92 * 0.0031308, rounded as the standard does)


def linear_to_srgb(x, xp=np):
    """sRGB encoding (OETF) of linear values.

    Args:
        x: linear values, any shape; clipped to [0, 1] first.
        xp: the array module (`numpy` or `jax.numpy`).

    Returns:
        Encoded values in [0, 1], the shape of `x`.
    """
    x = xp.clip(x, 0.0, 1.0)
    lo = 12.92 * x
    hi = 1.055 * xp.power(xp.maximum(x, _LINEAR_KNEE), 1.0 / 2.4) - 0.055
    return xp.where(x <= _LINEAR_KNEE, lo, hi)


def srgb_to_linear(v, xp=np):
    """sRGB decoding (EOTF), the inverse of `linear_to_srgb` on [0, 1].

    Args:
        v: encoded values, any shape; clipped to [0, 1] first.
        xp: the array module (`numpy` or `jax.numpy`).

    Returns:
        Linear values in [0, 1], the shape of `v` (float64 for NumPy integer or float64 input).
    """
    if xp is np:
        v = np.asarray(v, np.float64)
    v = xp.clip(v, 0.0, 1.0)
    return xp.where(v <= _ENCODED_KNEE, v / 12.92, xp.power((xp.maximum(v, _ENCODED_KNEE) + 0.055) / 1.055, 2.4))
