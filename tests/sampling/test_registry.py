"""The method registry: every method declares its parameters, rejects unknown ones, and returns one result type."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jaxss.render import RenderResult, prepare
from jaxss.sampling import BUILTIN_METHODS, METHODS, ROLES, Param, ParamError, get_method, render_method
from jaxss.sampling.sas import COLOR_MEASURES, TESTS, VARIANTS, SampleCache, SASSetting
from jaxss.scene import get_scene


@pytest.fixture(scope="module")
def fence16():
    return prepare(get_scene("fence"), 16, 16)  # the command-line tests' size: their programs are reused


def test_every_method_declares_its_parameters_with_defaults_that_pass_its_own_schema():
    assert set(BUILTIN_METHODS) <= set(METHODS)
    for name, m in METHODS.items():
        assert m.name == name and m.doc and m.params and m.role in ROLES
        if m.role == "uniform":  # a curve runs along its cost parameter, at values its schema takes
            assert m.cost in m.param_names and all(m.param(m.cost).parse(v) == v for v in m.curve)
        assert len(set(m.param_names)) == len(m.param_names)
        defaults = m.parse({})
        assert list(defaults) == list(m.param_names)
        for p in m.params:
            assert p.doc
            if p.default is None:
                assert p.nullable
            else:
                assert p.parse(p.default) == p.default
            rec = p.record()
            assert rec["name"] == p.name and rec["type"] == p.kind.__name__
    sas = get_method("sas")
    assert sas.param("variant").choices == tuple(VARIANTS)
    assert sas.param("measure").choices == tuple(COLOR_MEASURES)
    assert sas.param("tests").choices == TESTS


@pytest.mark.parametrize(
    "name,params,needle",
    [
        ("grid", {"sp": 4}, "sp: unknown parameter of method 'grid' (known: spp)"),
        ("grid", {"spp": 3}, "spp: the grid needs a perfect square"),
        ("grid", {"spp": 81}, "spp: must be <= 64"),
        ("grid", {"spp": 4.0}, "spp: expected an integer"),
        ("grid", {"spp": True}, "spp: expected an integer"),
        ("grid", {"seed": 1}, "seed: unknown parameter of method 'grid'"),
        ("jittered", {"spp": 2000}, "spp: must be <= 1024"),
        (
            "sas",
            {"variant": "nope"},
            "variant: unknown value 'nope' (known: geometry, color, both, features, footprint, coverage, "
            "features_coverage, coverage_shadows)",
        ),
        ("sas", {"levels": 3}, "levels: unknown value 3 (known: 1, 2)"),
        ("sas", {"footprint": -1.0}, "footprint: must be >= 0"),
        ("filtered", {"spp": 5}, "spp: the grid needs a perfect square"),
        ("sas", {"tau": -0.1}, "tau: must be >= 0"),
        ("sas", {"tau": float("nan")}, "tau: must be finite"),
        ("sas", {"measure": "hsv"}, "measure: unknown value 'hsv'"),
        ("sas", {"normal_angle_deg": 181}, "normal_angle_deg: must be <= 180"),
        ("sas", {"tests": ["geometry", "colour"]}, "tests: unknown value 'colour'"),
        ("sas", {"tests": "geometry"}, "tests: expected a list of strings"),
        ("sas", {"jitter": 1}, "jitter: expected true or false"),
        ("sas", {"taus": 0.1}, "taus: unknown parameter of method 'sas'"),
        ("nope", {}, "method: unknown method 'nope' (known: grid, jittered, filtered, sas)"),
    ],
)
def test_bad_parameters_are_errors_that_name_them(fence16, name, params, needle):
    with pytest.raises(ParamError) as info:
        render_method(fence16, name, repeats=0, **params)
    assert needle in str(info.value)
    assert str(info.value).startswith(info.value.param + ": ")


def test_a_check_and_a_nullable_parameter():
    p = Param("n", int, 2, "an even count", low=0, check=lambda v: None if v % 2 == 0 else f"must be even, got {v}")
    assert p.parse(4) == 4
    with pytest.raises(ParamError, match="n: must be even, got 3"):
        p.parse(3)
    with pytest.raises(ParamError, match="None is not allowed"):
        p.parse(None)
    q = Param("x", float, None, "optional", nullable=True)
    assert q.parse(None) is None and q.parse(2) == 2.0 and isinstance(q.parse(2), float)


def test_a_list_parameter_parses_each_value_by_its_entry():
    seeds = Param("seeds", list, (0,), "seeds", each=Param("seed", int, 0, "a seed", low=0))
    assert seeds.parse((1, 2)) == [1, 2] and seeds.record()["each"]["name"] == "seed"
    for bad, needle in (([], "expected a non-empty list"), ("1", "expected a non-empty list"), ([1, -1], ">= 0")):
        with pytest.raises(ParamError, match=f"seeds: .*{needle}"):
            seeds.parse(bad)


def test_every_method_and_the_sample_cache_return_one_result_type(fence16):
    results = {
        "grid": render_method(fence16, "grid", spp=4, repeats=1),
        "jittered": render_method(fence16, "jittered", spp=4, seed=3, repeats=1),
        "sas": render_method(fence16, "sas", variant="both", tau=0.1, repeats=1),
    }
    cache = SampleCache(fence16)
    results["cache"] = cache.render(SASSetting("both", 0.1))
    for key, r in results.items():
        assert type(r) is RenderResult, key
        assert r.image.shape == (16, 16, 3) and r.linear.shape == (16, 16, 3) and r.density.shape == (16, 16)
        assert r.rays["primary"] == int(r.density.sum()) and r.rays_per_pixel == pytest.approx(r.density.mean())
        assert r.status_names == [] and r.method["name"] == ("sas" if key == "cache" else key)
    assert results["jittered"].method == {"name": "jittered", "spp": 4, "seed": 3}
    for key in ("grid", "jittered", "sas"):  # timed results carry times; the blended one says it has none
        r = results[key]
        assert r.run_seconds > 0 and r.compile_seconds >= 0 and len(r.run_seconds_all) == 1
        assert r.rays["total"] == sum(r.rays[k] for k in ("primary", "shadow", "reflection", "refraction"))
    c, s = results["cache"], results["sas"]
    assert c.run_seconds is None and c.compile_seconds is None and c.extra["quality_from"] == "sample_cache"
    assert np.array_equal(c.image, s.image) and np.array_equal(c.flags, s.flags)
    assert {k: c.method[k] for k in ("variant", "tau", "measure", "tests")} == {
        k: s.method[k] for k in ("variant", "tau", "measure", "tests")
    }
    assert results["grid"].flags is None and s.flags.shape == (16, 16, 4)


def test_no_timed_frame_means_no_frame_time(fence16):
    for name in ("grid", "sas"):
        r = render_method(fence16, name, repeats=0)
        assert math.isnan(r.run_seconds) and r.run_seconds_all == []
        assert r.compile_seconds > 0  # the warm-up frame's time is compile time, not a frame time


def test_a_parameter_that_contradicts_the_static_config_is_an_error(fence16):
    from jaxss.sampling.sas import SASConfig, render_sas

    with pytest.raises(ParamError, match="seed: 3 contradicts config.seed = 7"):
        render_sas(fence16, SASSetting(jitter=True, seed=3), config=SASConfig(jitter=True, seed=7), repeats=0)
    with pytest.raises(ParamError, match="measure: 'luminance' contradicts config.measure = 'delta_e2000'"):
        render_sas(fence16, SASSetting(measure="luminance"), config=SASConfig(measure="delta_e2000"), repeats=0)
