"""Numbers a study publishes: no stale row, a hash that covers what decides a row, no NaN that passes or wins, and
no internal fault passed off as bad input.

The sweeps here run the smoke `paper` study's scene, size and reference (fence, 32 x 32, 4 spp), so they share its
compiled programs.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from jaxss import metrics
from jaxss.cli import main
from jaxss.io import InputError, atomic, provenance
from jaxss.scene import Camera, Light, Material, SceneError, Texture, get_scene, scene_digest
from jaxss.study import (
    FAILED,
    TIMINGS,
    CacheMismatch,
    ConfigError,
    ReportError,
    equivalent_spp,
    move_stale,
    read_failures,
    read_rows,
    read_timings_file,
    run_hash,
    sweep,
    timings_current,
    uniform_curve,
)
from jaxss.study._cluster import judge

SMALL = '[fixed]\nwidth = 32\nheight = 32\nrepeats = 1\nref_spp = 4\n[study]\nscenes = ["fence"]\n'
GRID = 'name = "g"\n' + SMALL + '[[study.methods]]\nname = "grid"\nspp = [1]\n'
SAS = 'name = "s"\n' + SMALL + '[[study.methods]]\nname = "sas"\nvariant = ["both"]\ntau = [0.1]\n'


def _row(h, spp=1, ssim=0.9, method="grid"):
    run = {"scene": "fence", "method": method, "spp": spp, "width": 32, "height": 32}
    return {"hash": h, "run": run, "ssim": ssim, "run_seconds": 0.01 * spp, "rays_per_pixel": float(spp)}


# -- 1. only current rows are read ---------------------------------------------------------------------------


def test_rows_of_no_current_run_move_aside_and_a_repeated_hash_keeps_its_last_row(tmp_path):
    results = tmp_path / "results.jsonl"
    rows = [_row("old", ssim=0.5), _row("a", ssim=0.1), _row("b", 4), _row("a")]
    keep, moved = move_stale(results, rows, {"a", "b"})
    assert [r["hash"] for r in keep] == ["b", "a"] and keep[1]["ssim"] == 0.9 and moved == 2
    assert read_rows(results)[0] == keep
    stale, _ = read_rows(tmp_path / "results.stale.jsonl")
    assert [(r["hash"], r["ssim"]) for r in stale] == [("old", 0.5), ("a", 0.1)]
    # moving the same rows again (a sweep killed between the two writes) does not write them twice
    move_stale(results, rows, {"a", "b"})
    assert len(read_rows(tmp_path / "results.stale.jsonl")[0]) == 2


# -- 2. the run hash covers everything that decides a row ----------------------------------------------------


def test_the_run_hash_changes_with_the_scene_file_and_its_mesh_and_image_files(tmp_path):
    assets = tmp_path / "assets"
    assets.mkdir()
    (assets / "m.obj").write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (assets / "m.mtl").write_text("newmtl a\nKd 1 1 1\n")
    (assets / "t.png").write_bytes(b"png-one")
    scene = tmp_path / "s.toml"
    text = (
        '[camera]\nposition = [0, 0, 3]\nlook_at = [0, 0, 0]\n[[objects]]\nmesh = "assets/m.obj"\n'
        'material = { texture = { kind = "image", path = "assets/t.png" } }\n'
    )
    scene.write_text(text)
    run = {"scene": str(scene), "method": "grid", "spp": 1, "width": 32, "height": 32}
    seen = {run_hash(run)}
    edits = [
        lambda: scene.write_text(text.replace("[0, 0, 3]", "[0, 0, 4]")),
        lambda: (assets / "m.obj").write_text("mtllib m.mtl\nv 0 0 0\nv 2 0 0\nv 0 1 0\nf 1 2 3\n"),
        lambda: (assets / "m.mtl").write_text("newmtl a\nKd 0 1 1\n"),  # named by the OBJ, not the scene file
        lambda: (assets / "t.png").write_bytes(b"png-two!"),
    ]
    for edit in edits:
        edit()
        h = run_hash(run)
        assert h not in seen
        seen.add(h)
    assert scene_digest(scene) == scene_digest(str(scene))
    assert scene_digest("fence") != scene_digest("shadows")


def test_the_code_digest_covers_the_metrics_the_run_code_and_the_decoders(tmp_path, monkeypatch):
    import shutil

    root = tmp_path / "jaxss"
    shutil.copytree(Path(provenance.__file__).resolve().parents[1], root)
    assert {"metrics.py", "study/_execute.py"} <= set(provenance.RUN_SOURCES)
    before = provenance.source_digest(provenance.RUN_SOURCES, root)
    for f in ("metrics.py", "study/_execute.py", "render/_shading.py"):
        (root / f).write_text((root / f).read_text() + "\n# edited\n")
        after = provenance.source_digest(provenance.RUN_SOURCES, root)
        assert after != before, f
        before = after
    provenance.run_digest.cache_clear()
    base = provenance.run_digest()
    monkeypatch.setattr(provenance, "decoder_versions", lambda: {"trimesh": "0.0", "pillow": "0.0"})
    provenance.run_digest.cache_clear()
    try:
        assert provenance.run_digest() != base
    finally:
        monkeypatch.undo()
        provenance.run_digest.cache_clear()
    assert provenance.run_digest() == base


def test_a_timing_is_reused_only_for_the_same_rows_timing_code_host_and_device(tmp_path, capsys):
    chosen = [{"hash": "a"}, {"hash": "b"}]
    w = provenance.where()
    key = {"timing_code": provenance.source_digest(("study/_timing.py", "study/_retime.py"))}
    entry = {"hashes": ["a", "b"], **key, "host": w["host"], "device": w["device"]}
    assert timings_current(entry, chosen)
    assert not timings_current({**entry, "hashes": ["a", "c"]}, chosen)
    assert not timings_current({**entry, "host": "elsewhere"}, chosen)
    assert not timings_current({**entry, "device": "gpu:H100"}, chosen)
    assert not timings_current({**entry, "timing_code": "0" * 16}, chosen)
    assert not timings_current({k: v for k, v in entry.items() if k != "host"}, chosen)
    # a corrupt file is said to be so and kept aside, never dropped without a word
    path = tmp_path / TIMINGS
    path.write_text('{"fence 32x32": {"hashes": [')
    assert read_timings_file(path) == {}
    assert "unreadable" in capsys.readouterr().err and (tmp_path / (TIMINGS + ".corrupt")).exists()
    assert not path.exists()


# -- 3. NaN and Inf never pass and never win --------------------------------------------------------------------

NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize(
    "make,needle",
    [
        (lambda: Camera(position=(NAN, 0, 3), look_at=(0, 0, 0)), "camera.position"),
        (lambda: Camera(position=(0, 0, 3), look_at=(0, INF, 0)), "camera.look_at"),
        (lambda: Camera(position=(0, 0, 3), look_at=(0, 0, 0), fov_deg=NAN), "camera.fov_deg"),
        (lambda: Light("point", position=(0, NAN, 0)), "light.position"),
        (lambda: Light("point", position=(0, 1, 0), color=(1, NAN, 1)), "light.color"),
        (lambda: Light("directional", direction=(0, -1, INF)), "light.direction"),
        (lambda: Material(color=(NAN, 0, 0)), "material.color"),
        (lambda: Material(specular=(0, 0, INF)), "material.specular"),
        (lambda: Material(kind="glass", ior=INF), "material.ior"),
        (lambda: Material(shininess=NAN), "material.shininess"),
        (lambda: Texture("checker", color_a=(NAN, 0, 0)), "texture.color_a"),
        (lambda: Texture("image", image=np.full((2, 2, 3), NAN, np.float32)), "texture.image"),
    ],
)
def test_the_python_api_refuses_nan_and_inf_as_the_scene_files_do(make, needle):
    with pytest.raises(SceneError, match=needle.replace(".", r"\.")):
        make()


def test_a_scene_refuses_a_nan_ambient_or_background():
    base = get_scene("fence")
    for key in ("ambient", "background"):
        with pytest.raises(SceneError, match=key):
            dataclasses.replace(base, **{key: (0.1, NAN, 0.1)})


def test_a_nan_error_is_no_equivalent_spp_and_no_curve_point():
    curve = uniform_curve([_row("a", 1, 0.9), _row("b", 4, 0.95)])
    assert equivalent_spp(0.07, curve)[1] == f"{4**0.6:.1f}"  # 60% of the way from 1 to 4 spp in log spp
    for bad in (NAN, INF):
        with pytest.raises(ValueError, match="non-finite"):
            equivalent_spp(bad, curve)
    with pytest.raises(ValueError, match="ssim"):
        uniform_curve([_row("a", 1, 0.9), _row("b", 4, NAN)])


def test_a_non_finite_image_is_not_scored():
    img = np.full((16, 16, 3), 0.5, np.float32)
    bad = img.copy()
    bad[3, 4, 1] = NAN
    with pytest.raises(metrics.NonFiniteError, match="image has 1 non-finite"):
        metrics.score(bad, img)
    with pytest.raises(metrics.NonFiniteError, match="reference"):
        metrics.score(img, np.where(bad == bad, img, INF))


def test_json_files_hold_no_nan_token(tmp_path):
    atomic.write_json(tmp_path / "a.json", {"x": NAN, "y": [1.0, INF], "z": np.float32(2.5)})
    text = (tmp_path / "a.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"x": None, "y": [1.0, None], "z": 2.5}
    json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard token {c}"))


def test_a_run_whose_image_is_nan_fails_and_the_sweep_says_so(tmp_path, monkeypatch, capsys):
    import jaxss.study._execute as ex

    monkeypatch.setenv("JAXSS_CACHE", str(tmp_path / "cache"))
    real = ex.render_method

    def poisoned(*a, **k):
        r = real(*a, **k)
        img = r.image.copy()
        img[0, 0, 0] = NAN
        return dataclasses.replace(r, image=img)

    monkeypatch.setattr(ex, "render_method", poisoned)
    cfg = tmp_path / "g.toml"
    cfg.write_text(GRID)
    assert main(["sweep", str(cfg), "--out", str(tmp_path / "o"), "--quiet"]) == 1
    assert read_rows(tmp_path / "o" / "results.jsonl") == ([], [])
    (failure,) = read_failures(tmp_path / "o").values()
    assert "NonFiniteError" in failure["error"] and "NaN" in failure["error"]
    assert "failed" in capsys.readouterr().err
    assert not list((tmp_path / "o").rglob("images/*.png"))  # nothing of the failed run was written


# -- 5. a sample-cache mismatch stops the sweep, here and on Ray ------------------------------------------------


def test_a_sample_cache_mismatch_stops_a_serial_sweep_naming_the_setting(tmp_path, monkeypatch):
    from jaxss.sampling.sas import SampleCache

    monkeypatch.setenv("JAXSS_CACHE", str(tmp_path / "cache"))
    real = SampleCache.render

    def off_by_one(self, *a, **k):
        r = real(self, *a, **k)
        return dataclasses.replace(r, image=np.clip(r.image + 1.0 / 255.0, 0, 1))

    monkeypatch.setattr(SampleCache, "render", off_by_one)
    cfg = tmp_path / "s.toml"
    cfg.write_text(SAS)
    with pytest.raises(CacheMismatch, match=r"fence, sas .*'tau': 0\.1"):
        sweep(cfg, tmp_path / "o", progress=False, retime_frames=0)
    assert read_rows(tmp_path / "o" / "results.jsonl") == ([], [])
    assert not (tmp_path / "o" / FAILED).exists()  # no failed run to retry: the code is at fault


def test_on_ray_a_mismatch_stops_the_sweep_and_a_foreign_row_fails_its_run(monkeypatch):
    import jaxss.study._cluster as cl

    run = {"scene": "fence", "method": "grid", "spp": 1, "width": 32, "height": 32}
    digest = provenance.source_digest()
    row = {"hash": run_hash(run), "source_digest": digest, "timed_on": {}}
    assert judge({"row": row, "files": {}}, run, digest) == ("row", None)
    verdict, why = judge({"row": {**row, "hash": "0" * 16}, "files": {}}, run, digest)
    assert verdict == "fail" and "differ" in why and run_hash(run) in why
    verdict, why = judge({"row": {**row, "source_digest": "f" * 16}, "files": {}}, run, digest)
    assert verdict == "fail" and "f" * 16 in why
    assert judge({"hash": "x", "error": "ValueError: boom", "where": {}}, run, digest) == ("fail", "ValueError: boom")
    # the worker sends a mismatch as a stop, and the driver stops on it
    monkeypatch.setattr(cl, "_where", lambda timers: {"host": "h"})
    monkeypatch.setattr(cl, "scene_state", lambda *a, **k: None)

    def mismatch(*a, **k):
        raise CacheMismatch("run 1 (fence, sas {'tau': 0.1}): the sample cache's image differs")

    monkeypatch.setattr(cl, "execute", mismatch)
    (item,) = list(cl._runs([run], None, 1, []))
    assert item["stop"] and "CacheMismatch" in item["error"]
    with pytest.raises(CacheMismatch, match="tau"):
        judge(item, run, digest)


# -- 6. internal errors are not bad input ---------------------------------------------------------------------


def test_only_the_projects_input_errors_are_one_line_exit_2(monkeypatch, capsys):
    import argparse

    import jaxss.cli._main as cm

    def command(exc):
        def raise_it(args):
            raise exc

        class Parser:
            def parse_args(self, argv):
                return argparse.Namespace(func=raise_it, no_compile_cache=True)

        monkeypatch.setattr(cm, "build_parser", Parser)

    for exc in (SceneError("s.toml: camera: bad"), ConfigError("c.toml: fixed.width"), ReportError("r: none")):
        assert isinstance(exc, InputError)
        command(exc)
        assert main(["report", "x"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and str(exc) in err
    # a ValueError or OSError from inside NumPy, JAX or the file system is a fault of the program: it propagates
    # (Python prints its traceback and exits with status 1), never a one-line "bad input"
    for exc in (ValueError("operands could not be broadcast together"), OSError(28, "No space left on device")):
        command(exc)
        with pytest.raises(type(exc)):
            main(["report", "x"])


def test_compare_scores_the_file_it_is_given(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("JAXSS_CACHE", str(tmp_path / "cache"))
    from PIL import Image

    rng = np.random.default_rng(0)
    png = (rng.uniform(0, 1, (32, 32, 3)) * 255).astype(np.uint8)
    Image.fromarray(png).save(tmp_path / "x.png")
    np.savez(tmp_path / "x.npz", image=np.full((32, 32, 3), 0.5, np.float32))
    (tmp_path / "x.json").write_text(json.dumps({"scene": "fence"}))
    assert main(["compare", str(tmp_path / "x.png"), "--ref-spp", "4"]) == 0
    assert "8-bit PNG" in capsys.readouterr().out
    m_png = json.loads((tmp_path / "x.metrics.json").read_text())
    assert main(["compare", str(tmp_path / "x.npz"), "--ref-spp", "4"]) == 0
    assert "float image of the .npz" in capsys.readouterr().out
    m_npz = json.loads((tmp_path / "x.metrics.json").read_text())
    from jaxss.render import prepare
    from jaxss.sampling import reference

    ref = reference(prepare(get_scene("fence"), 32, 32), spp=4)
    assert m_png["ssim"] == pytest.approx(metrics.ssim(png.astype(np.float32) / 255.0, ref.image), abs=1e-12)
    assert m_npz["ssim"] == pytest.approx(metrics.ssim(np.full((32, 32, 3), 0.5), ref.image), abs=1e-6)
    assert not math.isclose(m_png["ssim"], m_npz["ssim"])
    (tmp_path / "bad.png").write_bytes(b"not a png")
    (tmp_path / "bad.json").write_text(json.dumps({"scene": "fence"}))
    assert main(["compare", str(tmp_path / "bad.png")]) == 2
    assert "bad.png: not a readable image" in capsys.readouterr().err


def test_a_cached_curve_is_reused_only_by_the_same_code_host_and_device(tmp_path, capsys):
    from jaxss.study._curves import CURVE_SOURCES, _settings_record, cached_curve_rows

    code, here = provenance.source_digest(CURVE_SOURCES), provenance.where()
    path = tmp_path / "curve.json"
    rows = [{"run": {"method": "grid", "spp": 1}, "ssim": 0.9, "run_seconds": 0.1}]
    settings = _settings_record()
    entry = {"code": code, "settings": settings, "rows": rows, "host": here["host"], "device": here["device"]}
    atomic.write_json(path, entry)
    assert cached_curve_rows(path, code, here) == rows
    for change in ({"host": "elsewhere"}, {"device": "gpu:H100"}, {"code": "0" * 16}, {"settings": settings[:2]}):
        atomic.write_json(path, {**entry, **change})
        assert cached_curve_rows(path, code, here) is None, change
    assert "study/_timing.py" in CURVE_SOURCES and "metrics.py" in CURVE_SOURCES
    path.write_text('{"code": ')
    assert cached_curve_rows(path, code, here) is None
    assert "unreadable cached curve" in capsys.readouterr().err
