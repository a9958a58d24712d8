"""An independent check of the images: jaxss's references against Mitsuba 3 on the integrands both compute.

Coverage (each object a constant colour: Mitsuba's `aov` albedo over two-sided diffuse surfaces) and direct
light with shadows on Lambertian surfaces (Mitsuba's `direct` integrator, its lights pi times jaxss's), on
built-in scenes with point and directional lights, box filter, the same camera and pixel convention.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import require

from jaxss.metrics import ssim
from jaxss.render import display, prepare
from jaxss.sampling import render_jittered
from jaxss.scene import cross_check_scene, export_mitsuba, get_scene, mitsuba_dict

SIZE, SPP = 48, 256


@pytest.fixture(scope="module")
def scalar():
    mi = require("mitsuba")
    mi.set_variant("scalar_rgb")  # needs nothing beyond the wheel
    return mi


# shadows has a point and a directional light; fence adds thin wires to the coverage (every built-in scene, both
# integrands: experiments/crosscheck_mitsuba.py, whose output the README shows)
@pytest.mark.parametrize("name,integrand", [("fence", "coverage"), ("shadows", "coverage"), ("shadows", "direct")])
def test_jaxss_and_mitsuba_agree_on_the_integrands_both_compute(scalar, name, integrand, tmp_path):
    scene = cross_check_scene(get_scene(name), integrand)
    ours = render_jittered(prepare(scene, SIZE, SIZE), spp=SPP, seed=3, repeats=0)
    theirs = np.asarray(scalar.render(scalar.load_dict(mitsuba_dict(scene, SIZE, SIZE, integrand, SPP, tmp_path))))
    theirs = np.asarray(display(theirs[..., :3].astype(np.float32)))
    s = ssim(ours.image, theirs)
    assert s >= 0.995, f"{name} {integrand}: SSIM {s:.4f} between jaxss and Mitsuba 3"
    assert abs(float(ours.image.mean()) - float(theirs.mean())) < 0.01  # and no overall scale or offset


def test_export_writes_a_scene_mitsuba_loads(scalar, tmp_path):
    xml = export_mitsuba(get_scene("shadows"), tmp_path / "out", 16, 12, "direct", 4)
    scene = scalar.load_file(str(xml))
    assert np.asarray(scalar.render(scene)).shape[:2] == (12, 16)
    assert len(list((tmp_path / "out" / "meshes").glob("*.ply"))) == len(get_scene("shadows").objects)
