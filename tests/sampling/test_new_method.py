"""A sampling method defined here, outside the package, registered at run time: the README's recipe, followed.

The toy is rotated-grid supersampling (`rgss`: four samples on a 2 x 2 grid turned by `angle_deg` about the
pixel centre). It is taken through `render_method`, `jaxss render`, a smoke sweep and `jaxss report` with no
other change to jaxss. At angle 0 it is the 4-spp grid, sample for sample: an independent answer.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from jaxss.cli import main
from jaxss.render import prepare, render_samples, sample_frames
from jaxss.sampling import (
    BUILTIN_METHODS,
    METHODS,
    Method,
    Param,
    ParamError,
    register_method,
    render_method,
    unregister_method,
    warm_frames,
)
from jaxss.scene import get_scene

# --- the method, as a researcher writes it (the README's "Where new things go") ---

RGSS_PARAMS = (
    Param("angle_deg", float, 26.565, "rotation of the 2 x 2 grid about the pixel centre, degrees", low=0.0, high=90.0),
)


def rgss_offsets(angle_deg: float) -> np.ndarray:
    """The four sub-pixel positions [4, 2]: the 4-spp grid's, turned by `angle_deg` about the pixel centre."""
    a = np.radians(angle_deg)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    grid = np.array([[-0.25, -0.25], [0.25, -0.25], [-0.25, 0.25], [0.25, 0.25]])
    return (0.5 + grid @ rot.T).astype(np.float32)


def render_rgss(prep, repeats: int = 5, angle_deg: float = 26.565):
    r = render_samples(prep, rgss_offsets(angle_deg), repeats=repeats)
    return dataclasses.replace(r, method={"name": "rgss", "angle_deg": angle_deg})


def rgss_frames(prep, angle_deg: float = 26.565):
    return warm_frames(sample_frames(prep, rgss_offsets(angle_deg)))


RGSS = Method("rgss", render_rgss, RGSS_PARAMS, "rotated-grid supersampling, 4 spp", rgss_frames, role="baseline")

# --- the tests ---


@pytest.fixture
def rgss():
    register_method(RGSS)
    try:
        yield RGSS
    finally:
        unregister_method("rgss")
    assert "rgss" not in METHODS


@pytest.fixture(scope="module")
def fence32():
    return prepare(get_scene("fence"), 32, 32)  # the smoke paper study's scene and size: its programs serve here


def test_a_registered_method_renders_through_the_registry(rgss, fence32):
    r = render_method(fence32, "rgss", repeats=1, angle_deg=0)  # an int for a float: parsed to 0.0
    grid = render_method(fence32, "grid", repeats=0, spp=4)
    assert r.method == {"name": "rgss", "angle_deg": 0.0} and r.run_seconds > 0
    assert np.array_equal(r.linear, grid.linear) and r.rays == grid.rays  # at angle 0: the 4-spp grid exactly
    turned = render_method(fence32, "rgss", repeats=0, angle_deg=30)
    assert not np.array_equal(turned.linear, grid.linear) and turned.rays == grid.rays
    with pytest.raises(ParamError, match="angle_deg: must be <= 90"):
        render_method(fence32, "rgss", angle_deg=120)
    with pytest.raises(ParamError, match="spp: unknown parameter of method 'rgss' \\(known: angle_deg\\)"):
        render_method(fence32, "rgss", spp=16)
    frame = rgss.frames(fence32, **rgss.parse({"angle_deg": 30.0}))  # compiled and run once before it returns
    assert frame() is not None
    assert rgss.label({"method": "rgss", "angle_deg": 30.0}) == "rgss [angle_deg 30]"
    assert rgss.label({"method": "rgss", "angle_deg": 26.565}) == "rgss"


def test_the_registry_guards_its_names():
    with pytest.raises(ParamError, match="built-in"):
        register_method(dataclasses.replace(METHODS["grid"], doc="another grid"))
    register_method(RGSS)
    try:
        with pytest.raises(ParamError, match="registered already"):
            register_method(RGSS)
        assert register_method(RGSS, replace=True) is RGSS
    finally:
        unregister_method("rgss")
    for name in BUILTIN_METHODS:
        with pytest.raises(ParamError, match="built-in"):
            unregister_method(name)
    with pytest.raises(ParamError, match="role: method 'x': unknown role 'curve'"):
        Method("x", render_rgss, RGSS_PARAMS, "x", rgss_frames, role="curve")
    with pytest.raises(ParamError, match="needs a cost parameter"):
        Method("x", render_rgss, RGSS_PARAMS, "x", rgss_frames, role="uniform")
    with pytest.raises(ParamError, match="'out' is reserved"):  # jaxss render's own option
        Method("x", render_rgss, (Param("out", str, "a", "a clash"),), "x", rgss_frames)


def test_the_command_line_takes_its_options_from_the_schema(rgss, tmp_path, capsys):
    out = tmp_path / "rgss.png"
    argv = ["render", "fence", "--method", "rgss", "--width", "32", "--height", "32"]
    assert main([*argv, "--angle-deg", "30", "--out", str(out)]) == 0
    rec = json.loads(out.with_suffix(".json").read_text())
    assert rec["method"] == {"name": "rgss", "angle_deg": 30.0} and rec.get("maps") is None
    assert "rgss [angle_deg 30] | 4.00 rays/pixel" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rgss.json", "rgss.npz", "rgss.png"]
    # an option the method does not take is an error naming its own, before anything is rendered or written
    bad = tmp_path / "bad.png"
    assert main([*argv, "--spp", "16", "--out", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "jaxss: error: --spp: method 'rgss' takes no such option (its options: --angle-deg)"
    assert main([*argv, "--angle-deg", "91", "--out", str(bad)]) == 2
    assert "--angle-deg: must be <= 90" in capsys.readouterr().err
    assert main([*argv, "--rays-per-pixel", "2", "--out", str(bad)]) == 2
    assert "--rays-per-pixel: method 'rgss' takes no budget (methods that do: sas)" in capsys.readouterr().err
    assert not bad.exists() and not list(tmp_path.glob("bad*"))


def test_a_render_that_fails_after_writing_leaves_nothing_behind(rgss, tmp_path, monkeypatch):
    import jaxss.cli._commands as commands

    def broken(*args, **kwargs):
        raise RuntimeError("the record could not be written")

    monkeypatch.setattr(commands, "write_render_report", broken)
    out = tmp_path / "rgss.png"
    argv = ["render", "fence", "--method", "rgss", "--width", "32", "--height", "32", "--out", str(out)]
    with pytest.raises(RuntimeError, match="could not be written"):
        main(argv)
    assert list(tmp_path.iterdir()) == []  # the PNG and the NPZ written before the failure are gone


STUDY = """
name = "toy"
[fixed]
width = 32
height = 32
repeats = 1
ref_spp = 4
[study]
scenes = ["fence"]
[[study.methods]]
name = "grid"
spp = [1, 4, 16]
[[study.methods]]
name = "rgss"
angle_deg = [0.0, 26.565]
[smoke]
spp = [1, 4]
angle_deg = [10]
"""


def test_a_registered_method_sweeps_and_reports_like_a_built_in(rgss, tmp_path, monkeypatch, capsys):
    from jaxss.study import expand, load_config, read_rows, run_hash, sweep
    from jaxss.study._plots import _series, plot_error_time

    monkeypatch.setenv("JAXSS_CACHE", str(tmp_path / "cache"))
    cfg = tmp_path / "toy.toml"
    cfg.write_text(STUDY)
    # the smoke value 10 is normalised by the schema: 10 and 10.0 are one setting, hashed once
    runs = expand(load_config(cfg), smoke=True)
    (float_cfg := tmp_path / "toy_float.toml").write_text(STUDY.replace("angle_deg = [10]", "angle_deg = [10.0]"))
    assert [run_hash(r) for r in runs] == [run_hash(r) for r in expand(load_config(float_cfg), smoke=True)]
    toy = [r for r in runs if r["method"] == "rgss"]
    assert len(toy) == 1 and toy[0]["angle_deg"] == 10.0 and isinstance(toy[0]["angle_deg"], float)
    results = sweep(cfg, tmp_path / "out", smoke=True, progress=False)
    rows = read_rows(results)[0]
    assert sorted((r["run"]["method"], r["run"].get("spp"), r["run"].get("angle_deg")) for r in rows) == [
        ("grid", 1, None),
        ("grid", 4, None),
        ("rgss", None, 10.0),
    ]
    row = next(r for r in rows if r["run"]["method"] == "rgss")
    assert row["method_meta"] == {"role": "baseline", "cost": None} and row["rays_per_pixel"] == 4.0
    assert np.isfinite(row["ssim"]) and row["maps"] == []
    # its own series in the plots, its own front, its own rows in the report's tables
    assert [name for name, _, _ in _series(rows)] == ["grid (uniform)", "rgss [angle_deg 10]"]
    legend = [t.get_text() for t in plot_error_time(rows, "toy").axes[0].get_legend().get_texts()]
    assert legend == ["grid: front", "rgss: front"]
    capsys.readouterr()
    assert main(["report", str(tmp_path / "out")]) == 0
    report = (tmp_path / "out" / "report" / "report.md").read_text()
    assert "| rgss [angle_deg 10] | 4.00 |" in report and "| grid 4 spp | 4.00 |" in report
    # a report from a process that lacks the method reads its role from the rows
    unregister_method("rgss")
    try:
        assert main(["report", str(tmp_path / "out")]) == 0
        again = (tmp_path / "out" / "report" / "report.md").read_text()
        assert "| rgss [angle_deg 10] | 4.00 |" in again
    finally:
        register_method(RGSS)


def test_smoke_replaces_any_parameter_of_the_studys_methods_and_names_what_it_may_hold(rgss, tmp_path):
    from jaxss.study import ConfigError, expand, load_config

    unswept = STUDY.replace("angle_deg = [0.0, 26.565]\n", "").replace("angle_deg = [10]", "angle_deg = [5]")
    (cfg := tmp_path / "unswept.toml").write_text(unswept)
    assert [r["angle_deg"] for r in expand(load_config(cfg), smoke=True) if r["method"] == "rgss"] == [5.0]
    assert all("angle_deg" not in r for r in expand(load_config(cfg)) if r["method"] == "rgss")  # its default
    (bad := tmp_path / "bad.toml").write_text(STUDY + "tau = [0.1]\n")  # no method of this study takes tau
    with pytest.raises(ConfigError, match=r"bad.toml: smoke.tau: unknown key: .*\(known: .*angle_deg.*spp"):
        load_config(bad)
    (bad := tmp_path / "bad2.toml").write_text(STUDY.replace("angle_deg = [10]", "angle_deg = [100]"))
    with pytest.raises(ConfigError, match="smoke.angle_deg: must be <= 90"):
        load_config(bad)


def _toy(name, role, cost=None, curve=()):
    params = (Param("k", int, 1, "samples", low=1),) if cost else RGSS_PARAMS
    return Method(name, render_rgss, params, f"a toy {role}", rgss_frames, role=role, cost=cost, curve=curve)


def test_a_registered_uniform_method_makes_a_curve_and_an_adaptive_one_is_set_against_the_baselines(tmp_path):
    """Rows alone (no rendering): the roles decide curves, headline candidates, matches and plot series."""
    from jaxss.study import annotate, cheapest_matches, default_rows, headline, scene_curves
    from jaxss.study._plots import _series

    def row(method, ssim, secs, rpp, **run):
        run = {"method": method, "scene": "fence", "width": 32, "height": 32, **run}
        return {"run": run, "ssim": ssim, "run_seconds": secs, "rays_per_pixel": rpp, "status": []}

    uni, ada = _toy("toyuni", "uniform", cost="k", curve=(1, 4)), _toy("toyada", "adaptive")
    register_method(uni)
    register_method(ada)
    try:
        grid = [row("grid", 1 - e, t, s, spp=s) for s, e, t in ((1, 1e-2, 0.1), (16, 1e-3, 1.0))]
        toyuni = [row("toyuni", 1 - e, t, k, k=k) for k, e, t in ((1, 2e-2, 0.1), (4, 1e-3, 0.4))]
        sas = row("sas", 1 - 1.05e-3, 0.5, 3.0, variant="both", tau=0.1)
        toyada = row("toyada", 1 - 1.0e-3, 0.2, 2.0, angle_deg=10.0)
        rows = grid + toyuni + [sas, toyada]
        assert [c.method for c in scene_curves(rows)] == ["grid", "toyuni"]
        annotate(rows)
        assert toyada["equal_quality"]["equivalent_spp"]["toyuni"][0] == pytest.approx(4.0)
        assert toyada["equal_quality"]["best"] == "toyuni"  # 0.4 s on its curve against the grid's 1.0 s
        h = headline(rows, 1.1, 16)
        assert h["adaptive"] is toyada and h["baseline"] is toyuni[1]  # the cheapest of each role that matches
        m = cheapest_matches(rows)
        assert m["variants"] == {"SAS both": sas, "toyada [angle_deg 10]": toyada} and m["best"] is toyada
        names = [n for n, _, _ in _series(rows)]
        assert names == ["grid (uniform)", "toyuni (uniform)", "SAS both", "toyada [angle_deg 10]"]
        assert [label for label, _ in default_rows(rows)] == ["SAS both (the paper)"]
        # the report: a column of equivalent values per curve, each method its rows and its front
        from jaxss.study import write_report

        (tmp_path / "results.jsonl").write_text(
            "".join(json.dumps({"hash": str(i), **r}) + "\n" for i, r in enumerate(rows))
        )
        report = write_report(tmp_path).read_text()
        assert "| grid-equivalent spp | toyuni-equivalent k |" in report and "| toyuni-eq. k |" in report
        assert "| toyuni 4 k | 4.00 |" in report and "| toyada [angle_deg 10] | 2.00 |" in report
        assert "The `toyada` front in time" in report and "The `sas` front in time" in report
    finally:
        unregister_method("toyuni")
        unregister_method("toyada")


PLUGIN = """
import dataclasses
import numpy as np
from jaxss.render import render_samples, sample_frames
from jaxss.sampling import Method, Param, register_method, warm_frames

OFFSETS = np.array([[0.25, 0.25], [0.75, 0.25], [0.25, 0.75], [0.75, 0.75]], np.float32)

def render(prep, repeats=5, scale=1.0):
    r = render_samples(prep, 0.5 + scale * (OFFSETS - 0.5), repeats=repeats)
    return dataclasses.replace(r, method={"name": "plugged", "scale": scale})

def frames(prep, scale=1.0):
    return warm_frames(sample_frames(prep, 0.5 + scale * (OFFSETS - 0.5)))

register_method(Method("plugged", render, (Param("scale", float, 1.0, "grid scale", low=0.0, high=1.0),),
                       "a 2 x 2 grid scaled about the centre", frames))
"""


def test_the_command_line_loads_the_methods_that_jaxss_methods_names(tmp_path, monkeypatch, capsys):
    import jaxss.sampling._plugins as registry

    plugin = tmp_path / "plugin.py"
    plugin.write_text(PLUGIN)
    monkeypatch.setattr(registry, "_LOADED", {})  # this process has imported none of them yet
    monkeypatch.setenv("JAXSS_METHODS", str(plugin))
    out = tmp_path / "plugged.png"
    argv = ["render", "fence", "--method", "plugged", "--scale", "1", "--width", "32", "--height", "32"]
    try:
        assert main([*argv, "--out", str(out)]) == 0
        assert json.loads(out.with_suffix(".json").read_text())["method"] == {"name": "plugged", "scale": 1.0}
        assert registry.loaded_methods() == ("plugged",)
    finally:
        unregister_method("plugged")
    monkeypatch.setenv("JAXSS_METHODS", str(tmp_path / "missing.py"))
    monkeypatch.setattr(registry, "_LOADED", {})
    capsys.readouterr()
    assert main(["render", "--list"]) == 2
    assert capsys.readouterr().err.startswith("jaxss: error: JAXSS_METHODS: cannot import")
