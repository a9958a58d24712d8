"""Unreadable cache entries: a cached reference or uniform curve that cannot be read is reported on stderr,
made anew and replaced, so the next read is the cache's and gives the same answer.

The smoke `paper` study's scene, size and reference (fence, 32 x 32, 4 spp): its compiled programs serve them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from jaxss import metrics
from jaxss.render import prepare
from jaxss.sampling import reference, render_method
from jaxss.scene import get_scene
from jaxss.study import measured_curves


@pytest.fixture
def fence(tmp_path, monkeypatch):
    monkeypatch.setenv("JAXSS_CACHE", str(tmp_path / "cache"))
    return prepare(get_scene("fence"), 32, 32)


def test_an_unreadable_cached_reference_is_reported_rendered_anew_and_replaced(fence, capsys):
    first = reference(fence, spp=4)
    assert not first.cached and first.cache_problem is None and first.path.exists()
    whole = first.path.read_bytes()
    for junk in (b"not an npz file", bytes(range(256)) * 8, whole[: len(whole) // 2], b""):  # garbage; cut off; empty
        first.path.write_bytes(junk)
        again = reference(fence, spp=4)
        err = capsys.readouterr().err
        assert not again.cached and again.path == first.path
        assert str(first.path) in again.cache_problem and "unreadable cached reference" in again.cache_problem
        assert f"jaxss: warning: {again.cache_problem}" in err
        # rendered anew: the first render's image, bit for bit
        assert np.array_equal(again.image, first.image) and np.array_equal(again.linear, first.linear)
        assert np.array_equal(again.obj, first.obj) and again.status == first.status
        # and replaced: the next read is the cache's, the same reference, with nothing to report
        read = reference(fence, spp=4)
        assert read.cached and read.cache_problem is None and "warning" not in capsys.readouterr().err
        assert np.array_equal(read.image, first.image) and np.array_equal(read.linear, first.linear)
        assert np.array_equal(read.obj, first.obj) and read.status == first.status
    assert sorted(p.name for p in first.path.parent.iterdir()) == [first.path.name]  # no temporary file left


def test_an_unreadable_cached_curve_is_reported_measured_anew_and_replaced(fence, capsys, monkeypatch):
    import jaxss.study._curves as curves

    two = [(m, cost, v) for m, cost, v in curves.curve_settings() if v in (1, 4)]
    monkeypatch.setattr(curves, "curve_settings", lambda: two)  # two points per curve: four renders a measurement
    ref = reference(fence, spp=4)
    first = measured_curves(fence, ref, 4, progress=False)
    path = Path(first["cache"])
    assert not first["cached"] and [(r["run"]["method"], r["run"]["spp"]) for r in first["rows"]] == [
        ("grid", 1),
        ("grid", 4),
        ("jittered", 1),
        ("jittered", 4),
    ]
    # the rows are the scores of the renders: the 4-spp grid scored here on its own
    grid4 = render_method(fence, "grid", repeats=0, spp=4)
    assert first["rows"][1]["ssim"] == metrics.score(grid4.image, ref.image, ref.obj)["ssim"]
    assert first["rows"][1]["rays"] == grid4.rays

    def quality(m):
        return [(r["run"], r["ssim"], r["rays"], r["rays_per_pixel"], r["status"]) for r in m["rows"]]

    text = path.read_text()
    capsys.readouterr()
    for junk in (b"\xff\xfe not json", text[: len(text) // 2].encode()):  # not UTF-8; cut off
        path.write_bytes(junk)
        again = measured_curves(fence, ref, 4, progress=False)
        assert f"jaxss: warning: {path}: unreadable cached curve; measuring it anew" in capsys.readouterr().err
        assert not again["cached"] and quality(again) == quality(first)
        stored = json.loads(path.read_text())  # replaced by a whole file
        assert stored["settings"] == [list(t) for t in two] and stored["rows"] == again["rows"]
        read = measured_curves(fence, ref, 4, progress=False)
        assert read["cached"] and read["rows"] == again["rows"] and "warning" not in capsys.readouterr().err
        for a, b in zip(read["curves"], again["curves"], strict=True):
            assert a.method == b.method and np.array_equal(a.error, b.error) and np.array_equal(a.spp, [1, 4])
