"""Colour difference measures for the SAS colour test (Test II), in JAX: one record per measure, one registry.

Each measure takes two display colours (sRGB-encoded, in [0, 1], [..., 3]) and returns a non-negative
difference; a quadrant fails the test when the difference exceeds the threshold tau of that measure. Each
`ColorMeasure` record holds the function, its default threshold and its largest useful threshold (above which
the test flags nothing more: the upper end of the budget searches).

- `max_channel` (default, our choice): the largest per-channel absolute difference of the display colours.
- `luminance`: luminance contrast |Y1 - Y2| / (Y1 + Y2), Y the CIE luminance of the linear colours (Rec. 709
  primaries, D65); the denominator is floored at `LUMINANCE_FLOOR`, so black against black is 0, not 0/0.
- `delta_e2000`: CIEDE2000 between the CIELAB (D65) values of the colours (Sharma, Wu, Dalal 2005).

colour-science is the reference in the tests.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jaxss.scene import srgb_to_linear

LUMINANCE_FLOOR = 1e-4
# sRGB (IEC 61966-2-1) linear RGB -> CIE XYZ, D65.
_RGB_TO_XYZ = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]], dtype=np.float64)
# Reference white: CIE D65 from its chromaticity (0.3127, 0.3290), as colour-science does.
_WHITE = np.array([0.3127 / 0.3290, 1.0, (1.0 - 0.3127 - 0.3290) / 0.3290])


def _xyz(display):
    lin = srgb_to_linear(display, jnp)
    m = jnp.asarray(_RGB_TO_XYZ, lin.dtype)
    return jnp.einsum("ij,...j->...i", m, lin)


def luminance(display):
    """CIE luminance Y of display colours, from their linear RGB (Rec. 709 primaries, D65).

    Args:
        display: [..., 3] display colours (sRGB-encoded, in [0, 1]).

    Returns:
        [...] Y, 0 for black and 1 for white.
    """
    return _xyz(display)[..., 1]


def lab(display):
    """CIELAB (D65 white) of display colours.

    Args:
        display: [..., 3] display colours (sRGB-encoded, in [0, 1]), a floating-point array.

    Returns:
        [..., 3] (L*, a*, b*), L* in [0, 100] for colours in gamut.
    """
    xyz = _xyz(display) / jnp.asarray(_WHITE, display.dtype)
    e = (6.0 / 29.0) ** 3
    k = 1.0 / (3.0 * (6.0 / 29.0) ** 2)
    f = jnp.where(xyz > e, jnp.cbrt(jnp.maximum(xyz, e)), k * xyz + 4.0 / 29.0)
    return jnp.stack(
        [116.0 * f[..., 1] - 16.0, 500.0 * (f[..., 0] - f[..., 1]), 200.0 * (f[..., 1] - f[..., 2])], axis=-1
    )


def _safe_atan2(y, x):
    both0 = (y == 0) & (x == 0)
    return jnp.where(both0, 0.0, jnp.arctan2(jnp.where(both0, 0.0, y), jnp.where(both0, 1.0, x)))


def _safe_sqrt(x):
    pos = x > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)


def delta_e2000_lab(lab1, lab2):
    """CIEDE2000 colour difference of CIELAB values (kL = kC = kH = 1), NaN-free (Sharma, Wu, Dalal 2005).

    Args:
        lab1: [..., 3] CIELAB values (L*, a*, b*).
        lab2: [..., 3] CIELAB values, broadcast against `lab1`.

    Returns:
        [...] Delta E 2000 >= 0 (0 for equal colours, also at zero chroma).
    """
    l1, a1, b1 = lab1[..., 0], lab1[..., 1], lab1[..., 2]
    l2, a2, b2 = lab2[..., 0], lab2[..., 1], lab2[..., 2]
    c1 = _safe_sqrt(a1 * a1 + b1 * b1)
    c2 = _safe_sqrt(a2 * a2 + b2 * b2)
    cm = 0.5 * (c1 + c2)
    cm7 = cm**7
    g = 0.5 * (1.0 - _safe_sqrt(cm7 / (cm7 + 25.0**7)))
    a1p, a2p = (1.0 + g) * a1, (1.0 + g) * a2
    c1p = _safe_sqrt(a1p * a1p + b1 * b1)
    c2p = _safe_sqrt(a2p * a2p + b2 * b2)
    h1p = jnp.mod(jnp.degrees(_safe_atan2(b1, a1p)), 360.0)
    h2p = jnp.mod(jnp.degrees(_safe_atan2(b2, a2p)), 360.0)
    dlp = l2 - l1
    dcp = c2p - c1p
    zero = (c1p * c2p) == 0
    dh = h2p - h1p
    dh = jnp.where(dh > 180.0, dh - 360.0, jnp.where(dh < -180.0, dh + 360.0, dh))
    dh = jnp.where(zero, 0.0, dh)
    dhp = 2.0 * _safe_sqrt(c1p * c2p) * jnp.sin(jnp.radians(dh) / 2.0)
    lpm = 0.5 * (l1 + l2)
    cpm = 0.5 * (c1p + c2p)
    hsum = h1p + h2p
    hpm = jnp.where(
        zero,
        hsum,
        jnp.where(
            jnp.abs(h1p - h2p) <= 180.0, 0.5 * hsum, jnp.where(hsum < 360.0, 0.5 * hsum + 180.0, 0.5 * hsum - 180.0)
        ),
    )
    t = (
        1.0
        - 0.17 * jnp.cos(jnp.radians(hpm - 30.0))
        + 0.24 * jnp.cos(jnp.radians(2.0 * hpm))
        + 0.32 * jnp.cos(jnp.radians(3.0 * hpm + 6.0))
        - 0.20 * jnp.cos(jnp.radians(4.0 * hpm - 63.0))
    )
    d_theta = 30.0 * jnp.exp(-(((hpm - 275.0) / 25.0) ** 2))
    cpm7 = cpm**7
    rc = 2.0 * _safe_sqrt(cpm7 / (cpm7 + 25.0**7))
    lpm50 = (lpm - 50.0) ** 2
    sl = 1.0 + 0.015 * lpm50 / _safe_sqrt(20.0 + lpm50)
    sc = 1.0 + 0.045 * cpm
    sh = 1.0 + 0.015 * cpm * t
    rt = -jnp.sin(jnp.radians(2.0 * d_theta)) * rc
    tl, tc, th = dlp / sl, dcp / sc, dhp / sh
    return _safe_sqrt(tl * tl + tc * tc + th * th + rt * tc * th)


def max_channel(c1, c2):
    """The largest per-channel absolute difference of display colours (the default measure).

    Args:
        c1: [..., 3] display colours (sRGB-encoded, in [0, 1]).
        c2: [..., 3] display colours, broadcast against `c1`.

    Returns:
        [...] max_k |c1_k - c2_k|, in [0, 1].
    """
    return jnp.max(jnp.abs(c1 - c2), axis=-1)


def luminance_contrast(c1, c2):
    """Luminance contrast |Y1 - Y2| / max(Y1 + Y2, `LUMINANCE_FLOOR`) of display colours (Y from `luminance`).

    Args:
        c1: [..., 3] display colours (sRGB-encoded, in [0, 1]).
        c2: [..., 3] display colours, broadcast against `c1`.

    Returns:
        [...] contrast in [0, 1]; black against black is 0, not 0/0.
    """
    y1, y2 = luminance(c1), luminance(c2)
    return jnp.abs(y1 - y2) / jnp.maximum(y1 + y2, LUMINANCE_FLOOR)


def delta_e2000(c1, c2):
    """CIEDE2000 between the CIELAB (D65) values of display colours (`lab`, then `delta_e2000_lab`).

    Args:
        c1: [..., 3] display colours (sRGB-encoded, in [0, 1]).
        c2: [..., 3] display colours, broadcast against `c1`.

    Returns:
        [...] Delta E 2000 >= 0.
    """
    return delta_e2000_lab(lab(c1), lab(c2))


class ColorMeasure(NamedTuple):
    """One colour measure of the colour test.

    Attributes:
        name: its registry name.
        fn: (display colours [..., 3], display colours [..., 3]) -> differences [...] >= 0.
        default_tau: the threshold used when none is given.
        tau_max: the largest useful threshold: at or above it the colour test flags nothing.
    """

    name: str
    fn: Callable
    default_tau: float
    tau_max: float


COLOR_MEASURES: dict[str, ColorMeasure] = {
    m.name: m
    for m in (
        ColorMeasure("max_channel", max_channel, 0.1, 1.0),
        ColorMeasure("luminance", luminance_contrast, 0.1, 1.0),
        ColorMeasure("delta_e2000", delta_e2000, 5.0, 150.0),
    )
}
