"""SAS: exactness at the extremes, the geometry test against an independent NumPy rule, ray accounting,
compaction overflow, determinism and no retracing across thresholds."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from jaxss import scene as primitives
from jaxss.render import prepare
from jaxss.sampling import ParamError, hash_uniform, hash_uniform_device, render_grid, render_jittered
from jaxss.sampling.sas import (
    COLOR_MEASURES,
    SAS_PARAMS,
    TESTS,
    SampleCache,
    SASConfig,
    SASSetting,
    compact,
    enabled_mask,
    flag_quadrants,
    pass1,
    render_sas,
)
from jaxss.scene import Camera, Material, Object, Scene, get_scene

W = H = 24  # the command-line tests' and the `measures` smoke study's size: they share programs


@pytest.fixture(scope="module")
def shadows_prep():
    return prepare(get_scene("shadows"), W, H)


def two_objects():
    """A red box in front of a grey plane, unlit: an ObjectID boundary and nothing else."""
    v, f, _, _ = primitives.plane((20.0, 20.0))
    plane = Object(
        "wall",
        primitives.apply_transform(primitives.transform_matrix(rotate_deg=(90, 0, 0)), v)[0],
        f,
        Material("unlit", color=(0.5, 0.5, 0.5)),
    )
    bv, bf, _, _ = primitives.box((1.3, 0.9, 0.5))
    box = Object("box", bv + [0.17, 0.05, 1.0], bf, Material("unlit", color=(0.5, 0.5, 0.5)))
    cam = Camera(position=(0, 0, 6), look_at=(0, 0, 0), fov_deg=30)
    return Scene("two", cam, (plane, box), (), background=(0.5, 0.5, 0.5))


def expected_geometry_flags(obj):
    """Quadrant (sx, sy) of (x, y) fails when (x+sx, y), (x, y+sy) or (x+sx, y+sy) inside the image differs."""
    h, w = obj.shape
    out = np.zeros((h, w, 4), bool)
    for y in range(h):
        for x in range(w):
            for q, (sx, sy) in enumerate(((-1, -1), (1, -1), (-1, 1), (1, 1))):
                for nx, ny in ((x + sx, y), (x, y + sy), (x + sx, y + sy)):
                    if 0 <= nx < w and 0 <= ny < h and obj[ny, nx] != obj[y, x]:
                        out[y, x, q] = True
    return out


@pytest.mark.slow  # five programs
def test_all_flagged_is_the_16_spp_grid_and_none_flagged_the_1_spp_grid(shadows_prep):
    g16 = render_grid(shadows_prep, 16)
    g1 = render_grid(shadows_prep, 1)
    all_f = render_sas(shadows_prep, flags_override=np.ones((H, W, 4), bool), repeats=0)
    none_f = render_sas(shadows_prep, flags_override=np.zeros((H, W, 4), bool), repeats=0)
    np.testing.assert_allclose(all_f.linear, g16.linear, atol=1e-6)
    # To rounding, not bit for bit: SAS pass 1 and the grid are different programs, and which products XLA fuses
    # into multiply-adds there depends on the CPU (on an AVX-512 machine 20 of 1,728 values differ by 1 ulp).
    np.testing.assert_allclose(none_f.linear, g1.linear, rtol=0, atol=1e-6)
    np.testing.assert_allclose(none_f.image, g1.image, rtol=0, atol=1e-6)  # the display encoding too
    assert all_f.rays["primary"] == g16.rays["primary"] + g1.rays["primary"] == 17 * W * H
    assert all_f.rays["shadow"] == g16.rays["shadow"] + g1.rays["shadow"]
    assert none_f.rays_per_pixel == 1.0 and all_f.rays_per_pixel == 17.0


def test_geometry_test_flags_exactly_the_quadrants_at_the_objectid_boundary():
    prep = prepare(two_objects(), 40, 30)
    p1 = pass1(prep)
    obj = np.asarray(p1.obj)
    assert len(np.unique(obj)) == 2  # the box and the wall; nothing else varies
    flags, tests = flag_quadrants(p1, jnp.float32(0.0), jnp.float32(-1.0), jnp.asarray(enabled_mask("geometry")))
    np.testing.assert_array_equal(np.asarray(flags), expected_geometry_flags(obj))
    # the colour test sees no difference at all (same colour everywhere), even with tau = 0
    flags_c, _ = flag_quadrants(p1, jnp.float32(0.0), jnp.float32(-1.0), jnp.asarray(enabled_mask("color")))
    assert not np.asarray(flags_c).any()


def test_rays_counted_equal_the_flagged_quadrants_and_the_rays_traced(shadows_prep):
    r = render_sas(shadows_prep, SASSetting("features"), repeats=0)
    flags = r.maps["flags"]
    n = int(flags.sum())
    assert 0 < n < flags.size
    assert r.rays_per_pixel == pytest.approx(1 + 4 * n / (W * H))
    np.testing.assert_array_equal(r.density, 1 + 4 * flags.sum(-1))
    # The compaction lists each flagged quadrant exactly once, densely, with its tile, in tile order: 4 rays
    # each are what refinement traces.
    comp = compact(shadows_prep, jnp.asarray(flags))
    q, qt = np.asarray(comp.quads), np.asarray(comp.quad_tile)
    assert np.all(q[n:] == -1) and np.all(qt[n:] == -1) and np.all(q[:n] >= 0)
    q, qt = q[:n], qt[:n]
    assert len(q) == len(np.unique(q)) == n == int(comp.n_flagged)
    assert int(comp.n_blocks) == -(-n // 16)
    np.testing.assert_array_equal(np.sort(q), np.flatnonzero(flags.reshape(-1)))
    px = (q // 4) % W
    py = (q // 4) // W
    np.testing.assert_array_equal(qt, (py // 8) * (W // 8) + px // 8)
    assert np.all(np.diff(qt) >= 0)
    assert r.maps["tests"].shape == (len(TESTS), H, W, 4)
    np.testing.assert_array_equal(r.maps["tests"].any(axis=0), flags)


def test_refinement_in_chunks_of_one_block_gives_the_same_frame(shadows_prep):
    """The loop over chunks of blocks (and so blocks that straddle tiles) changes the work's layout, not the image."""
    small = SASConfig(refine_blocks=1)
    a = render_sas(shadows_prep, SASSetting("both"), config=small, repeats=0)
    b = render_sas(shadows_prep, SASSetting("both"), repeats=0)
    assert a.extra["refine_iterations"] > b.extra["refine_iterations"] >= 1
    assert a.extra["refine_iterations"] == -(-a.extra["flagged_quadrants"] // 16)
    assert b.extra["refine_lanes"] >= 4 * b.extra["flagged_quadrants"]
    # programs of other shapes vectorise the shading differently: the last bit of a colour may differ
    np.testing.assert_allclose(a.linear, b.linear, rtol=1e-6, atol=1e-7)
    assert a.rays == b.rays and a.status == b.status == 0


def test_same_seed_same_image_and_jitter_matches_the_jittered_sampler(shadows_prep):
    jit7 = SASSetting("both", jitter=True, seed=7)
    a = render_sas(shadows_prep, jit7, repeats=0)
    b = render_sas(shadows_prep, jit7, repeats=0)
    assert np.array_equal(a.image, b.image)
    from jaxss.sampling.sas._refine import _refine

    programs = _refine._cache_size()
    c = render_sas(shadows_prep, SASSetting("both", jitter=True, seed=8), repeats=0)
    assert not np.array_equal(a.image, c.image)
    assert _refine._cache_size() == programs  # the seed is traced: another seed compiles nothing
    _assert_cached_blend_equals(SampleCache(shadows_prep, jit7.config()).render(jit7), a)  # jittered samples cache too
    # All quadrants flagged with jitter = the 16-spp jittered sampler with the same seed, sample for sample.
    full = render_sas(shadows_prep, jit7, flags_override=np.ones((H, W, 4), bool), repeats=0)
    jit16 = render_jittered(shadows_prep, spp=16, seed=7, repeats=0)
    np.testing.assert_allclose(full.linear, jit16.linear, atol=1e-6)
    px = np.arange(1000, dtype=np.uint32)
    idx = np.arange(1000, dtype=np.uint32) % 16
    np.testing.assert_array_equal(
        np.asarray(hash_uniform_device(7, jnp.asarray(px), jnp.asarray(idx), 1)), hash_uniform(7, px, idx, 1)
    )


def _assert_cached_blend_equals(cached, real):
    assert np.array_equal(cached.flags, real.maps["flags"])
    assert np.array_equal(cached.linear, real.linear) and np.array_equal(cached.image, real.image)
    assert cached.rays_per_pixel == real.rays_per_pixel and np.array_equal(cached.density, real.density)


def test_thresholds_and_variants_do_not_retrace_and_cached_sweeps_equal_real_runs(shadows_prep):
    cache = SampleCache(shadows_prep)  # pass 1 and all sixteen samples, traced once
    _assert_cached_blend_equals(
        cache.render(SASSetting("both", 0.1)), render_sas(shadows_prep, SASSetting("both", 0.1), repeats=0)
    )
    size = flag_quadrants._cache_size()
    for tau in (0.05, 0.3):
        for variant in ("geometry", "color", "features"):
            real = render_sas(shadows_prep, SASSetting(variant, tau), repeats=0)
            # the sweep's cheap image of this setting is the real adaptive run's image, bit for bit
            _assert_cached_blend_equals(cache.render(SASSetting(variant, tau)), real)
    assert flag_quadrants._cache_size() == size
    # a larger tau never flags more quadrants (the colour test is monotone in tau)
    counts = [
        render_sas(shadows_prep, SASSetting("color", t), repeats=0).extra["flagged_quadrants"] for t in (0.02, 0.1, 0.4)
    ]
    assert counts[0] >= counts[1] >= counts[2]


def test_bad_parameters_are_clear_errors(shadows_prep):
    with pytest.raises(ParamError, match="variant"):
        SASSetting("nope")
    with pytest.raises(ParamError, match="tau"):
        SASSetting("both", tau=-0.1)
    with pytest.raises(ParamError, match="colour"):
        SASSetting.parse({"colour": 0.1})  # an unknown name, not swallowed
    with pytest.raises(ValueError, match="measure"):
        SASConfig(measure="hsv")


def test_a_setting_is_one_parsed_record_of_the_schema():
    s = SASSetting.parse({"variant": "features", "measure": "luminance", "tests": ["color", "footprint"], "seed": 3})
    assert [f.name for f in dataclasses.fields(SASSetting)] == [p.name for p in SAS_PARAMS]
    assert s == SASSetting("features", None, "luminance", tests=("color", "footprint"), seed=3)
    assert s.tau == COLOR_MEASURES["luminance"].default_tau and isinstance(SASSetting(tau=1).tau, float)
    assert list(s.enabled) == [t in ("color", "footprint") for t in TESTS]
    assert s.normal_cos == pytest.approx(np.cos(np.radians(30.0)))
    assert s.config() == SASConfig(measure="luminance", seed=3)
    assert s.config(SASConfig(refine_blocks=2)) == SASConfig(measure="luminance", seed=3, refine_blocks=2)
    assert s.method_record() == {
        "name": "sas",
        "variant": "features",
        "tau": s.tau,
        "measure": "luminance",
        "normal_angle_deg": 30.0,
        "tests": ["color", "footprint"],
        "jitter": False,
        "seed": 3,
        "levels": 1,
        "footprint": 1.0,
    }
    assert "footprint" not in SASSetting("features").method_record()


def test_budget_mode_finds_the_smallest_threshold_within_the_budget(shadows_prep):
    from jaxss.sampling.sas import budget_threshold

    top = budget_threshold(shadows_prep, 17.0, SASSetting("both"))  # everything fits: tau = 0
    assert top.tau == 0.0 and top.reachable
    target = 0.5 * (top.floor + top.rays_per_pixel)
    assert top.floor < target < top.rays_per_pixel
    b = budget_threshold(shadows_prep, target, SASSetting("both"))
    assert b.reachable and b.rays_per_pixel <= target and b.tau > 0
    # the real adaptive run at that threshold traces what the budget counted
    r = render_sas(shadows_prep, SASSetting("both", b.tau), repeats=0)
    assert r.rays_per_pixel == pytest.approx(b.rays_per_pixel)
    # and a slightly smaller threshold would exceed the budget
    r_lo = render_sas(shadows_prep, SASSetting("both", b.tau * 0.98), repeats=0)
    assert r_lo.rays_per_pixel > target
    # below the floor set by the geometry test, the budget is unreachable and says so
    low = budget_threshold(shadows_prep, 0.5 * (1.0 + top.floor), SASSetting("both"))
    assert not low.reachable and low.floor == top.floor
    with pytest.raises(ValueError, match="rays_per_pixel"):
        budget_threshold(shadows_prep, 0.5)


def block_counter(prep):
    """Flagged refinement blocks of the `both` variant at a threshold, counted from pass 1 here."""
    p1 = pass1(prep)
    en = jnp.asarray(enabled_mask("both"))

    def blocks(tau):
        f, _ = flag_quadrants(p1, jnp.float32(tau), jnp.float32(np.cos(np.radians(30))), en)
        return int(compact(prep, f).n_blocks)

    return blocks


def check_time_search(b, budget, blocks):
    """The time-budget search's answer follows from the runs it recorded: it starts at the largest threshold,
    stops at the first guess that fits, and answers with the smallest measured threshold within the budget."""
    hi = COLOR_MEASURES["max_channel"].tau_max
    assert b.runs[0].tau == hi
    assert [r.blocks for r in b.runs] == [blocks(r.tau) for r in b.runs]
    assert len({r.tau for r in b.runs}) == len(b.runs)  # no threshold measured twice
    assert all(r.seconds > 0 for r in b.runs)
    if b.runs[0].seconds > budget:  # the floor runs over: nothing else is tried
        assert not b.reachable and len(b.runs) == 1 and (b.tau, b.seconds) == (hi, b.runs[0].seconds)
        return
    best = min((r for r in b.runs if r.seconds <= budget), key=lambda r: r.tau)
    assert b.reachable and (b.tau, b.seconds) == (best.tau, best.seconds) and b.seconds <= budget
    assert all(r.seconds > budget for r in b.runs[2:-1])  # the fitted guesses before the last ran over
    assert np.isfinite(b.predicted_seconds)


def test_time_budget_finds_the_smallest_threshold_whose_run_fits(shadows_prep):
    from jaxss.sampling.sas import budget_threshold_time

    blocks = block_counter(shadows_prep)

    def timer(tau):  # a frame time that is exactly linear in the blocks, so the fitted line is exact
        return 0.01 + 0.001 * blocks(tau)

    floor, top = timer(1.0), timer(0.0)
    budget = 0.5 * (floor + top)
    b = budget_threshold_time(shadows_prep, budget, SASSetting("both"), timer=timer)
    check_time_search(b, budget, blocks)
    assert b.reachable and b.seconds <= budget and b.seconds == timer(b.tau)
    assert 0.0 < b.tau < 1.0  # the budget binds: neither extreme is the answer
    assert timer(b.tau * 0.98) > budget  # a slightly smaller threshold runs over
    assert all(r.seconds == 0.01 + 0.001 * r.blocks for r in b.runs)  # every reported time came from the timer
    low = budget_threshold_time(shadows_prep, 0.5 * floor, SASSetting("both"), timer=timer)
    assert not low.reachable
    check_time_search(low, 0.5 * floor, blocks)
    with pytest.raises(ValueError, match="seconds_per_frame"):
        budget_threshold_time(shadows_prep, 0.0)


@pytest.mark.slow(seconds=20)
def test_time_budget_with_real_runs():
    """Real frames against a budget above every frame and one below every frame.

    Each answer is checked against the runs its search recorded (`check_time_search`), which holds whatever the
    machine's noise. A budget between the cheapest and the dearest frame is searched with a deterministic cost
    model in the test above (real frames at this size differ by less than a shared CPU's drift between runs, so
    whether such a budget binds would be up to the machine, not the code).
    """
    from jaxss.sampling.sas import budget_threshold_time

    prep = prepare(get_scene("shadows"), 64, 48)  # the size of tests/render/test_render.py
    blocks = block_counter(prep)
    # 1 s is ten times a frame's cost at any threshold: tau = 0 fits, is measured and chosen
    loose = budget_threshold_time(prep, 1.0, SASSetting("both"), repeats=5)
    check_time_search(loose, 1.0, blocks)
    assert loose.reachable and loose.tau == 0.0 and len(loose.runs) == 3 and loose.runs[-1].tau == 0.0
    assert loose.runs[0].blocks < loose.runs[-1].blocks  # the floor flags fewer blocks than tau = 0
    # 0.1 ms is far below any frame: unreachable after the one run at the floor
    tight = budget_threshold_time(prep, 1e-4, SASSetting("both"), repeats=1)
    check_time_search(tight, 1e-4, blocks)
    assert not tight.reachable and len(tight.runs) == 1
