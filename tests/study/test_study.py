"""Study configs: every config runs in smoke mode; sweeps resume and survive a cut-off results file."""

from __future__ import annotations

import json
import os
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import require

from jaxss.cli import main
from jaxss.study import (
    FAILED,
    STALE,
    TIMER,
    ConfigError,
    RayOptions,
    expand,
    load_config,
    read_failures,
    read_rows,
    run_hash,
    sweep,
    write_report,
)

BASE = 'name = "x"\n[fixed]\n[study]\nscenes = ["fence"]\n[[study.methods]]\nname = "grid"\nspp = [1]\n'
SAS = 'name = "x"\n[fixed]\n[study]\nscenes = ["fence"]\n[[study.methods]]\nname = "sas"\n'
# the sweep configs (a config with a [motion] table is a motion study's: tests/study/test_motion.py runs it)
CONFIGS = [
    p
    for p in sorted((Path(__file__).resolve().parents[2] / "experiments" / "configs").glob("*.toml"))
    if "motion" not in tomllib.loads(p.read_text())
]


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
    for m in ("grid", "jittered"):  # the uniform curves, 1 to 64 spp
        assert {r["spp"] for r in runs if r["method"] == m} == {1, 4, 9, 16, 25, 36, 64}
    assert len({run_hash(r) for r in runs}) == len(runs)


# the paper study's smoke run, and its rerun, report and Ray sweep, take about a minute
SMOKE_RUNS = [pytest.param(p, marks=pytest.mark.slow(seconds=60)) if p.stem == "paper" else p for p in CONFIGS]


@pytest.mark.parametrize("path", SMOKE_RUNS, ids=[p.stem for p in CONFIGS])
def test_every_config_runs_in_smoke_mode(path, tmp_path, monkeypatch, capsys):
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
        # every row carries its equivalent spp along each uniform curve, and how it was timed
        eq = row["equal_quality"]["equivalent_spp"]
        assert set(eq) == {m for m in ("grid", "jittered") if any(r["run"]["method"] == m for r in rows)}
        assert row["timing"]["median"] == row["run_seconds"] and "binning" in row["stage_seconds"]
        if row["run"]["method"] == "grid":
            assert eq["grid"][0] == pytest.approx(row["run"]["spp"])  # a grid equals itself
    timings = json.loads((tmp_path / "out" / "timings.json").read_text())
    assert set(timings) == {f"{r['run']['scene']} {r['run']['width']}x{r['run']['height']}" for r in rows}
    for entry in timings.values():  # the headline pairs, timed again interleaved, 5 frames each
        assert set(entry["settings"]) == set(entry["hashes"])
        for t in entry["settings"].values():
            assert len(t["seconds"]) == 5 and t["low"] <= t["median"] <= t["high"] and "interleaved" in t["how"]
    if path.stem == "paper":
        # `jaxss report` prints, per scene, SAS's equivalent spp at its default and the ratios at the grids' quality
        capsys.readouterr()
        assert main(["report", str(tmp_path / "out")]) == 0
        printed = capsys.readouterr().out
        assert printed.startswith("## Summary") and "grid-equivalent spp" in printed
        for spp in (9, 16):
            assert f"| fence | 32x32 | grid {spp} spp |" in printed
        report = (tmp_path / "out" / "report" / "report.md").read_text()
        assert "![error against time: each method's front](fence_32x32_fronts.png)" in report
        assert (tmp_path / "out" / "report" / "fence_32x32_fronts.png").exists()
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
        # The same study on a local Ray instance with 2 workers gives the same rows (every field but times and
        # hosts), and a worker that dies loses nothing (`tests/study/test_cluster.py` has the helpers).
        check_ray_sweep(path, tmp_path, {r["hash"]: r for r in rows2})
        assert "Status: every run answered every ray exactly" in report  # fence: no glass, nothing dropped
        # Rows of older code or settings (another hash), and an older copy of a current row listed first: a
        # rerun keeps exactly the current rows (the latest of a repeated hash) and moves the others aside.
        current = read_rows(results)[0]
        old = {**current[0], "hash": "0123456789abcdef", "ssim": 0.5}
        older_copy = {**current[1], "ssim": 0.25}
        results.write_text(json.dumps(older_copy) + "\n" + json.dumps(old) + "\n" + results.read_text())
        capsys.readouterr()
        sweep(path, tmp_path / "out", smoke=True, progress=False)
        assert "moved 2 row(s)" in capsys.readouterr().err
        rows3 = read_rows(results)[0]
        assert sorted(r["hash"] for r in rows3) == sorted(run_hash(r) for r in runs)
        assert {r["hash"]: r["ssim"] for r in rows3} == {r["hash"]: r["ssim"] for r in current}
        assert sorted(r["ssim"] for r in read_rows(tmp_path / "out" / STALE)[0]) == [0.25, 0.5]
        assert "2 rows of other code, scene files or settings were moved" in write_report(tmp_path / "out").read_text()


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
    assert m["variants"]["SAS color"] is sas[1] and m["variants"]["SAS geometry"] is None
    assert m["best"] is sas[1]
    assert cheapest_matches([grid, *sas], ratio=2.5)["best"] is sas[3]  # configurable


def test_equivalent_spp_interpolates_the_uniform_curve_in_log_spp():
    from jaxss.study import equivalent_spp, uniform_curve

    def row(spp, ssim):
        run = {"method": "grid", "spp": spp, "width": 1, "height": 1}
        return {"run": run, "ssim": ssim, "run_seconds": 1.0, "rays_per_pixel": spp}

    curve = uniform_curve([row(16, 0.99), row(1, 0.9), row(4, 0.97), row(64, 0.995)])
    np.testing.assert_allclose(curve[0], [1, 4, 16, 64])
    np.testing.assert_allclose(curve[1], [0.1, 0.03, 0.01, 0.005])  # 1 - SSIM, in ascending spp
    # rows of one spp (seeds of a jittered sampler) are averaged, never the first one taken
    two = uniform_curve([row(1, 0.9), row(4, 0.96), row(4, 0.98)])
    np.testing.assert_allclose(two[1], [0.1, 0.03])
    assert equivalent_spp(0.03, curve) == (pytest.approx(4.0), "4.0")
    v, text = equivalent_spp(0.02, curve)  # halfway in error between 4 and 16 spp: sqrt(4 * 16) in log spp
    assert v == pytest.approx(8.0) and text == "8.0"
    assert equivalent_spp(0.2, curve) == (None, "< 1")
    assert equivalent_spp(0.001, curve) == (None, "> 64")
    assert equivalent_spp(curve[1][0], curve) == (1.0, "1")  # the curve's own first point
    assert equivalent_spp(0.01, ([], [])) == (None, "-")


def _urow(method, spp, ssim, secs, extra=0.0):
    run = {"method": method, "spp": spp, "width": 10, "height": 10}
    rays = {"primary": 100 * spp, "total": int(100 * spp * (1 + extra))}
    return {"run": run, "ssim": ssim, "run_seconds": secs, "rays_per_pixel": float(spp), "rays": rays}


def test_equal_quality_reads_time_and_rays_off_the_cheapest_uniform_curve():
    """Time and rays interpolated log-log at the setting's error; the cheaper curve is the baseline."""
    from jaxss.study import equal_quality, interpolate_cost, scene_curves

    grid = [_urow("grid", s, 1 - e, 0.01 * s, extra=1.0) for s, e in ((1, 0.08), (4, 0.04), (16, 0.02))]
    jit = [_urow("jittered", s, 1 - e, 0.025 * s) for s, e in ((1, 0.06), (4, 0.03), (16, 0.015))]
    curves = scene_curves(grid + jit)
    assert [c.method for c in curves] == ["grid", "jittered"]
    c = interpolate_cost(0.03, curves[0])  # halfway in error between 4 and 16 spp: 8 spp in log spp
    assert c["spp"] == pytest.approx(8.0) and c["seconds"] == pytest.approx(0.08) and c["bound"] is None
    assert c["rays"] == pytest.approx(8.0) and c["all_rays"] == pytest.approx(16.0)
    sas = {"run": {"method": "sas", "width": 10, "height": 10}, "ssim": 1 - 0.03, "run_seconds": 0.02}
    sas.update(rays_per_pixel=2.0, rays={"primary": 200, "total": 300})
    eq = equal_quality(sas, curves)
    # error 0.03: the grid needs 8 spp (0.08 s), the jittered sampler its 4-spp point (0.1 s): the grid is best
    assert eq["equivalent_spp"] == {"grid": [pytest.approx(8.0), "8.0"], "jittered": [pytest.approx(4.0), "4.0"]}
    assert eq["uniform"]["jittered"]["seconds"] == pytest.approx(0.1) and eq["best"] == "grid"
    assert eq["time_ratio"] == pytest.approx(0.08 / 0.02) and eq["bound"] is None
    assert eq["ray_ratio"] == pytest.approx(8.0 / 2.0)
    assert eq["all_ray_ratio"] == pytest.approx(16.0 / 3.0)
    # better than every curve's dearest point: the ratio is a lower bound, marked '>'
    sas2 = dict(sas, ssim=1 - 0.001)
    eq2 = equal_quality(sas2, curves)
    assert eq2["bound"] == ">" and eq2["equivalent_spp"]["grid"] == [None, "> 16"]
    assert eq2["uniform"][eq2["best"]]["spp"] == pytest.approx(16)


def test_headline_pairs_the_cheapest_sas_and_uniform_settings_at_a_grids_quality():
    from jaxss.study import headline

    rows = [_urow("grid", s, 1 - e, 0.01 * s) for s, e in ((1, 0.08), (9, 0.03), (16, 0.02))]
    rows.append(_urow("jittered", 9, 1 - 0.0215, 0.085))  # error 1.075x the 16-spp grid's: a cheaper match
    sas = [
        {"run": {"method": "sas", "variant": "both", "tau": t}, "ssim": 1 - e, "run_seconds": s}
        for t, e, s in ((0.1, 0.025, 0.01), (0.05, 0.0219, 0.05), (0.02, 0.018, 0.04))
    ]
    h = headline(rows + sas, 1.1, 16)
    assert h["target"] is rows[2] and h["error"] == pytest.approx(0.022)
    assert h["baseline"] is rows[3] and h["adaptive"] is sas[2]  # cheapest of the two matching SAS settings
    assert headline(rows + sas, 1.1, 4) is None  # no 4-spp grid row
    assert headline(rows, 1.1, 9)["adaptive"] is None


def test_interleaved_timer_alternates_and_reports_the_spread():
    """Against a synthetic clock: frames run A B A B ..., each timed alone, with median and quartiles."""
    from jaxss.study import interleaved

    now, order = [0.0], []
    cost = {"A": iter([1.0, 5.0, 2.0, 3.0, 4.0]), "B": iter([10.0, 10.0, 30.0, 20.0, 10.0])}

    def frame(name):
        def run():
            order.append(name)
            now[0] += next(cost[name])

        return run

    t = interleaved({"A": frame("A"), "B": frame("B")}, n=5, clock=lambda: now[0])
    assert order == ["A", "B"] * 5
    assert t["A"].seconds == [1.0, 5.0, 2.0, 3.0, 4.0] and t["A"].median == 3.0
    assert (t["A"].low, t["A"].high, t["A"].q25, t["A"].q75) == (1.0, 5.0, 2.0, 4.0)
    assert t["B"].median == 10.0 and t["B"].high == 30.0
    assert t["A"].how == "interleaved x5 with B"
    with pytest.raises(ValueError):
        interleaved({"A": frame("A")}, n=0)


def test_retime_times_the_headline_pair_interleaved_and_keeps_it_while_unchanged(tmp_path):
    """The cheapest matching SAS and uniform settings are rendered again, 5 frames each, interleaved."""
    from jaxss.study._retime import retime

    def row(h, method, ssim, secs, **params):
        run = {"scene": "fence", "width": 16, "height": 16, "ref_spp": 4, "method": method, **params}
        return {"hash": h, "run": run, "ssim": ssim, "run_seconds": secs, "rays_per_pixel": 1.0}

    rows = [
        row("g16", "grid", 0.98, 1.0, spp=16),
        row("g4", "grid", 0.95, 0.2, spp=4),
        row("j16", "jittered", 0.981, 0.9, spp=16, seed=0),
        row("s1", "sas", 0.979, 0.3, variant="both", tau=0.1),
    ]
    path = retime(rows, tmp_path, {}, frames=5, progress=False)
    entry = json.loads(path.read_text())["fence 16x16"]
    assert entry["hashes"] == ["s1", "j16"] and entry["frames"] == 5  # the 9-spp target has no grid row
    for h, other in (("s1", "jittered 16 spp"), ("j16", "SAS both tau=0.1")):
        t = entry["settings"][h]
        assert len(t["seconds"]) == 5 and all(s > 0 for s in t["seconds"])
        assert t["how"] == f"interleaved x5 with {other}"
    before = path.read_text()
    retime(rows, tmp_path, {}, frames=5, progress=False)  # same choice, same code: kept, not retimed
    assert path.read_text() == before


def test_a_method_equal_to_the_4_spp_grid_has_equivalent_spp_4(tmp_path, monkeypatch):
    """Real renders: the 2 x 2 grid's samples in another order, scored, sit at 4 spp on the grid's curve."""
    from jaxss import metrics
    from jaxss.render import prepare, render_samples
    from jaxss.sampling import grid_offsets, reference, render_method
    from jaxss.scene import get_scene
    from jaxss.study import equivalent_spp, uniform_curve

    monkeypatch.setenv("JAXSS_CACHE", str(tmp_path / "cache"))
    prep = prepare(get_scene("fence"), 32, 32)
    ref = reference(prep, spp=16)

    def row(spp, image):
        run = {"method": "grid", "spp": spp, "width": 32, "height": 32}
        return {"run": run, "ssim": metrics.score(image, ref.image, ref.obj)["ssim"], "run_seconds": 1.0}

    rows = [row(s, render_method(prep, "grid", repeats=0, spp=s).image) for s in (1, 4, 16)]
    for r, s in zip(rows, (1, 4, 16), strict=True):
        r["rays_per_pixel"] = float(s)
    other = render_samples(prep, grid_offsets(4)[::-1], repeats=0)  # not the grid method: its own sample order
    err = 1.0 - row(4, other.image)["ssim"]
    curve = uniform_curve(rows)
    assert curve.error[0] > curve.error[1] > curve.error[2]  # the curve falls: the test is not vacuous
    v, _ = equivalent_spp(err, curve)
    assert v == pytest.approx(4.0, rel=1e-3)


def test_run_hashes_and_reference_keys_change_with_the_image_making_code(monkeypatch):
    """A changed tracer, shader or sampler (a new source digest) never reuses rows or references of the old one."""
    from jaxss.io import provenance
    from jaxss.render import prepare
    from jaxss.sampling import scene_key
    from jaxss.scene import get_scene

    run = {"scene": "fence", "method": "grid", "spp": 1, "width": 8, "height": 8}
    prep = prepare(get_scene("fence"), 8, 8)
    h, k = run_hash(run), scene_key(prep)
    assert provenance.source_digest() in json.dumps(provenance.record())
    monkeypatch.setattr(provenance, "source_digest", lambda *a: "0123456789abcdef")
    monkeypatch.setattr(provenance, "run_digest", lambda: "0123456789abcdef")
    assert run_hash(run) != h and scene_key(prep) != k


def test_rows_with_a_status_bit_are_left_out_of_curves_fronts_and_matches_and_listed(tmp_path):
    """A run whose rays were not all answered exactly is no candidate anywhere, and the report names it."""
    from jaxss.study import cheapest_matches, headline, write_report

    def row(h, method, ssim, secs, status=(), commit="abc", **params):
        run = {"scene": "fence", "width": 8, "height": 8, "method": method, **params}
        rays = {"primary": 64, "total": 64}
        return {"hash": h, "run": run, "ssim": ssim, "run_seconds": secs, "rays_per_pixel": 1.0, "rays": rays,
                "status": list(status), "commit": commit, "device": "cpu", "jax": "0"}  # fmt: skip

    rows = [row("g16", "grid", 0.99, 1.0, spp=16), row("g9", "grid", 0.98, 0.5, spp=9, commit="def")]
    fast = row("s1", "sas", 0.995, 0.01, status=["step_limit"], variant="both", tau=0.1)
    slow = row("s2", "sas", 0.9895, 0.2, variant="both", tau=0.05)
    # a row that dropped ray-tree branches at the stream limit (made before the status bit: none in its word)
    lossy = {**row("s3", "sas", 0.996, 0.02, variant="both", tau=0.2), "dropped_branches": 12}
    rows += [fast, slow, lossy]
    assert headline(rows, 1.1, 16)["adaptive"] is slow and cheapest_matches(rows)["best"] is slow
    (tmp_path / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    # a run that failed on Ray (twice) has no row: the report lists it with its error
    lost = {"run": {"scene": "fence", "method": "grid", "spp": 4}, "error": "worker died: boom", "attempts": 2}
    (tmp_path / "failed.json").write_text(json.dumps({"g4": {**lost, "where": None}}))
    text = write_report(tmp_path).read_text()
    assert "**1 runs failed and have no row**" in text and "- fence, grid 4 spp: worker died: boom" in text
    assert "fence, SAS both tau=0.1: step_limit" in text and "left out of every curve, front, match" in text
    assert "fence, SAS both tau=0.2: stream_limit" in text and "every run answered every ray exactly" not in text
    assert "more than one code version" in text  # rows of commits abc and def
    assert "SAS both tau=0.05" in text.split("## Summary")[1].split("## fence")[0]  # the clean one leads


# what differs between two sweeps of the same runs: the times, and who measured them
TIMES = {"compile_seconds", "run_seconds", "run_seconds_all", "timing", "stage_seconds", "cache_build_seconds"}
WHO = {"timed_on"}


def comparable(row: dict) -> dict:
    """A row without its times and hosts; of `equal_quality`, the equivalent spp (read off SSIM alone)."""
    out = {k: v for k, v in row.items() if k not in TIMES | WHO}
    out["equal_quality"] = row["equal_quality"]["equivalent_spp"]
    return out


def check_ray_sweep(config, tmp_path, rows: dict):
    """Run `config`'s smoke study on a local Ray instance with 2 workers, killing workers, against serial `rows`.

    One run's worker dies on its first try (the run is retried, alone) and another's on both tries (recorded as
    failed; the resumed sweep finishes it). Called by the paper study's smoke test, which made the serial rows.
    """
    ray = require("ray")
    hashes = list(rows)  # in run order: uniform runs first, SAS last
    once, twice = hashes[-1], hashes[-2]
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)  # fork, then exec at once
        ray.init(num_cpus=2, resources={TIMER: 1}, include_dashboard=False, log_to_driver=False)
    try:
        out = tmp_path / "ray"
        opts = RayOptions(kill=((once, 1), (twice, 2)))
        results = sweep(config, out, smoke=True, progress=False, retime_frames=0, ray=opts)
        got = {r["hash"]: r for r in read_rows(results)[0]}
        assert set(got) == set(hashes) - {twice}
        failed = read_failures(out)
        assert set(failed) == {twice} and failed[twice]["attempts"] == 2
        assert "worker died" in failed[twice]["error"] and failed[twice]["run"] == rows[twice]["run"]
        # the resumed sweep runs only the failed run, and clears the record of its failure
        before = {h: r["run_seconds"] for h, r in got.items()}
        results = sweep(config, out, smoke=True, progress=False, retime_frames=0, ray=RayOptions())
        got = {r["hash"]: r for r in read_rows(results)[0]}
        assert not (out / FAILED).exists() and set(got) == set(hashes)
        assert all(got[h]["run_seconds"] == s for h, s in before.items())
        # the headline pairs timed again on Ray: on a worker under the timer, interleaved
        sweep(config, out, smoke=True, progress=False, retime_frames=2, ray=RayOptions())
        timings = json.loads((out / "timings.json").read_text())
        timed = [e for e in timings.values() if e["settings"]]
        assert timed, "the smoke study has a headline pair to retime"
        for e in timed:
            assert e["timed_on"]["ray_node"] and e["timed_on"]["pid"] != os.getpid()
            assert set(e["settings"]) == set(e["hashes"]) <= set(hashes)
            assert all(len(t["seconds"]) == 2 and "interleaved" in t["how"] for t in e["settings"].values())
    finally:
        ray.shutdown()
    for h in hashes:  # every field but the times and who measured them, equal to the serial sweep's
        assert comparable(got[h]) == comparable(rows[h]), h
        assert (out / got[h]["image"]).read_bytes() == (tmp_path / "out" / rows[h]["image"]).read_bytes()
        where = got[h]["timed_on"]
        assert where["ray_node"] and where["timers_per_node"] == 1 and where["pid"] != rows[h]["timed_on"]["pid"]
        assert "ray_node" not in rows[h]["timed_on"]  # the serial sweep timed it in its own process
