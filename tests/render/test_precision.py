"""float32 renders of every built-in scene agree with float64 renders of the same programs.

The render is the 1-spp grid (one ray per pixel centre, shaded with every effect the scene calls for) at the size of
`tests/render/test_render.py`, whose programs it reuses, with the centre rays' ObjectIDs.

The float64 side runs in a child process with `JAX_ENABLE_X64=1` (x64 is process-wide); `jaxss.trace.real_dtype`
makes every host-packed array float64 there, so the same jitted code runs in double precision.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from jaxss.render import prepare
from jaxss.sampling import centre_object_ids, render_grid
from jaxss.scene import get_scene, list_builtins

W, H = 64, 48
# Outside the band below, linear colours agree to this much (absolute, per channel; colours are ~0-1): float32
# shading is exact to ~1e-6 relative, and hit points, normals and texture coordinates to ~1e-6 of the scene.
TOLERANCE = 2e-3

CHILD = r"""
import json, sys
import jax
import numpy as np
from jaxss.scene import get_scene
from jaxss.render import prepare
from jaxss.sampling import centre_object_ids, render_grid
assert jax.config.jax_enable_x64
out = {}
for name in json.loads(sys.argv[1]):
    prep = prepare(get_scene(name), int(sys.argv[2]), int(sys.argv[3]))
    assert prep.dev.geom.tris.dtype == np.float64
    r = render_grid(prep, 1, repeats=0)
    assert r.linear.dtype == np.float64, r.linear.dtype
    out[name + ".linear"] = np.asarray(r.linear)
    out[name + ".obj"] = centre_object_ids(prep)
np.savez(sys.argv[4], **out)
"""


def _dilate(mask):
    """`mask` grown by one pixel in all eight directions (no wrap-around)."""
    p = np.pad(mask, 1)
    h, w = mask.shape
    return np.any([p[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w] for dy in (-1, 0, 1) for dx in (-1, 0, 1)], axis=0)


def _changes(a, threshold=0.0):
    """Pixels that differ from a 4-neighbour by more than `threshold` (both sides of every change)."""
    a = np.asarray(a, np.float64).reshape(a.shape[0], a.shape[1], -1)
    dy = np.abs(a[1:] - a[:-1]).max(axis=-1) > threshold
    dx = np.abs(a[:, 1:] - a[:, :-1]).max(axis=-1) > threshold
    out = np.zeros(a.shape[:2], bool)
    out[1:] |= dy
    out[:-1] |= dy
    out[:, 1:] |= dx
    out[:, :-1] |= dx
    return out


@pytest.fixture(scope="module")
def f64_passes(tmp_path_factory):
    path = tmp_path_factory.mktemp("f64") / "f64.npz"
    env = dict(os.environ, JAX_ENABLE_X64="1", JAX_PLATFORMS="cpu")
    subprocess.run(
        [sys.executable, "-c", CHILD, json.dumps(list_builtins()), str(W), str(H), str(path)],
        check=True,
        env=env,
        timeout=600,
    )
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.slow  # about two minutes here, mostly compiling every scene's float64 programs
@pytest.mark.parametrize("name", list_builtins())
def test_float32_render_agrees_with_float64(name, f64_passes):
    # Band: pixels next to an ObjectID change or next to a jump of more than 0.05 in the float64 image (shadow,
    # reflection, refraction and texture edges), where an edge may move by a fraction of a pixel between
    # precisions. Outside it, ObjectIDs are equal and colours agree within TOLERANCE.
    prep = prepare(get_scene(name), W, H)
    lin, obj = render_grid(prep, 1, repeats=0).linear, centre_object_ids(prep)  # every effect; the ObjectIDs
    assert lin.dtype == np.float32
    lin64, obj64 = f64_passes[name + ".linear"], f64_passes[name + ".obj"]
    band = _dilate(_changes(obj64) | _changes(lin64, 0.05))  # ObjectID changes and colour jumps
    # (the checker and texture scenes are more than half edges at this size; the rest are below 40%)
    assert band.mean() < 0.7, f"{name}: the band covers {band.mean():.0%} of the image"
    assert np.array_equal(obj[~band], obj64[~band]), f"{name}: {int((obj != obj64)[~band].sum())} ObjectIDs differ"
    assert np.all(np.isfinite(lin)) and np.all(np.isfinite(lin64))
    err = np.abs(lin.astype(np.float64) - lin64).max(axis=-1)
    assert err[~band].max() <= TOLERANCE, f"{name}: max colour difference {err[~band].max():.2e} outside the band"
