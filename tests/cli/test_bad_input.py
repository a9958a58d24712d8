"""Bad input fails clearly, end to end: the command line exits with code 2 and one line that names the file,
key or value (argparse's own rejections add its usage line above it), and leaves nothing half-written (no
output, no temporary file)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from jaxss.cli import main

SCENE = """\
name = "t"
[camera]
position = [0, 1, 5]
look_at = [0, 0, 0]
up = [0, 1, 0]
fov_deg = 45

[[lights]]
kind = "point"
position = [2, 5, 3]

[materials.floor]
kind = "phong"
color = [1, 1, 1]

[[objects]]
name = "floor"
primitive = "plane"
params = { size = [10, 10] }
material = "floor"
"""


def mesh_object(name):
    return SCENE + f'\n[[objects]]\nname = "m"\nmesh = "{name}"\nmaterial = "floor"\n'


def textured(path):
    return SCENE.replace("color = [1, 1, 1]\n", f'color = [1, 1, 1]\ntexture = {{ kind = "image", path = "{path}" }}\n')


PLY_OOR = (
    "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
    "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n"
)

# (case id, scene text, {file name: content}, fragments the one-line message must contain)
SCENE_CASES = [
    ("missing mesh", mesh_object("nope.ply"), {}, ["objects[1].mesh", "nope.ply", "not found"]),
    (
        "unreadable mesh",
        mesh_object("junk.ply"),
        {"junk.ply": b"\x00\x01garbage" * 40},
        ["objects[1].mesh", "junk.ply"],
    ),
    ("NaN vertex", mesh_object("nan.obj"), {"nan.obj": "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n"}, ["nan.obj", "NaN"]),
    ("Inf vertex", mesh_object("inf.obj"), {"inf.obj": "v 0 0 0\nv 1 0 0\nv inf 1 0\nf 1 2 3\n"}, ["inf.obj", "Inf"]),
    ("no faces", mesh_object("empty.obj"), {"empty.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\n"}, ["empty.obj", "no faces"]),
    ("index out of range", mesh_object("oor.ply"), {"oor.ply": PLY_OOR}, ["oor.ply", "out of range", "7"]),
    ("empty scene", "objects = []\n" + SCENE.split("[[objects]]")[0], {}, ["objects", "empty"]),
    (
        "unknown material",
        SCENE.replace('material = "floor"', 'material = "marble"'),
        {},
        ["objects[0].material", "marble"],
    ),
    ("unknown material kind", SCENE.replace('kind = "phong"', 'kind = "velvet"'), {}, ["materials.floor", "velvet"]),
    ("unknown light", SCENE.replace('kind = "point"', 'kind = "area"'), {}, ["lights[0]", "area"]),
    (
        "unknown primitive",
        SCENE.replace('primitive = "plane"', 'primitive = "torus"'),
        {},
        ["objects[0].primitive", "torus"],
    ),
    ("unknown key", SCENE.replace("fov_deg = 45", "fov_deg = 45\nfovy = 45"), {}, ["camera.fovy", "unknown key"]),
    ("wrong type", SCENE.replace("fov_deg = 45", 'fov_deg = "wide"'), {}, ["camera.fov_deg", "wide"]),
    ("fov 0", SCENE.replace("fov_deg = 45", "fov_deg = 0"), {}, ["camera.fov_deg"]),
    ("fov 180", SCENE.replace("fov_deg = 45", "fov_deg = 180"), {}, ["camera.fov_deg"]),
    ("negative depth", "max_depth = -1\n" + SCENE, {}, ["max_depth", "-1"]),
    ("up parallel to view", SCENE.replace("up = [0, 1, 0]", "up = [0, 1, 5]"), {}, ["camera.up", "parallel"]),
    ("unreadable texture", textured("bad.png"), {"bad.png": b"\x89PNG\r\n\x1a\n" + b"\x00" * 40}, ["bad.png"]),
    ("missing texture", textured("gone.png"), {}, ["gone.png", "not found"]),
    ("not TOML", SCENE + "\n[camera\n", {}, ["invalid TOML"]),
]


def _files(root):
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())


def _one_line(capsys, *fragments):
    cap = capsys.readouterr()
    err = cap.err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("jaxss: error: ") and "Traceback" not in err
    for f in fragments:
        assert f in err, f"{f!r} not in {err!r}"
    return err


@pytest.mark.parametrize("case,text,files,fragments", SCENE_CASES, ids=[c[0] for c in SCENE_CASES])
def test_bad_scene_files_fail_with_one_line_and_write_nothing(case, text, files, fragments, tmp_path, capsys):
    for name, content in files.items():
        p = tmp_path / name
        p.write_bytes(content if isinstance(content, bytes) else content.encode())
    scene = tmp_path / "scene.toml"
    scene.write_text(text)
    before = _files(tmp_path)
    out = tmp_path / "out" / "img.png"
    assert main(["render", str(scene), "--out", str(out), "--width", "8", "--height", "8"]) == 2
    err = _one_line(capsys, *fragments)
    assert "scene.toml" in err or any(n in err for n in files)  # names the file
    assert _files(tmp_path) == before  # nothing written, not even a temporary file


@pytest.mark.parametrize(
    "argv,fragments",
    [
        (["render", "fence", "--width", "-4"], ["--width", "-4"]),
        (["render", "fence", "--height", "0"], ["--height", "0"]),
        (["render", "fence", "--method", "sas", "--tau", "-0.1"], ["--tau", "-0.1"]),
        (["render", "fence", "--method", "sas", "--variant", "magic"], ["--variant", "magic"]),
        (["render", "fence", "--method", "sas", "--measure", "hue"], ["--measure", "hue"]),
        (["render", "fence", "--method", "sas", "--time-per-frame", "-1"], ["--time-per-frame"]),
        (["render", "nowhere"], ["nowhere"]),
        (["report", "missing/results.jsonl"], ["missing/results.jsonl"]),
        (["sweep", "missing.toml"], ["missing.toml"]),
    ],
    ids=["width", "height", "tau", "variant", "measure", "time budget", "scene", "report", "sweep"],
)
def test_bad_arguments_fail_with_one_line(argv, fragments, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    try:
        code = main(argv + (["--out", str(tmp_path / "o" / "x.png")] if argv[0] == "render" else []))
    except SystemExit as exc:  # argparse rejects some values itself, with its own usage line
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and all(f in err for f in fragments), err
    assert err.splitlines()[-1].startswith(("jaxss: error:", "usage:", "jaxss ")), err
    assert not (tmp_path / "o").exists()


STUDY = """\
name = "tiny"
[fixed]
width = 32
height = 32
repeats = 1
ref_spp = 4
[study]
scenes = ["fence"]
[[study.methods]]
name = "grid"
spp = [1, 4]
"""


@pytest.mark.parametrize(
    "old,new,fragments",
    [
        ("repeats = 1", "repeats = 1\nrepeat = 3", ["fixed.repeat", "unknown key"]),
        ("width = 32", "width = -8", ["fixed.width", "-8"]),
        ("width = 32", 'width = "8"', ["fixed.width", "'8'"]),
        ("width = 32", "width = 8", ["fixed.width", "at least 16"]),
        ('scenes = ["fence"]', 'scenes = ["fence", "attic"]', ["study.scenes", "attic"]),
        ('name = "grid"\nspp = [1, 4]', 'name = "sas"\ntau = [0.1, -0.5]', ["tau", "-0.5"]),
        ("ref_spp = 4", 'ref_spp = 4\n[smoke]\nscenes = "fence"', ["smoke.scenes", "expected a non-empty list"]),
    ],
    ids=[
        "unknown key",
        "negative resolution",
        "wrong type",
        "too small",
        "unknown scene",
        "negative threshold",
        "smoke scenes not a list",
    ],
)
def test_bad_study_configs_fail_with_one_line(old, new, fragments, tmp_path, capsys):
    cfg = tmp_path / "study.toml"
    cfg.write_text(STUDY.replace(old, new))
    assert main(["sweep", str(cfg), "--out", str(tmp_path / "res"), "--quiet"]) == 2
    _one_line(capsys, "study.toml", *fragments)
    assert not (tmp_path / "res").exists()


def test_a_cut_off_results_file_is_reported_and_the_sweep_carries_on(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("JAXSS_CACHE", str(tmp_path / "cache"))
    cfg = tmp_path / "study.toml"
    cfg.write_text(STUDY)
    res = tmp_path / "res"
    assert main(["sweep", str(cfg), "--out", str(res), "--quiet"]) == 0
    rows = (res / "results.jsonl").read_text().splitlines()
    assert len(rows) == 2
    # the second row was cut off in the middle, and a garbage line was appended
    (res / "results.jsonl").write_text(rows[0] + "\n" + rows[1][: len(rows[1]) // 2] + "\n{]garbage\n")
    capsys.readouterr()
    assert main(["sweep", str(cfg), "--out", str(res), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert err.count("results.jsonl:2") == 1 and err.count("results.jsonl:3") == 1 and "corrupt or cut-off" in err
    again = [json.loads(x) for x in (res / "results.jsonl").read_text().splitlines()]
    assert len(again) == 2 and again[0] == json.loads(rows[0])  # the good row kept as it was, the lost one redone
    assert {r["run"]["spp"] for r in again} == {1, 4}
    # a report of a file with nothing usable is one clear line
    bad = tmp_path / "bad.jsonl"
    bad.write_text("{not json\n")
    assert main(["report", str(bad)]) == 2
    _one_line(capsys, "bad.jsonl", "no result rows")
    assert not (tmp_path / "report").exists()


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nan_or_inf_vertices_in_a_python_scene_are_refused(bad):
    from jaxss.scene import Material, Object, SceneError

    v = np.array([[0, 0, 0], [1, 0, 0], [0, bad, 0]], float)
    with pytest.raises(SceneError, match="NaN or Inf"):
        Object("o", v, np.array([[0, 1, 2]]), Material())
