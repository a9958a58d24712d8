"""The colour measures of the SAS colour test against colour-science, black and near-black included."""

from __future__ import annotations

import colour
import jax.numpy as jnp
import numpy as np

from jaxss.sampling.sas import COLOR_MEASURES, delta_e2000, lab, luminance, luminance_contrast, max_channel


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
    for m in COLOR_MEASURES.values():
        fn = m.fn
        v = np.asarray(fn(black, black))
        assert np.all(v == 0)
        assert np.all(np.isfinite(np.asarray(fn(black, near)))) and np.all(np.asarray(fn(black, near)) >= 0)


def test_each_measure_is_one_record_and_its_largest_threshold_flags_nothing():
    a, b = _colours(2000, 6), _colours(2000, 7)
    extremes = np.array([[0, 0, 0], [1, 1, 1], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 1, 1], [1, 0, 1], [1, 1, 0]])
    a = np.concatenate([a, np.repeat(extremes, 8, axis=0)])
    b = np.concatenate([b, np.tile(extremes, (8, 1))])  # every extreme against every other
    for name, m in COLOR_MEASURES.items():
        assert m.name == name and 0 < m.default_tau < m.tau_max
        d = np.asarray(m.fn(jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32)))
        assert np.all(np.isfinite(d)) and d.min() >= 0.0
        assert d.max() <= m.tau_max, f"{name}: a difference of {d.max()} exceeds tau_max {m.tau_max}"
        assert d.max() > m.default_tau  # the default threshold does flag something
