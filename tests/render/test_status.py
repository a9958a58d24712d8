"""Status bits reach the image's status end to end: provoked in the BVH, they arrive in every method's result."""

from __future__ import annotations

import pytest

from jaxss.render import ShadeConfig, prepare, render_samples
from jaxss.sampling import grid_offsets
from jaxss.sampling.sas import SampleCache, SASConfig, render_sas
from jaxss.scene import get_scene
from jaxss.trace import Status, TraceConfig


@pytest.fixture(scope="module")
def shadows():
    # the shadow rays forced through the BVH (the reference path), whose traversal is bounded
    return prepare(get_scene("shadows"), 16, 16)


@pytest.mark.parametrize(
    "trace,bit",
    [
        (TraceConfig(max_steps=1, shadow_bvh=True), Status.STEP_LIMIT),
        (TraceConfig(stack_size=1, shadow_bvh=True), Status.STACK_OVERFLOW),
    ],
    ids=["step limit of 1", "stack of 1"],
)
def test_a_traversal_status_reaches_the_uniform_image(shadows, trace, bit):
    res = render_samples(shadows, grid_offsets(1), config=ShadeConfig(trace=trace), repeats=0)
    assert res.status & bit and bit.name.lower() in res.status_names
    clean = render_samples(shadows, grid_offsets(1), repeats=0)
    assert clean.status == 0  # the bit comes from the setting, not from the scene
    # the work beside the rays is counted: the bundles' ray-triangle tests, or the BVH query's slots
    assert clean.extra["lanes"]["shadow_tests"] > 0 and clean.extra["lanes"]["bvh_slots"] == 0
    assert res.extra["lanes"]["bvh_slots"] >= res.rays["shadow"] > 0 and res.extra["lanes"]["shadow_tests"] == 0


def test_a_traversal_status_reaches_sas_and_its_sample_cache(shadows):
    cfg = SASConfig(shade=ShadeConfig(trace=TraceConfig(max_steps=1, shadow_bvh=True)))
    res = render_sas(shadows, "both", 0.1, repeats=0, config=cfg)
    assert res.status & Status.STEP_LIMIT  # pass 1's and the refinement's shadow rays
    assert SampleCache(shadows, cfg).status & Status.STEP_LIMIT
