"""The README's result tables are generated from committed result files, and match them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from jaxss.study import update_readme
from jaxss.study._rows import ReportError

ROOT = Path(__file__).resolve().parents[2]


def test_the_readme_is_what_its_committed_result_files_give():
    """Every generated block of README.md equals what `jaxss report --readme` makes of the files it names."""
    text = (ROOT / "README.md").read_text()
    assert "<!-- generated: report experiments/results/paper -->" in text
    new, changed = update_readme(ROOT / "README.md", write=False)
    assert changed == [], f"README.md is stale for {changed}: run `make readme`"
    assert new == text


def _row(h, method, ssim, secs, **params):
    run = {"scene": "fence", "width": 8, "height": 8, "method": method, **params}
    rays = {"primary": int(64 * params.get("spp", 2)), "total": int(64 * params.get("spp", 2))}
    return {
        "hash": h,
        "run": run,
        "ssim": ssim,
        "run_seconds": secs,
        "rays_per_pixel": rays["primary"] / 64,
        "rays": rays,
        "commit": "abc",
        "device": "cpu",
        "jax": "0",
    }


def test_blocks_are_rewritten_from_their_files_and_a_missing_one_is_named(tmp_path):
    (tmp_path / "bench.txt").write_text("line 1\nline 2\n")
    study = tmp_path / "study"
    study.mkdir()
    rows = [_row("g1", "grid", 0.9, 0.01, spp=1), _row("g16", "grid", 0.99, 0.16, spp=16)]
    rows.append(_row("s", "sas", 0.995, 0.02, variant="both", tau=0.1))
    (study / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    readme = tmp_path / "README.md"
    readme.write_text(
        "# x\n<!-- generated: include bench.txt -->\nold\n<!-- end generated -->\ntext kept\n"
        "<!-- generated: report study -->\n<!-- end generated -->\n"
    )
    text, changed = update_readme(readme)
    assert changed == ["include bench.txt", "report study"] and readme.read_text() == text
    assert "```text\nline 1\nline 2\n```\n" in text and "text kept" in text and "old" not in text
    assert "commit abc" in text and "| fence | 8x8 | grid 16 spp | SAS both tau=0.1 | grid 16 spp |" in text
    assert update_readme(readme) == (text, [])  # idempotent
    (tmp_path / "bench.txt").unlink()
    with pytest.raises(ReportError, match="README.md.*include bench.txt"):
        update_readme(readme)


def test_the_figures_block_links_the_fronts_and_the_maps_and_names_a_missing_one(tmp_path, monkeypatch):
    import jaxss.study._readme as rd

    study = tmp_path / "results" / "study"
    study.mkdir(parents=True)
    rows = [_row("g1", "grid", 0.9, 0.01, spp=1), _row("g16", "grid", 0.99, 0.16, spp=16)]
    rows.append(_row("s", "sas", 0.995, 0.02, variant="both", tau=0.1))
    (study / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    monkeypatch.setattr(rd, "MAPS_SCENE", "fence")
    readme = tmp_path / "README.md"
    readme.write_text("<!-- generated: figures results/study -->\n<!-- end generated -->\n")
    with pytest.raises(ReportError, match="fence_8x8_fronts.png: missing; `make readme`"):
        update_readme(readme)
    (study / "report").mkdir()
    (study / "report" / "fence_8x8_fronts.png").write_bytes(b"png")
    # the maps are of the cheapest SAS setting at the 16-spp grid's quality: the row "s"
    assert rd.maps_figure(study, "fence") == study / "report" / "fence_8x8_sas_maps.png"
    with pytest.raises(ReportError, match="fence_8x8_sas_maps.png: missing"):
        rd.figures_block(study, tmp_path)
    (study / "report" / "fence_8x8_sas_maps.png").write_bytes(b"png")
    text, changed = update_readme(readme)
    assert changed == ["figures results/study"]
    assert "](results/study/report/fence_8x8_fronts.png)" in text
    assert "](results/study/report/fence_8x8_sas_maps.png)" in text
