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
    rc = main([*argv, "--out", str(out)])
    assert rc == 0 and out.exists()
    rec = json.loads(out.with_suffix(".json").read_text())
    assert rec["rays"]["primary"] == 32 * 32 * 4
    # the record carries its equivalent spp: the 4-spp grid sits on its own curve at 4 spp
    eq = rec["equal_quality"]
    assert eq["equivalent_spp"]["grid"][0] == pytest.approx(4.0) and set(eq["equivalent_spp"]) == {"grid", "jittered"}
    assert eq["best"] in ("grid", "jittered") and rec["score"]["ssim"] > 0 and not rec["uniform_curves"]["cached"]
    assert "equivalent spp grid 4.0" in capsys.readouterr().out
    assert rec["lanes"]["camera"] == 32 * 32 * 4 and rec["timing"]["median"] == rec["run_seconds"]
    assert rec["lanes"]["shadow_tests"] == rec["rays"]["shadow"] == 0 == rec["lanes"]["bvh_slots"]  # fence: unshadowed
    assert main([*argv, "--out", str(out)]) == 0  # the curves are read back from their cache
    assert json.loads(out.with_suffix(".json").read_text())["uniform_curves"]["cached"]
    assert main([*argv, "--no-score", "--out", str(out)]) == 0
    assert json.loads(out.with_suffix(".json").read_text())["equal_quality"] is None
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
    argv = ["render", "fence", "--method", "sas", "--variant", "both", "--tau", "0.1", "--no-score"]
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
    size = ["--width", "16", "--height", "16", "--no-score"]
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
    steps = [line for line in cap.err.replace("\r", "\n").splitlines() if line.startswith("[")]
    assert {s.split("]")[0] + "]" for s in steps} == {f"[{k}/8]" for k in range(1, 9)}
    # the report leads with SAS's equivalent spp and its equal-quality ratios
    lead = report.split("| method |")[0]
    assert "equivalent spp grid" in lead and "time ratio" in lead
    assert "**equivalent spp grid" in report.splitlines()[6]
    assert any("reference: rendering jittered 4 spp, 4/4" in s for s in steps)
    assert not list(out.rglob(".*.tmp"))
