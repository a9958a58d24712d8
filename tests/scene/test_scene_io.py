"""Scene files, primitives, transforms and built-in scenes (host side, NumPy only)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from PIL import Image

from jaxss import scene as P
from jaxss.scene import (
    BUILTIN_SCENES,
    DEFAULT_SCENE,
    SceneError,
    builtin_path,
    get_scene,
    list_builtins,
    load_scene,
    read_image,
    srgb_to_linear,
)

# ----------------------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------------------

BASE = """\
name = "t"
ambient = [0.05, 0.05, 0.05]
background = [0.2, 0.3, 0.5]

[camera]
position = [0, 1, 5]
look_at = [0, 0, 0]
up = [0, 1, 0]
fov_deg = 45

[[lights]]
kind = "point"
position = [2, 5, 3]
color = [1, 1, 1]
shadows = true

[materials.floor]
kind = "phong"
color = [1, 1, 1]

[materials.glass]
kind = "glass"
ior = 1.5

[[objects]]
name = "floor"
primitive = "plane"
params = { size = [10, 10] }
material = "floor"
"""


def write(tmp_path, text: str, name: str = "scene.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def expect_error(path, *fragments: str) -> str:
    with pytest.raises(SceneError) as info:
        load_scene(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: "), msg
    for fragment in fragments:
        assert fragment in msg, f"{fragment!r} not in {msg!r}"
    return msg


def with_mesh(mesh_name: str, extra: str = "") -> str:
    return BASE + f'\n[[objects]]\nname = "m"\nmesh = "{mesh_name}"\nmaterial = "floor"\n{extra}'


def signed_volume(v, f) -> float:
    tri = np.asarray(v)[np.asarray(f)]
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


def merged(v, f) -> trimesh.Trimesh:
    m = trimesh.Trimesh(vertices=v, faces=f, process=False)
    m.merge_vertices()
    return m


# ----------------------------------------------------------------------------------------------------------
# primitives
# ----------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, kwargs, volume, rel",
    [
        ("box", {"size": (1.0, 2.0, 3.0)}, 6.0, 1e-12),
        ("sphere", {"radius": 1.5}, 4.0 / 3.0 * np.pi * 1.5**3, 0.02),
        ("sphere", {"radius": 1.0, "segments": 3, "rings": 2}, None, None),
        ("sphere", {"radius": 0.3, "segments": 7, "rings": 5}, None, None),
        ("cylinder", {"radius": 0.5, "height": 2.0}, np.pi * 0.25 * 2.0, 0.01),
        ("cylinder", {"radius": 0.5, "height": 2.0, "segments": 5}, None, None),
        ("wire", {"p0": (0.0, 0.0, 0.0), "p1": (1.0, 2.0, 3.0), "radius": 0.01}, None, None),
        ("wire", {"p0": (1.0, 0.0, 0.0), "p1": (-2.0, 0.0, 0.0), "radius": 0.1, "segments": 8}, None, None),
        ("wire", {"p0": (0.0, 0.0, 0.0), "p1": (0.0, 0.0, -1.0), "radius": 0.1}, None, None),
    ],
)
def test_closed_primitives_watertight_and_outward(name, kwargs, volume, rel):
    v, f, uv, n = P.PRIMITIVES[name](**kwargs)
    assert v.dtype == np.float64 and f.dtype == np.int32 and uv.dtype == np.float64
    assert v.shape[1] == 3 and f.shape[1] == 3 and uv.shape == (v.shape[0], 2)
    assert n is None or n.shape == v.shape
    assert f.min() >= 0 and f.max() < v.shape[0]
    m = merged(v, f)
    assert m.is_watertight and m.is_winding_consistent
    vol = signed_volume(v, f)
    assert vol > 0.0
    if volume is not None:
        assert vol == pytest.approx(volume, rel=rel)
    # no degenerate triangles (poles are fans, not slivers)
    area = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    assert area.min() > 0.0


def test_sphere_seam_and_poles_are_bitwise_shared():
    segments, rings = 12, 7
    v, f, uv, n = P.sphere(2.0, segments=segments, rings=rings)
    assert f.shape[0] == 2 * segments * (rings - 1)
    # duplicated vertices (seam column, pole copies) coincide exactly, so exact dedup gives the true count
    assert np.unique(v, axis=0).shape[0] == segments * (rings - 1) + 2
    assert np.allclose(np.linalg.norm(v, axis=1), 2.0)
    assert np.allclose(n, v / 2.0)
    assert np.all(np.einsum("ij,ij->i", n, v) > 0)  # outward normals
    assert uv.min() >= 0.0 and uv.max() <= 1.0
    assert merged(v, f).is_watertight


def test_cylinder_normals_and_open_variant():
    v, f, uv, n = P.cylinder(0.5, 2.0, segments=16)
    assert n is not None and np.allclose(np.linalg.norm(n, axis=1), 1.0)
    assert np.allclose(v[:, 1].min(), -1.0) and np.allclose(v[:, 1].max(), 1.0)
    side = np.abs(n[:, 1]) < 0.5
    assert np.allclose(n[side], v[side] * np.array([2.0, 0.0, 2.0]))  # radial side normals
    assert f.shape[0] == 4 * 16
    vo, fo, _, _ = P.cylinder(0.5, 2.0, segments=16, caps=False)
    assert fo.shape[0] == 2 * 16
    mo = merged(vo, fo)
    assert not mo.is_watertight and mo.is_winding_consistent


def test_plane_faces_up_with_uvs():
    v, f, uv, n = P.plane(size=(4.0, 2.0))
    assert f.shape == (2, 3)
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    assert np.all(cross[:, 1] > 0) and np.allclose(cross[:, [0, 2]], 0)
    assert np.allclose(n, [0.0, 1.0, 0.0])
    assert np.allclose(v[:, 1], 0.0)
    assert np.allclose(v.min(0), [-2.0, 0.0, -1.0]) and np.allclose(v.max(0), [2.0, 0.0, 1.0])
    assert uv.min() == 0.0 and uv.max() == 1.0
    # u grows with +x, v grows towards -z
    assert np.allclose(uv[:, 0], v[:, 0] / 4.0 + 0.5) and np.allclose(uv[:, 1], 0.5 - v[:, 2] / 2.0)


def test_box_flat_with_per_face_uvs():
    v, f, uv, n = P.box((2.0, 2.0, 2.0))
    assert v.shape == (24, 3) and f.shape == (12, 3) and n is None
    assert set(np.unique(uv)) == {0.0, 1.0}
    # every face's normal is an axis and points away from the centre
    cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    centre = v[f].mean(1)
    assert np.all(np.einsum("ij,ij->i", cross, centre) > 0)


@pytest.mark.parametrize(
    "fn, kwargs, fragment",
    [
        (P.sphere, {"radius": -1.0}, "radius"),
        (P.sphere, {"radius": 1.0, "segments": 2}, "segments"),
        (P.box, {"size": (1.0, 2.0)}, "size"),
        (P.plane, {"size": (1.0, 0.0)}, "size"),
        (P.cylinder, {"height": "tall"}, "height"),
        (P.wire, {"p0": (0, 0, 0), "p1": (0, 0, 0)}, "p1"),
    ],
)
def test_primitive_argument_errors(fn, kwargs, fragment):
    with pytest.raises(ValueError, match=fragment):
        fn(**kwargs)


# ----------------------------------------------------------------------------------------------------------
# transforms
# ----------------------------------------------------------------------------------------------------------


def test_transform_order_scale_rotate_xyz_translate():
    # X first: +y -> +z, then Y: +z -> +x
    m = P.transform_matrix(rotate_deg=(90, 90, 0))
    assert np.allclose(m[:3, :3] @ [0, 1, 0], [1, 0, 0], atol=1e-12)
    # Y then Z: +x -> -z (Y 90) -> -z (Z leaves z)
    m = P.transform_matrix(rotate_deg=(0, 90, 90))
    assert np.allclose(m[:3, :3] @ [1, 0, 0], [0, 0, -1], atol=1e-12)
    # Z alone: +x -> +y (right-handed)
    assert np.allclose(P.transform_matrix(rotate_deg=(0, 0, 90))[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    # scale before translate
    m = P.transform_matrix(translate=(1, 2, 3), scale=2.0)
    v, _ = P.apply_transform(m, np.array([[1.0, 0.0, 0.0]]))
    assert np.allclose(v, [[3.0, 2.0, 3.0]])
    m = P.transform_matrix(scale=(1, 2, 3))
    assert np.allclose(np.diag(m), [1, 2, 3, 1])
    with pytest.raises(ValueError, match="scale"):
        P.transform_matrix(scale=(1, 0, 1))


def test_normals_use_inverse_transpose():
    v, _, _, n = P.sphere(1.0, segments=16, rings=8)
    a, b, c = 1.0, 3.0, 0.5
    m = P.transform_matrix(translate=(5, -1, 2), rotate_deg=(0, 0, 0), scale=(a, b, c))
    w, wn = P.apply_transform(m, v, n)
    p = w - [5, -1, 2]
    expect = p / np.array([a * a, b * b, c * c])  # gradient of the ellipsoid
    expect /= np.linalg.norm(expect, axis=1, keepdims=True)
    assert np.allclose(wn, expect)
    assert np.allclose(np.linalg.norm(wn, axis=1), 1.0)
    # rotation keeps normals attached to their points
    m = P.transform_matrix(rotate_deg=(30, -40, 75))
    w, wn = P.apply_transform(m, v, n)
    assert np.allclose(wn, w)
    assert P.apply_transform(m, v)[1] is None


# ----------------------------------------------------------------------------------------------------------
# loading valid files
# ----------------------------------------------------------------------------------------------------------


def test_base_scene_loads(tmp_path):
    scene = load_scene(write(tmp_path, BASE))
    assert scene.name == "t" and scene.max_depth == 4 and scene.source == str(tmp_path / "scene.toml")
    assert scene.background == (0.2, 0.3, 0.5)
    assert len(scene.objects) == 1 and scene.objects[0].material.kind == "phong"
    assert scene.lights[0].kind == "point" and scene.lights[0].shadows


def test_an_empty_scene_is_an_error(tmp_path):
    head = BASE.split("[[objects]]")[0]
    expect_error(write(tmp_path, "objects = []\n" + head), "objects", "empty")  # top-level keys before tables
    expect_error(write(tmp_path, head, "none.toml"), "objects", "empty")


def test_transform_inline_material_and_mirroring(tmp_path):
    text = (
        BASE
        + """
[[objects]]
name = "b"
primitive = "box"
params = { size = [1, 1, 1] }
material = { kind = "mirror", reflectance = 0.5 }
transform = { translate = [1, 2, 3], rotate_deg = [0, 45, 0], scale = [-1, 2, 1] }
"""
    )
    obj = load_scene(write(tmp_path, text)).objects[1]
    assert obj.material.kind == "mirror" and obj.material.reflectance == 0.5
    assert np.allclose(obj.vertices.mean(0), [1, 2, 3])
    assert signed_volume(obj.vertices - [1, 2, 3], obj.faces) == pytest.approx(2.0)  # winding flipped back


def test_mesh_loading_relative_path_normalize_smooth(tmp_path):
    (tmp_path / "assets").mkdir()
    trimesh.creation.box(extents=(2.0, 4.0, 1.0)).export(tmp_path / "assets" / "b.ply")
    text = with_mesh("assets/b.ply", "normalize = true\nsmooth = true\n")
    obj = load_scene(write(tmp_path, text)).objects[1]
    assert np.allclose(obj.vertices.min(0), [-0.25, -0.5, -0.125])
    assert np.allclose(obj.vertices.max(0), [0.25, 0.5, 0.125])
    assert obj.normals is not None and obj.uvs is None
    flat = load_scene(write(tmp_path, with_mesh("assets/b.ply"), "flat.toml")).objects[1]
    assert flat.normals is None


def test_image_texture_is_linearised(tmp_path):
    img = np.array([[[0, 128, 255], [10, 200, 64]]], dtype=np.uint8)
    Image.fromarray(img).save(tmp_path / "t.png")
    lin = read_image(tmp_path / "t.png")
    assert lin.dtype == np.float32 and lin.shape == (1, 2, 3)
    assert np.allclose(lin, srgb_to_linear(img / 255.0), atol=1e-7)
    assert float(srgb_to_linear(0.5)) == pytest.approx(0.21404114, abs=1e-7)
    assert float(srgb_to_linear(0.04045)) == pytest.approx(0.04045 / 12.92)
    assert srgb_to_linear(0.0) == 0.0 and srgb_to_linear(1.0) == pytest.approx(1.0)
    text = BASE.replace(
        "color = [1, 1, 1]\n\n[materials.glass]",
        'texture = { kind = "image", path = "t.png", scale = 2 }\n\n[materials.glass]',
    )
    tex = load_scene(write(tmp_path, text)).objects[0].material.texture
    assert tex.kind == "image" and tex.scale == 2.0 and np.array_equal(tex.image, lin)


# ----------------------------------------------------------------------------------------------------------
# invalid files
# ----------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "old, new, fragments",
    [
        ('name = "t"', 'name = "t"\ncolour = [1, 1, 1]', ["colour", "unknown key"]),
        ("fov_deg = 45", "fov_deg = 45\nfovy = 45", ["camera.fovy", "unknown key", "fov_deg"]),
        ("shadows = true", "shadows = true\nradius = 0.1", ["lights[0].radius", "unknown key"]),
        ('kind = "glass"', 'kind = "glass"\nroughness = 0.1', ["materials.glass.roughness", "unknown key"]),
        ('material = "floor"', 'material = "floor"\nvisible = false', ["objects[0].visible", "unknown key"]),
        (
            "size = [10, 10] }",
            "size = [10, 10], subdivisions = 4 }",
            ["objects[0].params.subdivisions", "unknown parameter", "'plane'"],
        ),
        (
            'material = "floor"',
            'material = "floor"\ntransform = { rotate = [0, 1, 0] }',
            ["objects[0].transform.rotate", "unknown key"],
        ),
        (
            "color = [1, 1, 1]\n\n[materials.glass]",
            'color = [1, 1, 1]\ntexture = { kind = "checker", size = 3 }\n\n[materials.glass]',
            ["materials.floor.texture.size", "unknown key"],
        ),
    ],
)
def test_unknown_keys(tmp_path, old, new, fragments):
    assert old in BASE
    expect_error(write(tmp_path, BASE.replace(old, new, 1)), *fragments)


@pytest.mark.parametrize(
    "old, new, fragments",
    [
        ("fov_deg = 45", 'fov_deg = "45"', ["camera.fov_deg", "expected a number", "'45'"]),
        ("position = [0, 1, 5]", "position = [0, 1]", ["camera.position", "expected 3 numbers", "[0, 1]"]),
        ("position = [0, 1, 5]", 'position = [0, "a", 5]', ["camera.position[1]", "'a'"]),
        ("shadows = true", "shadows = 1", ["lights[0].shadows", "true or false", "1"]),
        ('name = "t"', "name = 3", ["name", "expected a string", "3"]),
        ('name = "t"', 'name = "t"\nmax_depth = 2.5', ["max_depth", "integer", "2.5"]),
        ("ior = 1.5", "ior = true", ["materials.glass.ior", "expected a number", "True"]),
        ("[materials.floor]", "[materials.floor]\nshininess = [1]", ["materials.floor.shininess", "[1]"]),
        ('material = "floor"', "material = 3", ["objects[0].material", "material name or a table", "3"]),
        ("size = [10, 10]", 'size = "big"', ["objects[0].params.size", "'big'"]),
        ("size = [10, 10]", "size = [10, -1]", ["objects[0].params.size", "> 0"]),
        (
            'material = "floor"',
            'material = "floor"\ntransform = { scale = "x" }',
            ["objects[0].transform.scale", "'x'"],
        ),
        (
            'material = "floor"',
            'material = "floor"\ntransform = { scale = 0 }',
            ["objects[0].transform.scale", "non-zero"],
        ),
    ],
)
def test_wrong_types(tmp_path, old, new, fragments):
    assert old in BASE
    expect_error(write(tmp_path, BASE.replace(old, new, 1)), *fragments)


@pytest.mark.parametrize("fov", ["0", "180", "-5", "200.5"])
def test_fov_out_of_range(tmp_path, fov):
    expect_error(write(tmp_path, BASE.replace("fov_deg = 45", f"fov_deg = {fov}")), "camera.fov_deg", fov, "(0, 180)")


@pytest.mark.parametrize(
    "old, new, fragments",
    [
        ('name = "t"', 'name = "t"\nmax_depth = -1', ["max_depth", ">= 0", "-1"]),
        (
            '[materials.floor]\nkind = "phong"',
            '[materials.floor]\nkind = "metal"',
            ["materials.floor.kind", "unknown material kind 'metal'", "phong"],
        ),
        ('kind = "point"', 'kind = "spot"', ["lights[0].kind", "unknown light kind 'spot'", "directional"]),
        (
            'primitive = "plane"',
            'primitive = "cone"',
            ["objects[0].primitive", "unknown primitive 'cone'", "sphere"],
        ),
        (
            'material = "floor"',
            'material = "foo"',
            ["objects[0].material", "unknown material 'foo'", "(known: floor, glass)"],
        ),
        ("ior = 1.5", "ior = 0.9", ["materials.glass.ior", ">= 1", "0.9"]),
        ("color = [1, 1, 1]\nshadows", "color = [1, -1, 1]\nshadows", ["lights[0].color", ">= 0"]),
        ("background = [0.2, 0.3, 0.5]", "background = [0.2, -0.3, 0.5]", ["background", ">= 0"]),
        (
            "[materials.floor]",
            "[materials.floor]\nreflectance = 1.5",
            ["materials.floor.reflectance", "[0, 1]"],
        ),
        ("[materials.floor]", "[materials.floor]\nshininess = -2", ["materials.floor.shininess", ">= 0"]),
        (
            "color = [1, 1, 1]\n\n[materials.glass]",
            'color = [1, 1, 1]\ntexture = { kind = "noise" }\n\n[materials.glass]',
            ["materials.floor.texture.kind", "unknown texture kind 'noise'", "checker"],
        ),
        (
            "color = [1, 1, 1]\n\n[materials.glass]",
            'color = [1, 1, 1]\ntexture = { kind = "checker", scale = 0 }\n\n[materials.glass]',
            ["materials.floor.texture.scale", "> 0"],
        ),
        (
            'kind = "point"\nposition = [2, 5, 3]',
            'kind = "directional"\nposition = [2, 5, 3]',
            ["lights[0].position", "unknown key"],
        ),
        (
            'kind = "point"\nposition = [2, 5, 3]',
            'kind = "directional"\ndirection = [0, 0, 0]',
            ["lights[0].direction", "zero"],
        ),
        ('kind = "point"\nposition = [2, 5, 3]', 'kind = "point"', ["lights[0].position", "missing"]),
        ('primitive = "plane"', 'primitive = "plane"\nmesh = "x.ply"', ["objects[0]", "not both"]),
        (
            'primitive = "plane"',
            'primitive = "plane"\nnormalize = true',
            ["objects[0].normalize", "only meshes"],
        ),
        (
            'name = "floor"',
            'name = "floor"\n[[objects]]\nname = "floor"\nprimitive = "box"\n[[x]]',
            ["x", "unknown key"],
        ),
        (
            "[[objects]]",
            '[[objects]]\nname = "twin"\nprimitive = "box"\n[[objects]]\nname = "twin"\nprimitive = "box"\n[[objects]]',
            ["objects[1].name", "duplicate object name 'twin'", "objects[0]"],
        ),
    ],
)
def test_bad_values(tmp_path, old, new, fragments):
    assert old in BASE
    expect_error(write(tmp_path, BASE.replace(old, new, 1)), *fragments)


def test_camera_up_parallel_to_view(tmp_path):
    text = BASE.replace("look_at = [0, 0, 0]", "look_at = [0, -4, 5]").replace("up = [0, 1, 0]", "up = [0, 2, 0]")
    expect_error(write(tmp_path, text), "camera.up", "parallel")
    text = BASE.replace("look_at = [0, 0, 0]", "look_at = [0, 1, 5]")
    expect_error(write(tmp_path, text, "same.toml"), "camera.look_at")


def test_invalid_toml_and_missing_file(tmp_path):
    expect_error(write(tmp_path, BASE + "\n[camera\n"), "invalid TOML")
    missing = tmp_path / "missing.toml"
    with pytest.raises(SceneError, match="cannot read scene file") as info:
        load_scene(missing)
    assert str(info.value).startswith(str(missing))


def test_missing_mesh_file(tmp_path):
    expect_error(write(tmp_path, with_mesh("nope.ply")), "objects[1].mesh", "not found", "nope.ply")


@pytest.mark.parametrize("suffix", ["ply", "obj", "stl"])
def test_unreadable_mesh(tmp_path, suffix):
    rng = np.random.default_rng(0)
    (tmp_path / f"garbage.{suffix}").write_bytes(rng.integers(0, 256, 512, dtype=np.uint8).tobytes())
    expect_error(write(tmp_path, with_mesh(f"garbage.{suffix}")), "objects[1].mesh", f"garbage.{suffix}")


def test_mesh_with_nan_vertex(tmp_path):
    (tmp_path / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    expect_error(write(tmp_path, with_mesh("nan.obj")), "objects[1].mesh", "nan.obj", "NaN")


def test_mesh_with_out_of_range_index(tmp_path):
    ply = (
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
        "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n"
    )
    (tmp_path / "oor.ply").write_text(ply)
    expect_error(write(tmp_path, with_mesh("oor.ply")), "objects[1].mesh", "oor.ply", "out of range", "7")
    # OBJ files with bad indices fail inside the reader: still an error naming the file
    (tmp_path / "oor.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n")
    expect_error(write(tmp_path, with_mesh("oor.obj"), "obj.toml"), "objects[1].mesh", "oor.obj")


def test_mesh_without_faces(tmp_path):
    (tmp_path / "empty.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    expect_error(write(tmp_path, with_mesh("empty.obj")), "objects[1].mesh", "empty.obj", "no faces")


def test_textured_material_needs_uvs(tmp_path):
    trimesh.creation.box().export(tmp_path / "b.ply")
    img = np.zeros((2, 2, 3), np.uint8)
    Image.fromarray(img).save(tmp_path / "t.png")
    text = with_mesh("b.ply").replace(
        'mesh = "b.ply"\nmaterial = "floor"',
        'mesh = "b.ply"\nmaterial = { texture = { kind = "image", path = "t.png" } }',
    )
    expect_error(write(tmp_path, text), "objects[1].material", "no UVs", "b.ply")


@pytest.mark.parametrize("content", [b"not an image at all", b"\x89PNG\r\n\x1a\n" + b"\x00" * 40])
def test_unreadable_texture(tmp_path, content):
    (tmp_path / "bad.png").write_bytes(content)
    text = BASE.replace(
        "color = [1, 1, 1]\n\n[materials.glass]",
        'color = [1, 1, 1]\ntexture = { kind = "image", path = "bad.png" }\n\n[materials.glass]',
    )
    expect_error(write(tmp_path, text), "materials.floor.texture.path", "bad.png", "cannot read image")


def test_missing_texture_and_image_without_path(tmp_path):
    text = BASE.replace(
        "color = [1, 1, 1]\n\n[materials.glass]",
        'color = [1, 1, 1]\ntexture = { kind = "image", path = "nope.png" }\n\n[materials.glass]',
    )
    expect_error(write(tmp_path, text), "materials.floor.texture.path", "not found", "nope.png")
    text = BASE.replace(
        "color = [1, 1, 1]\n\n[materials.glass]",
        'color = [1, 1, 1]\ntexture = { kind = "image" }\n\n[materials.glass]',
    )
    expect_error(write(tmp_path, text, "nopath.toml"), "materials.floor.texture.path", "missing")


# ----------------------------------------------------------------------------------------------------------
# built-in scenes
# ----------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(BUILTIN_SCENES))
def test_builtin_scenes_load(name):
    path = builtin_path(name)
    assert path.is_file()
    scene = get_scene(name)
    assert scene.name == name and scene.source == str(path)
    assert scene.objects and scene.lights and scene.n_triangles > 0
    for obj in scene.objects:
        if obj.material.texture is not None:
            assert obj.uvs is not None
            if obj.material.texture.kind == "image":
                img = obj.material.texture.image
                assert img.dtype == np.float32 and 0.0 <= img.min() and img.max() <= 1.0
    # the camera looks at the geometry: the look-at point lies inside (or near) the scene bounds
    lo, hi = scene.bounds()
    assert np.all(np.asarray(scene.camera.look_at) >= lo - 1.0) and np.all(np.asarray(scene.camera.look_at) <= hi + 1.0)
    assert get_scene(path).n_triangles == scene.n_triangles
    assert get_scene(str(path)).n_triangles == scene.n_triangles


def test_builtin_scene_contents():
    assert DEFAULT_SCENE in BUILTIN_SCENES and list_builtins() == list(BUILTIN_SCENES)
    bunny = get_scene("bunny")
    assert 99_785 <= bunny.n_triangles < 100_000
    assert bunny.lights[0].shadows and bunny.objects[1].normals is not None
    assert bunny.objects[1].vertices[:, 1].min() == pytest.approx(0.0, abs=1e-3)  # resting on the floor
    whitted = get_scene("whitted")
    kinds = {o.material.kind for o in whitted.objects}
    assert {"mirror", "glass"} <= kinds and whitted.max_depth == 5
    assert any(o.material.texture is not None and o.material.texture.kind == "checker" for o in whitted.objects)
    assert next(o for o in whitted.objects if o.material.kind == "glass").material.ior == 1.5
    fence = get_scene("fence")
    assert len(fence.objects) > 10
    shadows = get_scene("shadows")
    assert sum(light.shadows for light in shadows.lights) >= 2
    texture = get_scene("texture")
    assert not any(light.shadows for light in texture.lights)
    duck = get_scene("duck")
    assert duck.objects[1].uvs is not None and duck.objects[1].material.texture.kind == "image"


def test_unknown_builtin():
    with pytest.raises(SceneError, match="unknown scene 'teapot'") as info:
        get_scene("teapot")
    for name in BUILTIN_SCENES:
        assert name in str(info.value)
    with pytest.raises(SceneError, match="bunny"):
        builtin_path("teapot")
