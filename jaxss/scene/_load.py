"""Read scene files (TOML) into `jaxss.scene.Scene`: the file format, and `load_scene`.

A scene file looks like this (every key shown; optional ones are marked)::

    name = "whitted"                  # optional, default: the file name without .toml
    max_depth = 5                     # optional, default 4; reflection/refraction bounces (0 = primary only)
    ambient = [0.05, 0.05, 0.05]      # optional, linear RGB >= 0
    background = [0.2, 0.3, 0.5]      # optional, linear RGB >= 0 (what rays that miss everything see)

    [camera]                          # required; pinhole, vertical field of view
    position = [0, 1, 5]
    look_at = [0, 0, 0]
    up = [0, 1, 0]                    # optional, must not be parallel to look_at - position
    fov_deg = 45                      # optional, in (0, 180)

    [[lights]]                        # optional, any number
    kind = "point"                    # "point" (needs position) or "directional" (needs direction)
    position = [2, 5, 3]              # point only
    # direction = [-1, -2, -1]        # directional only: the way the light travels
    color = [1, 1, 1]                 # optional, linear RGB intensity >= 0
    shadows = true                    # optional

    [materials.floor]                 # optional named materials, referenced by objects
    kind = "phong"                    # optional: unlit | phong | mirror | glass (default phong)
    color = [1, 1, 1]                 # optional
    specular = [0.2, 0.2, 0.2]        # optional
    shininess = 32                    # optional, >= 0
    reflectance = 0.0                 # optional, in [0, 1]
    ior = 1.5                         # optional, >= 1
    texture = { kind = "checker", scale = 8, color_a = [0.9, 0.9, 0.9], color_b = [0.1, 0.1, 0.1] }
    # texture = { kind = "image", path = "assets/x.png", scale = 1 }   # path relative to this file

    [[objects]]                       # required: at least one object (an empty scene is an error)
    name = "floor"                    # optional, default "<primitive or mesh stem><index>"; unique
    primitive = "plane"               # a jaxss.scene.PRIMITIVES name, OR
    # mesh = "assets/bunny.ply"       # a mesh file read with trimesh, path relative to this file
    params = { size = [10, 10] }      # optional, primitives only: keyword arguments of the primitive
    material = "floor"                # optional: a name from [materials] or an inline table
    transform = { translate = [0, 0, 0], rotate_deg = [0, 0, 0], scale = 1.0 }   # optional
    normalize = false                 # optional, meshes only: fit into a unit cube at the origin first
    smooth = true                     # optional: smooth shading normals (see below)

Semantics:

- Objects get ObjectIDs in file order. Geometry is moved to world space when loaded: ``normalize`` (meshes
  only: centre the bounding box at the origin and scale its longest side to 1), then ``transform``: scale
  (one number or three, non-zero), rotate about X, then Y, then Z (degrees), translate. A mirroring
  transform (negative determinant) flips the face winding so faces keep facing outwards.
- ``smooth`` defaults to true for primitives (they bring their own normals; the box and wire are always
  flat) and false for meshes (flat shading); true on a mesh uses trimesh's vertex normals (those of the
  file where it has them), false on a primitive drops its normals.
- Meshes keep per-vertex UVs when the trimesh visual has them; a textured material needs UVs.
- Textures are looked up at ``uv * scale`` and repeat. UV (0, 0) is the bottom-left of an image (OBJ /
  OpenGL convention) while image row 0 is its top row, so the texel row is ``(1 - frac(v * scale)) * h``.
  Images are decoded from 8-bit sRGB to linear float32 with the exact sRGB transfer function.

Validation is strict: unknown keys at any level, wrong types, out-of-range values, unknown kinds and
undefined material names are errors, as are unreadable or invalid mesh and image files. Every error is a
`SceneError` whose message starts with the scene file's path and then the key path, e.g.
``scenes/x.toml: objects[2].material: unknown material 'foo' (known: floor, glass)``.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from jaxss.scene._reader import _TOP_KEYS, _describe, _join, _Reader
from jaxss.scene._types import Material, Scene, SceneError

# ----------------------------------------------------------------------------------------------------------
# entry point
# ----------------------------------------------------------------------------------------------------------


def load_scene(path) -> Scene:
    """Read a TOML scene file (the format is in this module's docstring) into a `Scene`.

    Args:
        path: the scene file (``str`` or ``Path``); mesh and image paths inside it are relative to its folder.

    Returns:
        The `Scene`, geometry in world space, ObjectIDs in file order.

    Raises:
        SceneError: unreadable or invalid TOML, an unknown or missing key, a wrong type or value, an unreadable
            mesh or image; the message starts with the file's path, then the key path.
    """
    path_str = str(path)
    file = Path(path)
    try:
        text = file.read_bytes()
    except OSError as exc:
        raise SceneError(f"{path_str}: cannot read scene file: {exc.strerror or exc}") from exc
    try:
        data = tomllib.loads(text.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise SceneError(f"{path_str}: not a UTF-8 text file: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path_str}: invalid TOML: {exc}") from exc

    r = _Reader(path=path_str, base=file.parent)
    r.table(data, "", _TOP_KEYS, required=("camera",))
    if "objects" not in data or data["objects"] == []:
        raise r.error("objects", "the scene is empty: give at least one [[objects]] table")

    name = r.string(data["name"], "name") if "name" in data else file.stem
    max_depth = r.integer(data["max_depth"], "max_depth", 0) if "max_depth" in data else 4
    kwargs = {}
    for key in ("ambient", "background"):
        if key in data:
            kwargs[key] = r.color(data[key], key)
    camera = r.camera(data["camera"])

    light_tables = r.array_of_tables(data.get("lights", []), "lights")
    lights = [r.light(item, _join("lights", i)) for i, item in enumerate(light_tables)]

    materials: dict[str, Material] = {}
    mats = data.get("materials", {})
    if not isinstance(mats, dict):
        raise r.error("materials", f"expected a table of named materials, got {_describe(mats)}")
    for mname, mvalue in mats.items():
        materials[mname] = r.material(mvalue, _join("materials", mname))

    objects = []
    seen: dict[str, int] = {}
    for i, item in enumerate(r.array_of_tables(data["objects"], "objects")):
        obj = r.obj(item, _join("objects", i), i, materials)
        if obj.name in seen:
            raise r.error(
                _join(_join("objects", i), "name"),
                f"duplicate object name {obj.name!r} (also objects[{seen[obj.name]}])",
            )
        seen[obj.name] = i
        objects.append(obj)

    try:
        return Scene(
            name=name,
            camera=camera,
            objects=tuple(objects),
            lights=tuple(lights),
            max_depth=max_depth,
            source=path_str,
            **kwargs,
        )
    except SceneError as exc:
        raise r.rewrap(exc, "", "") from exc
