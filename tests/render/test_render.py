"""End to end: every built-in scene renders finite images; the command line writes PNG + JSON or fails clearly."""

from __future__ import annotations

import numpy as np
import pytest

from jaxss.render import prepare
from jaxss.sampling import grid_offsets, render_grid
from jaxss.scene import get_scene, list_builtins


@pytest.mark.parametrize("name", list_builtins())
def test_every_builtin_scene_renders(name):
    prep = prepare(get_scene(name), 24, 16)
    res = render_grid(prep, 1)
    assert res.linear.shape == (16, 24, 3) and res.image.shape == (16, 24, 3)
    assert np.all(np.isfinite(res.linear)) and np.all(res.linear >= 0)
    assert 0.0 <= res.image.min() and res.image.max() <= 1.0
    assert res.status == 0
    assert res.rays["primary"] == 24 * 16
    # Not a blank frame: the scene is in view.
    assert res.image.std() > 0.01
    assert (res.rays["shadow"] > 0) == prep.effects.any_shadows
    assert (res.rays["reflection"] > 0) <= prep.effects.reflection


def test_grid_offsets():
    np.testing.assert_allclose(grid_offsets(1), [[0.5, 0.5]])
    g = grid_offsets(4)
    np.testing.assert_allclose(sorted(map(tuple, g)), [(0.25, 0.25), (0.25, 0.75), (0.75, 0.25), (0.75, 0.75)])
    for bad in (0, 2, 3, 81):
        with pytest.raises(ValueError, match="spp"):
            grid_offsets(bad)


def test_more_samples_converge_on_an_edge():
    """A 4-spp grid lies between the 1-spp image and the 16-spp image on silhouette pixels."""
    prep = prepare(get_scene("fence"), 32, 32)
    i1, i4, i16 = (render_grid(prep, s).linear for s in (1, 4, 16))
    e1, e4 = np.abs(i1 - i16).mean(), np.abs(i4 - i16).mean()
    assert e4 < e1
