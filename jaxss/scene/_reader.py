"""The strict reader of scene-file tables: every key checked, every error naming the file and the key path.

This module owns validation of the TOML tables described in `jaxss.scene._load` and their conversion into the
scene types; `load_scene` drives it. It knows nothing of JAX.
"""

from __future__ import annotations

import inspect
import numbers
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jaxss.scene._files import _read_image, _read_mesh
from jaxss.scene._primitives import PRIMITIVES
from jaxss.scene._transform import apply_transform, transform_matrix
from jaxss.scene._types import (
    LIGHT_KINDS,
    MATERIAL_KINDS,
    TEXTURE_KINDS,
    Camera,
    Light,
    Material,
    Object,
    SceneError,
    Texture,
)

_TOP_KEYS = ("name", "max_depth", "ambient", "background", "camera", "lights", "materials", "objects")
_CAMERA_KEYS = ("position", "look_at", "up", "fov_deg")
_LIGHT_KEYS = {
    "point": ("kind", "position", "color", "shadows"),
    "directional": ("kind", "direction", "color", "shadows"),
}
_MATERIAL_KEYS = ("kind", "color", "specular", "shininess", "reflectance", "ior", "texture")
_TEXTURE_KEYS = {"checker": ("kind", "scale", "color_a", "color_b"), "image": ("kind", "scale", "path")}
_OBJECT_KEYS = ("name", "primitive", "mesh", "params", "material", "transform", "normalize", "smooth")
_TRANSFORM_KEYS = ("translate", "rotate_deg", "scale")

# ----------------------------------------------------------------------------------------------------------
# validation helpers
# ----------------------------------------------------------------------------------------------------------


def _join(keypath: str, key) -> str:
    if isinstance(key, int):
        return f"{keypath}[{key}]"
    return f"{keypath}.{key}" if keypath else str(key)


def _split_param(keypath: str, message: str, known) -> tuple[str, str]:
    """Move a leading ``param: `` / ``param[i]: `` of a library error message into the key path."""
    head, sep, rest = message.partition(": ")
    if sep and head.split("[")[0] in known:
        return keypath + "." + head, rest
    return keypath, message


def _describe(value) -> str:
    names = {str: "string", bool: "boolean", int: "integer", float: "number", list: "array", dict: "table"}
    return f"{names.get(type(value), type(value).__name__)} {value!r}"


@dataclass
class _Reader:
    path: str
    base: Path
    images: dict = field(default_factory=dict)
    meshes: dict = field(default_factory=dict)

    def error(self, keypath: str, message: str) -> SceneError:
        return SceneError(f"{self.path}: {keypath}: {message}" if keypath else f"{self.path}: {message}")

    def rewrap(self, exc: SceneError, old: str, new: str) -> SceneError:
        """Re-raise a dataclass error: replace its key prefix `old` by `new` and put the file in front."""
        msg = str(exc)
        if msg.startswith(self.path + ": "):
            return SceneError(msg)
        if msg.startswith(old):
            msg = new + msg[len(old) :]
        elif new:
            msg = f"{new.rstrip('.')}: {msg}"
        return SceneError(f"{self.path}: {msg}")

    # -- containers -----------------------------------------------------------------------------------------

    def table(self, value, keypath: str, allowed, required=()) -> dict:
        if not isinstance(value, dict):
            raise self.error(keypath, f"expected a table, got {_describe(value)}")
        for key in value:
            if key not in allowed:
                raise self.error(_join(keypath, key), f"unknown key (known: {', '.join(allowed)})")
        for key in required:
            if key not in value:
                raise self.error(_join(keypath, key), "missing (required)")
        return value

    def array_of_tables(self, value, keypath: str) -> list:
        if not isinstance(value, list):
            raise self.error(keypath, f"expected an array of tables ([[{keypath}]]), got {_describe(value)}")
        for i, item in enumerate(value):
            if not isinstance(item, dict):
                raise self.error(_join(keypath, i), f"expected a table, got {_describe(item)}")
        return value

    # -- scalars --------------------------------------------------------------------------------------------

    def string(self, value, keypath: str) -> str:
        if not isinstance(value, str):
            raise self.error(keypath, f"expected a string, got {_describe(value)}")
        return value

    def boolean(self, value, keypath: str) -> bool:
        if not isinstance(value, bool):
            raise self.error(keypath, f"expected true or false, got {_describe(value)}")
        return value

    def number(self, value, keypath: str) -> float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise self.error(keypath, f"expected a number, got {_describe(value)}")
        x = float(value)
        if not np.isfinite(x):
            raise self.error(keypath, f"must be finite, got {value!r}")
        return x

    def integer(self, value, keypath: str, minimum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(keypath, f"expected an integer, got {_describe(value)}")
        if value < minimum:
            raise self.error(keypath, f"must be an integer >= {minimum}, got {value!r}")
        return value

    def vec3(self, value, keypath: str) -> tuple[float, float, float]:
        if not isinstance(value, list) or len(value) != 3:
            raise self.error(keypath, f"expected 3 numbers, got {_describe(value)}")
        return tuple(self.number(x, _join(keypath, i)) for i, x in enumerate(value))

    def color(self, value, keypath: str) -> tuple[float, float, float]:
        rgb = self.vec3(value, keypath)
        if min(rgb) < 0.0:
            raise self.error(keypath, f"colour components must be >= 0, got {value!r}")
        return rgb

    def kind(self, value, keypath: str, known, what: str) -> str:
        name = self.string(value, keypath)
        if name not in known:
            raise self.error(keypath, f"unknown {what} kind {name!r} (known: {', '.join(known)})")
        return name

    def file(self, value, keypath: str, what: str) -> Path:
        rel = self.string(value, keypath)
        resolved = (self.base / rel) if not Path(rel).is_absolute() else Path(rel)
        if not resolved.is_file():
            raise self.error(keypath, f"{what} file not found: '{resolved}'")
        return resolved

    # -- sections -------------------------------------------------------------------------------------------

    def camera(self, value) -> Camera:
        t = self.table(value, "camera", _CAMERA_KEYS, required=("position", "look_at"))
        kwargs = {
            "position": self.vec3(t["position"], "camera.position"),
            "look_at": self.vec3(t["look_at"], "camera.look_at"),
        }
        if "up" in t:
            kwargs["up"] = self.vec3(t["up"], "camera.up")
        if "fov_deg" in t:
            fov = self.number(t["fov_deg"], "camera.fov_deg")
            if not 0.0 < fov < 180.0:
                raise self.error("camera.fov_deg", f"must lie in (0, 180), got {t['fov_deg']!r}")
            kwargs["fov_deg"] = fov
        try:
            return Camera(**kwargs)
        except SceneError as exc:
            raise self.rewrap(exc, "camera.", "camera.") from exc

    def light(self, value, keypath: str) -> Light:
        if not isinstance(value, dict):
            raise self.error(keypath, f"expected a table, got {_describe(value)}")
        if "kind" not in value:
            raise self.error(_join(keypath, "kind"), f"missing (required; one of {', '.join(LIGHT_KINDS)})")
        kind = self.kind(value["kind"], _join(keypath, "kind"), LIGHT_KINDS, "light")
        required = ("position",) if kind == "point" else ("direction",)
        t = self.table(value, keypath, _LIGHT_KEYS[kind], required=required)
        kwargs: dict = {"kind": kind}
        if "position" in t:
            kwargs["position"] = self.vec3(t["position"], _join(keypath, "position"))
        if "direction" in t:
            kwargs["direction"] = self.vec3(t["direction"], _join(keypath, "direction"))
            if not any(kwargs["direction"]):
                raise self.error(_join(keypath, "direction"), "zero vector")
        if "color" in t:
            kwargs["color"] = self.color(t["color"], _join(keypath, "color"))
        if "shadows" in t:
            kwargs["shadows"] = self.boolean(t["shadows"], _join(keypath, "shadows"))
        try:
            return Light(**kwargs)
        except SceneError as exc:
            raise self.rewrap(exc, "light.", keypath + ".") from exc

    def texture(self, value, keypath: str) -> Texture:
        if not isinstance(value, dict):
            raise self.error(keypath, f"expected a table, got {_describe(value)}")
        if "kind" not in value:
            raise self.error(_join(keypath, "kind"), f"missing (required; one of {', '.join(TEXTURE_KINDS)})")
        kind = self.kind(value["kind"], _join(keypath, "kind"), TEXTURE_KINDS, "texture")
        t = self.table(value, keypath, _TEXTURE_KEYS[kind], required=("path",) if kind == "image" else ())
        kwargs: dict = {"kind": kind}
        if "scale" in t:
            scale = self.number(t["scale"], _join(keypath, "scale"))
            if not scale > 0.0:
                raise self.error(_join(keypath, "scale"), f"must be > 0, got {t['scale']!r}")
            kwargs["scale"] = scale
        for key in ("color_a", "color_b"):
            if key in t:
                kwargs[key] = self.color(t[key], _join(keypath, key))
        if kind == "image":
            file = self.file(t["path"], _join(keypath, "path"), "image")
            key = str(file.resolve())
            if key not in self.images:
                try:
                    self.images[key] = _read_image(file)
                except ValueError as exc:
                    raise self.error(_join(keypath, "path"), str(exc)) from exc
            kwargs["image"] = self.images[key]
            kwargs["source"] = str(file)
        try:
            return Texture(**kwargs)
        except SceneError as exc:
            raise self.rewrap(exc, "texture.", keypath + ".") from exc

    def material(self, value, keypath: str) -> Material:
        t = self.table(value, keypath, _MATERIAL_KEYS)
        kwargs: dict = {}
        if "kind" in t:
            kwargs["kind"] = self.kind(t["kind"], _join(keypath, "kind"), MATERIAL_KINDS, "material")
        for key in ("color", "specular"):
            if key in t:
                kwargs[key] = self.color(t[key], _join(keypath, key))
        if "shininess" in t:
            kwargs["shininess"] = self.number(t["shininess"], _join(keypath, "shininess"))
            if kwargs["shininess"] < 0.0:
                raise self.error(_join(keypath, "shininess"), f"must be >= 0, got {t['shininess']!r}")
        if "reflectance" in t:
            kwargs["reflectance"] = self.number(t["reflectance"], _join(keypath, "reflectance"))
            if not 0.0 <= kwargs["reflectance"] <= 1.0:
                raise self.error(_join(keypath, "reflectance"), f"must lie in [0, 1], got {t['reflectance']}")
        if "ior" in t:
            kwargs["ior"] = self.number(t["ior"], _join(keypath, "ior"))
            if kwargs["ior"] < 1.0:
                raise self.error(_join(keypath, "ior"), f"must be >= 1, got {t['ior']!r}")
        if "texture" in t:
            kwargs["texture"] = self.texture(t["texture"], _join(keypath, "texture"))
        try:
            return Material(**kwargs)
        except SceneError as exc:
            raise self.rewrap(exc, "material.", keypath + ".") from exc

    def transform(self, value, keypath: str) -> np.ndarray:
        t = self.table(value, keypath, _TRANSFORM_KEYS)
        kwargs = {}
        for key in ("translate", "rotate_deg"):
            if key in t:
                kwargs[key] = self.vec3(t[key], _join(keypath, key))
        if "scale" in t:
            s = t["scale"]
            kwargs["scale"] = (
                self.vec3(s, _join(keypath, "scale"))
                if isinstance(s, list)
                else self.number(s, _join(keypath, "scale"))
            )
        try:
            return transform_matrix(**kwargs)
        except ValueError as exc:
            raise self.error(*_split_param(keypath, str(exc), _TRANSFORM_KEYS)) from exc

    def primitive(self, t: dict, keypath: str):
        name = self.string(t["primitive"], _join(keypath, "primitive"))
        if name not in PRIMITIVES:
            raise self.error(
                _join(keypath, "primitive"), f"unknown primitive {name!r} (known: {', '.join(PRIMITIVES)})"
            )
        fn = PRIMITIVES[name]
        params = t.get("params", {})
        ppath = _join(keypath, "params")
        if not isinstance(params, dict):
            raise self.error(ppath, f"expected a table, got {_describe(params)}")
        known = tuple(inspect.signature(fn).parameters)
        for key in params:
            if key not in known:
                raise self.error(
                    _join(ppath, key), f"unknown parameter of primitive {name!r} (known: {', '.join(known)})"
                )
        try:
            return fn(**params)
        except (ValueError, TypeError) as exc:
            raise self.error(*_split_param(ppath, str(exc), known)) from exc

    def mesh(self, t: dict, keypath: str, smooth: bool):
        mpath = _join(keypath, "mesh")
        file = self.file(t["mesh"], mpath, "mesh")
        key = (str(file.resolve()), smooth)
        if key not in self.meshes:
            try:
                self.meshes[key] = _read_mesh(file, smooth)
            except ValueError as exc:
                raise self.error(mpath, str(exc)) from exc
        v, f, uv, n = self.meshes[key]
        if t.get("normalize", False):
            lo, hi = v.min(0), v.max(0)
            extent = float((hi - lo).max())
            if not extent > 0.0:
                raise self.error(_join(keypath, "normalize"), f"mesh file '{file}' has zero extent")
            v = (v - 0.5 * (lo + hi)) / extent
        return v, f, uv, n, file

    def obj(self, value, keypath: str, index: int, materials: dict) -> Object:
        t = self.table(value, keypath, _OBJECT_KEYS)
        has_prim, has_mesh = "primitive" in t, "mesh" in t
        if has_prim == has_mesh:
            what = "not both" if has_prim else "one is required"
            raise self.error(keypath, f"give either 'primitive' or 'mesh' ({what})")
        if has_mesh and "params" in t:
            raise self.error(_join(keypath, "params"), "only primitives take params")
        if has_prim and "normalize" in t:
            raise self.error(_join(keypath, "normalize"), "only meshes can be normalized")
        if "normalize" in t:
            self.boolean(t["normalize"], _join(keypath, "normalize"))
        smooth = self.boolean(t["smooth"], _join(keypath, "smooth")) if "smooth" in t else has_prim
        if "name" in t:
            name = self.string(t["name"], _join(keypath, "name"))
        elif has_prim:
            name = f"{self.string(t['primitive'], _join(keypath, 'primitive'))}{index}"
        else:
            name = f"{Path(self.string(t['mesh'], _join(keypath, 'mesh'))).stem}{index}"

        # material first: cheap, and its errors should not wait for a mesh to load
        material = Material()
        if "material" in t:
            m = t["material"]
            mpath = _join(keypath, "material")
            if isinstance(m, str):
                if m not in materials:
                    known = ", ".join(materials) if materials else "none defined"
                    raise self.error(mpath, f"unknown material {m!r} (known: {known})")
                material = materials[m]
            elif isinstance(m, dict):
                material = self.material(m, mpath)
            else:
                raise self.error(mpath, f"expected a material name or a table, got {_describe(m)}")
        matrix = self.transform(t["transform"], _join(keypath, "transform")) if "transform" in t else None

        if has_prim:
            v, f, uv, n = self.primitive(t, keypath)
            if not smooth:
                n = None
            source = f"primitive {t['primitive']!r}"
        else:
            v, f, uv, n, file = self.mesh(t, keypath, smooth)
            source = f"mesh file '{file}'"
        if material.texture is not None and uv is None:
            raise self.error(_join(keypath, "material"), f"is textured but {source} has no UVs")
        if matrix is not None:
            v, n = apply_transform(matrix, v, n)
            if np.linalg.det(matrix[:3, :3]) < 0.0:
                f = f[:, ::-1]
        try:
            return Object(name=name, vertices=v, faces=f, material=material, uvs=uv, normals=n)
        except SceneError as exc:
            raise self.rewrap(exc, f"object {name!r}", keypath) from exc
