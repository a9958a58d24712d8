"""Study configs: every config runs in smoke mode; sweeps resume and survive a cut-off results file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from jaxss.cli import main
from jaxss.study import ConfigError, expand, load_config, read_rows, run_hash, sweep

BASE = 'name = "x"\n[fixed]\n[study]\nscenes = ["fence"]\n[[study.methods]]\nname = "grid"\nspp = [1]\n'
SAS = 'name = "x"\n[fixed]\n[study]\nscenes = ["fence"]\n[[study.methods]]\nname = "sas"\n'
CONFIGS = sorted((Path(__file__).resolve().parents[2] / "experiments" / "configs").glob("*.toml"))


def test_there_are_configs_and_paper_covers_the_study():
    names = {p.stem for p in CONFIGS}
    assert "paper" in names
    cfg = load_config(CONFIGS[[p.stem for p in CONFIGS].index("paper")])
    runs = expand(cfg)
    from jaxss.scene import list_builtins

    assert {r["scene"] for r in runs} == set(list_builtins())
    sas = [r for r in runs if r["method"] == "sas"]
    assert {r["variant"] for r in sas} == {"geometry", "color", "both", "features"}
    assert len({r["tau"] for r in sas}) >= 10
    assert {r["spp"] for r in runs if r["method"] == "grid"} == {1, 4, 9, 16}
    assert {r["spp"] for r in runs if r["method"] == "jittered"} == {4, 9, 16}
    assert len({run_hash(r) for r in runs}) == len(runs)


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_every_config_runs_in_smoke_mode(path, tmp_path, monkeypatch):
    monkeypatch.setenv("JAXSS_CACHE", str(tmp_path / "cache"))
    cfg = load_config(path)
    runs = expand(cfg, smoke=True)
    results = sweep(path, tmp_path / "out", smoke=True, progress=False)
    rows, problems = read_rows(results)
    assert not problems and len(rows) == len(runs)
    for row in rows:
        assert {
            "commit",
            "device",
            "jax",
            "config_hash",
            "compile_seconds",
            "run_seconds",
            "ssim",
            "psnr",
        } <= row.keys()
        assert 0.0 < row["ssim"] <= 1.0 and row["rays_per_pixel"] >= 1.0
        assert (tmp_path / "out" / row["image"]).exists()
    if path.stem == "paper":
        # Interrupted mid-row: cut the last line in half. The rerun reports it, keeps the good rows and
        # runs only the lost one.
        text = results.read_text().splitlines(keepends=True)
        results.write_text("".join(text[:-1]) + text[-1][: len(text[-1]) // 2])
        before = {r["hash"]: r for r in read_rows(results)[0]}
        assert len(before) == len(runs) - 1
        results2 = sweep(path, tmp_path / "out", smoke=True, progress=False)
        rows2, problems2 = read_rows(results2)
        assert not problems2 and len(rows2) == len(runs)
        for h, r in before.items():  # finished runs were not redone
            assert next(x for x in rows2 if x["hash"] == h)["run_seconds"] == r["run_seconds"]


@pytest.mark.parametrize(
    "text,needle",
    [
        (
            BASE + "bogus = 1\n",
            "bogus: unknown key",
        ),
        (
            BASE.replace("[fixed]\n", "[fixed]\nwidth = -4\n"),
            "fixed.width",
        ),
        ('name = "x"\n[fixed]\n[study]\nscenes = ["nope"]\n[[study.methods]]\nname = "grid"\nspp = [1]\n', "nope"),
        ('name = "x"\n[fixed]\n[study]\nscenes = ["fence"]\n[[study.methods]]\nname = "sas"\ntau = [-0.1]\n', "tau"),
        ('name = "x"\n[fixed]\n[study]\nscenes = ["fence"]\n[[study.methods]]\nname = "magic"\n', "magic"),
        ("name = [", "not valid TOML"),
        # method keys and values are checked against the method's schema in the registry
        (SAS + "normal_angle_deg = [200]\n", "study.methods[0].normal_angle_deg: must be <= 180"),
        (SAS + 'variant = ["nope"]\n', "study.methods[0].variant: unknown value 'nope'"),
        (SAS + "seed = [1]\n", "seeds come from fixed.seeds"),
        (SAS + "jiter = [true]\n", "study.methods[0].jiter: unknown key for sas (known: name, variant, tau, measure"),
        (BASE.replace("spp = [1]", "spp = [3]"), "study.methods[0].spp: the grid needs a perfect square"),
        (BASE.replace("[fixed]\n", '[fixed]\nmeasure = "hsv"\n'), "fixed.measure: unknown value 'hsv'"),
        (BASE.replace("[fixed]\n", "[fixed]\nseeds = [1.5]\n"), "fixed.seeds: expected an integer"),
        (SAS + "tau = [0.1]\n[smoke]\ntau = [-1]\n", "smoke.tau: must be >= 0"),
        (BASE + "[smoke]\nspp = [5]\n", "smoke.spp: the grid needs a perfect square"),
    ],
)
def test_bad_configs_name_the_file_and_key(text, needle, tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match="bad.toml") as e:
        load_config(p)
    assert needle in str(e.value)
    assert main(["sweep", str(p), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err
    assert not (tmp_path / "out").exists()


def test_read_rows_reports_garbage_and_keeps_good_rows(tmp_path):
    p = tmp_path / "r.jsonl"
    good = {"hash": "a", "ssim": 0.9}
    p.write_text(json.dumps(good) + "\n" + "{not json\n" + '["a list"]\n' + json.dumps({"hash": "b"}) + "\n")
    rows, problems = read_rows(p)
    assert [r["hash"] for r in rows] == ["a", "b"]
    assert len(problems) == 2 and all("r.jsonl" in x for x in problems)


def test_studies_take_method_parameters_from_the_registry(tmp_path):
    from jaxss.sampling import METHODS
    from jaxss.study import method_keys

    assert method_keys("sas") == ["name"] + [k for k in METHODS["sas"].param_names if k != "seed"]
    assert method_keys("grid") == ["name", "spp"]
    p = tmp_path / "c.toml"
    p.write_text(SAS + 'variant = ["features"]\ntau = [0.1]\nnormal_angle_deg = [20, 40]\njitter = [true]\n')
    runs = expand(load_config(p))
    assert [(r["normal_angle_deg"], r["jitter"], r["seed"]) for r in runs] == [(20, True, 0), (40, True, 0)]
    p.write_text(SAS + 'tests = [["geometry"], ["geometry", "color"]]\ntau = [0.1, 0.2]\n')
    runs = expand(load_config(p))  # without the colour test the threshold plays no part: one run, not two
    assert sorted((tuple(r["tests"]), r["tau"]) for r in runs) == [
        (("geometry",), None),
        (("geometry", "color"), 0.1),
        (("geometry", "color"), 0.2),
    ]


def test_a_match_is_relative_to_the_grids_error():
    """A setting matches the 16-spp grid when its 1 - SSIM is at most 1.1x the grid's; the fastest match wins."""
    from jaxss.study import MATCH_RATIO, cheapest_matches, match_threshold

    def row(method, ssim, secs, **run):
        return {"run": {"method": method, **run}, "ssim": ssim, "run_seconds": secs}

    grid = row("grid", 0.999, 1.0, spp=16)  # error 1e-3: a match has error at most 1.1e-3
    assert MATCH_RATIO == 1.1 and match_threshold(0.999) == pytest.approx(0.9989)
    sas = [
        row("sas", 0.99885, 0.1, variant="color", tau=0.5),  # error 1.15e-3: no match, however fast
        row("sas", 0.99895, 0.3, variant="color", tau=0.2),  # error 1.05e-3: a match
        row("sas", 0.9995, 0.5, variant="color", tau=0.1),
        row("sas", 0.9980, 0.05, variant="geometry"),  # error 2e-3: within 0.005 SSIM, but twice the grid's
    ]
    m = cheapest_matches([grid, *sas])
    assert m["grid16"] is grid
    assert m["variants"]["color"] is sas[1] and m["variants"]["geometry"] is None
    assert m["best"] is sas[1]
    assert cheapest_matches([grid, *sas], ratio=2.5)["best"] is sas[3]  # configurable


def test_equivalent_spp_interpolates_the_uniform_curve_in_log_spp():
    from jaxss.study import equivalent_spp, uniform_curve

    def row(spp, ssim):
        return {"run": {"method": "grid", "spp": spp}, "ssim": ssim, "run_seconds": 1.0}

    curve = uniform_curve([row(16, 0.99), row(1, 0.9), row(4, 0.97), row(64, 0.995), row(4, 0.5)])
    np.testing.assert_allclose(curve[0], [1, 4, 16, 64])
    np.testing.assert_allclose(curve[1], [0.1, 0.03, 0.01, 0.005])  # 1 - SSIM; the first row of each spp
    assert equivalent_spp(0.03, curve) == (pytest.approx(4.0), "4.0")
    v, text = equivalent_spp(0.02, curve)  # halfway in error between 4 and 16 spp: sqrt(4 * 16) in log spp
    assert v == pytest.approx(8.0) and text == "8.0"
    assert equivalent_spp(0.2, curve) == (None, "< 1")
    assert equivalent_spp(0.001, curve) == (None, "> 64")
    assert equivalent_spp(curve[1][0], curve) == (1.0, "1")  # the curve's own first point
    assert equivalent_spp(0.01, ([], [])) == (None, "-")
