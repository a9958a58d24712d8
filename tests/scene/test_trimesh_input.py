"""Meshes from Python and from files: `Scene.from_trimesh` and `read_mesh`, against trimesh's own loads."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from jaxss.scene import Camera, Material, Scene, SceneError, builtin_path, read_mesh

DUCK = builtin_path("duck").parent / "assets" / "duck.obj"
CAMERA = Camera(position=(0.0, 1.0, 5.0), look_at=(0.0, 0.5, 0.0), fov_deg=40.0)


def _crate(tmp_path):
    """A unit cube written as PLY."""
    trimesh.creation.box().export(tmp_path / "crate.ply")
    return tmp_path / "crate.ply"


def test_from_trimesh_makes_one_object_per_mesh_in_order(tmp_path):
    duck = trimesh.load(DUCK, force="mesh", process=False)
    assert duck.metadata.get("name") and len(duck.visual.uv) == len(duck.vertices)
    path = _crate(tmp_path)
    named, bare = trimesh.load(path, force="mesh", process=False), trimesh.load(path, force="mesh", process=False)
    named.metadata, bare.metadata = {"file_name": str(path)}, {}  # named after its file only; after nothing
    meshes = [duck, named, bare, duck]  # the last repeats the first's name
    mats = [
        Material(color=(0.9, 0.8, 0.1)),
        Material(kind="mirror"),
        Material(kind="glass"),
        Material(kind="unlit", color=(0.1, 0.2, 0.3)),
    ]
    scene = Scene.from_trimesh(meshes, CAMERA, materials=mats, ambient=(0.1, 0.1, 0.1), max_depth=2)
    # an object's index is its ObjectID: the meshes' order, each with its own material
    assert [o.name for o in scene.objects] == [duck.metadata["name"], "crate", "mesh2", "mesh3"]
    assert [o.material for o in scene.objects] == mats
    assert scene.camera == CAMERA and scene.ambient == (0.1, 0.1, 0.1) and scene.max_depth == 2
    for obj, m in zip(scene.objects, meshes, strict=True):
        assert obj.vertices.dtype == np.float64 and np.array_equal(obj.vertices, np.asarray(m.vertices))
        assert obj.faces.dtype == np.int32 and np.array_equal(obj.faces, np.asarray(m.faces))
        assert obj.normals is None
    assert np.array_equal(scene.objects[0].uvs, np.asarray(duck.visual.uv, np.float64))  # one per vertex: kept
    assert scene.objects[1].uvs is None and scene.objects[2].uvs is None
    assert scene.n_triangles == 2 * len(duck.faces) + 2 * 12
    # one material for all, or the default one
    assert scene.name == "python"  # the default name, whatever the meshes are called
    assert Scene.from_trimesh([bare], CAMERA, name="mine").name == "mine"
    shared = Scene.from_trimesh([duck, bare], CAMERA, materials=mats[1])
    assert [o.material for o in shared.objects] == [mats[1]] * 2
    assert [o.material for o in Scene.from_trimesh([bare], CAMERA).objects] == [Material()]


def test_from_trimesh_refuses_a_material_count_that_does_not_match_and_nan_vertices(tmp_path):
    crate = trimesh.load(_crate(tmp_path), force="mesh", process=False)
    with pytest.raises(SceneError, match="got 1 materials for 2 meshes"):
        Scene.from_trimesh([crate, crate], CAMERA, materials=[Material()])
    with pytest.raises(SceneError, match="got 3 materials for 2 meshes"):
        Scene.from_trimesh([crate, crate], CAMERA, materials=[Material()] * 3)
    bad = trimesh.Trimesh(np.array(crate.vertices), np.array(crate.faces), process=False)
    bad.vertices[5, 1] = np.nan
    with pytest.raises(SceneError, match="'mesh1': vertices contain NaN or Inf"):
        Scene.from_trimesh([crate, bad], CAMERA)


def test_read_mesh_gives_trimeshs_arrays_and_unit_smooth_normals(tmp_path):
    path = _crate(tmp_path)
    for file, uvs in ((DUCK, True), (path, False)):
        ref = trimesh.load(file, force="mesh", process=False)
        v, f, uv, n = read_mesh(file)
        assert v.dtype == np.float64 and np.array_equal(v, np.asarray(ref.vertices))
        assert f.dtype == np.int32 and np.array_equal(f, np.asarray(ref.faces)) and n is None
        assert (uv is not None) == uvs
        if uvs:
            assert np.array_equal(uv, np.asarray(ref.visual.uv, np.float64))
        v2, f2, uv2, n = read_mesh(str(file), smooth=True)
        assert np.array_equal(v2, v) and np.array_equal(f2, f)
        assert n.shape == v.shape and np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
        # outward: each normal leans towards the area-weighted normals of the faces around its vertex
        fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        around = np.zeros_like(v)
        np.add.at(around, f.ravel(), np.repeat(fn, 3, axis=0))
        assert np.all(np.sum(around * n, axis=1) > 0)
    # a cube's corner is met by three faces at right angles: its normal is the corner's diagonal
    v, _, _, n = read_mesh(path, smooth=True)
    assert np.allclose(n, np.sign(v) / np.sqrt(3.0), atol=1e-12)


def test_read_mesh_names_the_file_it_cannot_read(tmp_path):
    junk = tmp_path / "junk.ply"
    junk.write_bytes(np.random.default_rng(0).integers(0, 256, 512, dtype=np.uint8).tobytes())
    with pytest.raises(SceneError, match="cannot read mesh file") as info:
        read_mesh(junk)
    assert str(junk) in str(info.value)
    missing = tmp_path / "nowhere.obj"
    with pytest.raises(SceneError) as info:
        read_mesh(missing)
    assert str(missing) in str(info.value)
    (tmp_path / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    with pytest.raises(SceneError, match="1 vertices with NaN or Inf") as info:
        read_mesh(tmp_path / "nan.obj")
    assert str(tmp_path / "nan.obj") in str(info.value)
