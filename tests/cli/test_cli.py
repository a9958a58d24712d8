"""The command line: render writes PNG + JSON (+ maps), compare scores against the reference, bad input is one line."""

from __future__ import annotations

import json

import pytest

from jaxss.cli import main
from jaxss.scene import list_builtins


def test_cli_render_writes_png_and_record(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("JAXSS_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "img.png"
    # the smoke `paper` study's scene, size and reference: its compiled programs serve both
    argv = ["render", "fence", "--spp", "4", "--width", "32", "--height", "32", "--ref-spp", "4"]
    # a plain render renders: no reference, no curves, and the record and the printed line say so
    assert main([*argv, "--out", str(out)]) == 0 and out.exists()
    plain = json.loads(out.with_suffix(".json").read_text())
    assert plain["scored"] is False and plain["score"] is None and plain["equal_quality"] is None
    assert "not scored" in capsys.readouterr().out and not (tmp_path / "cache").exists()
    rc = main([*argv, "--score", "--out", str(out)])
    assert rc == 0 and out.exists()
    rec = json.loads(out.with_suffix(".json").read_text())
    assert rec["scored"] is True and rec["reference_cached"] is False and rec["reference_spp"] == 4
    assert rec["rays"]["primary"] == 32 * 32 * 4
    # the record carries its equivalent spp: the 4-spp grid sits on its own curve at 4 spp
    eq = rec["equal_quality"]
    assert eq["equivalent_spp"]["grid"][0] == pytest.approx(4.0) and set(eq["equivalent_spp"]) == {"grid", "jittered"}
    assert eq["best"] in ("grid", "jittered") and rec["score"]["ssim"] > 0 and not rec["uniform_curves"]["cached"]
    assert "equivalent spp grid 4.0" in capsys.readouterr().out
    assert rec["lanes"]["camera"] == 32 * 32 * 4 and rec["timing"]["median"] == rec["run_seconds"]
    assert rec["lanes"]["shadow_tests"] == rec["rays"]["shadow"] == 0 == rec["lanes"]["bvh_slots"]  # fence: unshadowed
    assert main([*argv, "--score", "--out", str(out)]) == 0  # the reference and curves are read from the cache
    again = json.loads(out.with_suffix(".json").read_text())
    assert again["uniform_curves"]["cached"] and again["reference_cached"]
    assert "vs cached reference" in capsys.readouterr().out
    assert {"device", "jax", "commit", "compile_seconds", "run_seconds"} <= rec.keys()
    assert sorted(rec["rays"]) == ["primary", "reflection", "refraction", "shadow", "total"]
    assert not list(tmp_path.glob(".*.tmp"))
    from PIL import Image

    assert Image.open(out).size == (32, 32)


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["render", "nope"], "unknown scene 'nope'"),
        (["render", "fence", "--spp", "3"], "perfect square"),
        (["render", "fence", "--out", "x.jpg"], "--out"),
        (["render", "missing.toml"], "missing.toml"),
    ],
)
def test_cli_bad_input_is_one_clear_line(argv, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and needle in err and "Traceback" not in err
    assert not any(tmp_path.iterdir())


def test_cli_list(capsys):
    assert main(["render", "--list"]) == 0
    out = capsys.readouterr().out
    for name in list_builtins():
        assert name in out


def test_cli_sas_and_compare(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("JAXSS_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "sas.png"
    # the smoke `paper` study's scene, size and setting: its compiled programs serve both
    argv = ["render", "fence", "--method", "sas", "--variant", "both", "--tau", "0.1"]
    rc = main(argv + ["--width", "32", "--height", "32", "--out", str(out)])
    assert rc == 0
    rec = json.loads(out.with_suffix(".json").read_text())
    assert rec["method"]["name"] == "sas" and rec["method"]["tau"] == 0.1
    assert set(rec["stage_seconds"]) >= {"pass1", "tests", "compaction", "refinement", "blend"}
    assert 1.0 <= rec["rays_per_pixel"] <= 17.0
    for name in rec["maps"]:
        assert (tmp_path / name).exists()
    assert main(["compare", str(out), "--ref-spp", "4"]) == 0
    m = json.loads((tmp_path / "sas.metrics.json").read_text())
    assert 0.5 < m["ssim"] <= 1.0 and m["ssim_settings"]["sigma"] == 1.5
    assert list((tmp_path / "cache" / "references").glob("*.npz"))
    # the cached reference is reused, and gives the same scores
    assert main(["compare", str(out), "--ref-spp", "4"]) == 0
    m2 = json.loads((tmp_path / "sas.metrics.json").read_text())
    assert m2["ssim"] == m["ssim"]


def _quadrant_flags(path):
    """[H, W] flagged quadrants per pixel from a ``_flags.png`` (one sub-pixel per quadrant, white where flagged)."""
    import numpy as np
    from PIL import Image

    q = np.asarray(Image.open(path)) > 0
    h, w = q.shape[0] // 2, q.shape[1] // 2
    return q.reshape(h, 2, w, 2).sum(axis=(1, 3))


def test_cli_sas_two_levels_adds_rays_only_inside_flagged_quadrants(tmp_path):
    import numpy as np
    from matplotlib import colormaps
    from PIL import Image

    # the CLI test's scene, size and setting at one and two levels (the smoke `beyond_levels` study's programs)
    argv = ["render", "fence", "--method", "sas", "--variant", "both", "--tau", "0.1"]
    argv += ["--width", "32", "--height", "32"]
    one, two = tmp_path / "one.png", tmp_path / "two.png"
    assert main([*argv, "--out", str(one)]) == 0
    assert main([*argv, "--levels", "2", "--out", str(two)]) == 0
    r1, r2 = (json.loads(p.with_suffix(".json").read_text()) for p in (one, two))
    assert r2["method"]["levels"] == 2 and r2["levels"] == 2 and r1["method"]["levels"] == 1
    names = {"two_flags.png", "two_density.png", "two_density_level1.png", "two_density_level2.png"}
    assert set(r2["maps"]) == names and all((tmp_path / n).exists() for n in names)
    assert Image.open(two).size == (32, 32)
    # the same quadrants at level 1; each flagged quadrant adds at most its four cells' four rays each
    n1, n2 = r2["flagged_quadrants"], r2["flagged_subcells"]
    assert n1 == r1["flagged_quadrants"] > 0 and 0 < n2 <= 4 * n1
    assert r2["rays_per_pixel"] == pytest.approx(r1["rays_per_pixel"] + 4 * n2 / (32 * 32))
    assert r1["rays_per_pixel"] < r2["rays_per_pixel"] <= r1["rays_per_pixel"] + 4 * (r1["rays_per_pixel"] - 1)
    assert r2["rays"]["primary"] == 32 * 32 + 4 * n1 + 4 * n2
    # per pixel: the flag maps agree, and cells were refined only where a quadrant was
    nq = _quadrant_flags(tmp_path / "two_flags.png")
    assert np.array_equal(nq, _quadrant_flags(tmp_path / "one_flags.png")) and nq.sum() == n1
    with np.load(two.with_suffix(".npz")) as z:
        cells = (np.asarray(z["density"], np.int64) - 1 - 4 * nq) / 4
    assert np.array_equal(cells, np.round(cells)) and cells.sum() == n2
    assert cells.min() >= 0 and np.all(cells <= 4 * nq)
    none = np.round(np.asarray(colormaps["viridis"](0.0)[:3]) * 255).astype(np.uint8)  # no ray added
    for level, added in ((1, nq), (2, cells)):
        png = np.asarray(Image.open(tmp_path / f"two_density_level{level}.png"))
        assert np.array_equal(np.all(png == none, axis=-1), added == 0), level


def test_cli_time_budget_records_its_calibration(tmp_path, capsys):
    from jaxss.sampling.sas import COLOR_MEASURES

    argv = ["render", "fence", "--method", "sas", "--variant", "both", "--width", "32", "--height", "32"]
    out = tmp_path / "t.png"
    # a budget every threshold fits (no frame of 32 x 32 takes a minute): the smallest one, 0, is chosen
    assert main([*argv, "--time-per-frame", "60", "--out", str(out)]) == 0
    rec = json.loads(out.with_suffix(".json").read_text())
    b = rec["budget"]
    assert {"seconds_per_frame", "tau", "seconds", "predicted_seconds", "reachable", "calibration_runs"} <= b.keys()
    assert b["seconds_per_frame"] == 60 and b["reachable"] and b["tau"] == 0.0 == rec["method"]["tau"]
    runs = b["calibration_runs"]
    assert all(len(r) == 3 for r in runs) and runs[0][0] == COLOR_MEASURES["max_channel"].tau_max  # the floor
    taus = [r[0] for r in runs]
    assert len(set(taus)) == len(taus)  # no threshold measured twice
    # the chosen threshold is the smallest measured one within the budget; its time is the measured one
    within = [r for r in runs if r[2] <= b["seconds_per_frame"]]
    chosen = min(within, key=lambda r: r[0])
    assert chosen[0] == b["tau"] and chosen[2] == b["seconds"] and b["predicted_seconds"] <= b["seconds_per_frame"]
    assert all(r[2] > b["seconds_per_frame"] for r in runs if r[0] < b["tau"])
    # flagged blocks fall as the threshold grows, and the chosen run's are the rendered frame's: 16 quadrants a block
    by_tau = sorted(runs)
    assert all(a[1] >= c[1] for a, c in zip(by_tau, by_tau[1:], strict=False))
    assert chosen[1] == -(-rec["flagged_quadrants"] // 16) > runs[0][1]
    # a budget no frame fits: one line naming the option, exit status 2, nothing written
    capsys.readouterr()
    bad = tmp_path / "u.png"
    assert main([*argv, "--time-per-frame", "1e-9", "--out", str(bad)]) == 2
    *shown, err = capsys.readouterr().err.strip().splitlines()
    assert err.startswith("jaxss: error: --time-per-frame: 1e-09 s is below")  # one line, after the real run
    assert len(shown) == 1 and shown[0].startswith("time budget 1e-09 s [1/")  # the floor's run, shown
    assert not list(tmp_path.glob("u*")) and not list(tmp_path.glob(".*.tmp"))


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["render", "fence", "--method", "sas", "--variant", "nope"], "--variant"),
        (["render", "fence", "--method", "sas", "--tau", "-1"], "--tau"),
        (["render", "fence", "--method", "jittered", "--spp", "5"], "--spp"),
        (["compare", "nothing.png"], "nothing.png"),
    ],
)
def test_cli_bad_method_parameters(argv, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err


def test_cli_budget_mode(tmp_path, capsys):
    size = ["--width", "16", "--height", "16"]
    out = tmp_path / "b.png"
    assert main(["render", "fence", "--method", "sas", "--rays-per-pixel", "17", *size, "--out", str(out)]) == 0
    rec = json.loads(out.with_suffix(".json").read_text())
    assert rec["budget"]["tau"] == 0.0 and rec["rays_per_pixel"] <= 17
    bad = tmp_path / "c.png"
    assert main(["render", "fence", "--method", "sas", "--rays-per-pixel", "1.00001", *size, "--out", str(bad)]) == 2
    assert "--rays-per-pixel" in capsys.readouterr().err
    assert not bad.exists()


def test_the_main_job_writes_its_images_and_report_and_shows_progress(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("JAXSS_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "demo"
    argv = ["demo", "--out", str(out), "--scene", "fence", "--size", "16", "--repeats", "1", "--ref-spp", "4"]
    assert main([*argv, "--no-study"]) == 0
    cap = capsys.readouterr()
    report = (out / "report.md").read_text()
    assert cap.out.startswith(report) and f"wrote {out / 'report.md'}" in cap.out
    for label in ("grid 1 spp", "grid 16 spp", "SAS both (default tau)", "SAS features (default tau)"):
        row = next(line for line in report.splitlines() if line.startswith(f"| {label} |"))
        cells = [c.strip() for c in row.split("|")[1:-1]]
        assert 1.0 <= float(cells[1]) <= 17.0 and 0.0 < float(cells[5]) <= 1.0 and cells[8] == "ok"
        assert float(cells[10]) >= float(cells[1]) and float(cells[11]) <= float(cells[3])
        image = cells[9][len("![](") : -1]
        assert (out / image).exists()
    for name in ("fence_sas_both_flags.png", "fence_sas_both_density.png"):
        assert (out / name).exists()
    # progress: every step on stderr, the reference's samples as they are rendered
    # (a line per step: stderr is no terminal here, so no carriage returns)
    assert "\r" not in cap.err
    steps = [line[len("demo ") :] for line in cap.err.splitlines() if line.startswith("demo [")]
    assert {s.split("]")[0] + "]" for s in steps} == {f"[{k}/8]" for k in range(0, 9)}
    # the report leads with SAS's equivalent spp and its equal-quality ratios
    lead = report.split("| method |")[0]
    assert "equivalent spp grid" in lead and "time ratio" in lead
    assert "**equivalent spp grid" in report.splitlines()[6]
    assert any("reference: rendering jittered 4 spp, 4/4" in s for s in steps)
    assert not list(out.rglob(".*.tmp"))
