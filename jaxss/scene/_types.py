"""Scene description on the host: camera, lights, materials and triangle-mesh objects.

This module owns the in-memory scene (plain NumPy and frozen dataclasses) and the kind enums, the one table of
material, texture and light kinds that the reader, the compiler and the shader share. It knows nothing of JAX,
BVHs or sampling: `jaxss.scene.load_scene` reads scene files into it, `jaxss.render.compile_scene` turns it
into device arrays.

Conventions (SPEC section 1-2): world space is right-handed; an object's index in `Scene.objects` is its
ObjectID; colours are linear RGB; vertex arrays are already in world space (transforms are applied when the
scene is loaded or built).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jaxss.scene._checks import SceneError, _color, _number, _set, _vec3


class _Kind(enum.IntEnum):
    """An enum whose members are named in scene files by their lower-case name and coded on the device by value."""

    @property
    def label(self) -> str:
        """The name used in scene files (``"phong"``)."""
        return self.name.lower()

    @classmethod
    def parse(cls, label: str):
        """The member named `label` in scene files.

        Raises:
            SceneError: `label` names no member.
        """
        for k in cls:
            if k.label == label:
                return k
        known = tuple(k.label for k in cls)
        raise SceneError(f"unknown {cls.__name__} {label!r} (expected one of {known})")


class MaterialKind(_Kind):
    """Material kinds; the value is the code the shader switches on (`DeviceScene.mat_kind`)."""

    UNLIT = 0
    PHONG = 1
    MIRROR = 2
    GLASS = 3


class TextureKind(_Kind):
    """Texture kinds; the value is the device code (`DeviceScene.tex_kind`), NONE for an untextured material."""

    NONE = 0
    CHECKER = 1
    IMAGE = 2


class LightKind(_Kind):
    """Light kinds (on the device: `DeviceScene.light_is_point`)."""

    POINT = 0
    DIRECTIONAL = 1


MATERIAL_KINDS = tuple(k.label for k in MaterialKind)
LIGHT_KINDS = tuple(k.label for k in LightKind)
TEXTURE_KINDS = tuple(k.label for k in TextureKind if k is not TextureKind.NONE)


@dataclass(frozen=True)
class Camera:
    """Pinhole camera. `fov_deg` is the vertical field of view in degrees, in (0, 180)."""

    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    fov_deg: float = 45.0

    def __post_init__(self):
        _set(
            self,
            position=_vec3(self.position, "camera.position"),
            look_at=_vec3(self.look_at, "camera.look_at"),
            up=_vec3(self.up, "camera.up"),
            fov_deg=_number(self.fov_deg, "camera.fov_deg"),
        )
        pos = np.asarray(self.position, np.float64)
        fwd = np.asarray(self.look_at, np.float64) - pos
        up = np.asarray(self.up, np.float64)
        if not (0.0 < self.fov_deg < 180.0):
            raise SceneError(f"camera.fov_deg: must lie in (0, 180), got {self.fov_deg!r}")
        nf = np.linalg.norm(fwd)
        if nf == 0.0:
            raise SceneError("camera.look_at: equals camera.position, so there is no view direction")
        nu = np.linalg.norm(up)
        if nu == 0.0:
            raise SceneError("camera.up: zero vector")
        if np.linalg.norm(np.cross(fwd / nf, up / nu)) < 1e-6:
            raise SceneError(f"camera.up: {tuple(self.up)} is parallel to the view direction")

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Orthonormal (right, true_up, forward) in world space, float64."""
        pos = np.asarray(self.position, np.float64)
        fwd = np.asarray(self.look_at, np.float64) - pos
        fwd = fwd / np.linalg.norm(fwd)
        right = np.cross(fwd, np.asarray(self.up, np.float64))
        right = right / np.linalg.norm(right)
        up = np.cross(right, fwd)
        return right, up, fwd


@dataclass(frozen=True)
class Light:
    """A point light (`position`) or a directional light (`direction`, the way the light travels).

    `color` is the linear RGB intensity; a point light falls off with the squared distance.
    """

    kind: str
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    position: tuple[float, float, float] | None = None
    direction: tuple[float, float, float] | None = None
    shadows: bool = True

    def __post_init__(self):
        if self.kind not in LIGHT_KINDS:
            raise SceneError(f"light.kind: unknown light {self.kind!r} (expected one of {LIGHT_KINDS})")
        _set(self, color=_color(self.color, "light.color"))
        if self.position is not None:
            _set(self, position=_vec3(self.position, "light.position"))
        if self.direction is not None:
            _set(self, direction=_vec3(self.direction, "light.direction"))
        if self.code is LightKind.POINT and self.position is None:
            raise SceneError("light.position: a point light needs a position")
        if self.code is LightKind.DIRECTIONAL:
            if self.direction is None:
                raise SceneError("light.direction: a directional light needs a direction")
            if np.linalg.norm(np.asarray(self.direction, np.float64)) == 0.0:
                raise SceneError("light.direction: zero vector")

    @property
    def code(self) -> LightKind:
        """`kind` as a `LightKind`."""
        return LightKind.parse(self.kind)


@dataclass(frozen=True)
class Texture:
    """A texture on the diffuse colour, looked up with the mesh UVs times `scale`.

    `checker`: squares alternating `color_a` and `color_b`, one square per 1/`scale` of UV.
    `image`: `image` is a linear-RGB float32 array [h, w, 3] (decoded from sRGB when loaded), repeated.
    """

    kind: str
    scale: float = 1.0
    color_a: tuple[float, float, float] = (0.9, 0.9, 0.9)
    color_b: tuple[float, float, float] = (0.1, 0.1, 0.1)
    image: np.ndarray | None = field(default=None, compare=False, repr=False)
    source: str = ""

    def __post_init__(self):
        if self.kind not in TEXTURE_KINDS:
            raise SceneError(f"texture.kind: unknown texture {self.kind!r} (expected one of {TEXTURE_KINDS})")
        _set(self, color_a=_color(self.color_a, "texture.color_a"), color_b=_color(self.color_b, "texture.color_b"))
        if self.code is TextureKind.IMAGE:
            if self.image is None or self.image.ndim != 3 or self.image.shape[2] != 3:
                raise SceneError(f"texture.image: expected an [h, w, 3] image ({self.source})")
            bad = ~np.isfinite(np.asarray(self.image, np.float64)) | (np.asarray(self.image) < 0)
            if bad.any():
                raise SceneError(f"texture.image: {int(bad.sum())} texel values are NaN, Inf or < 0 ({self.source})")
        if not (np.isfinite(_number(self.scale, "texture.scale")) and self.scale > 0):
            raise SceneError(f"texture.scale: must be a positive number, got {self.scale!r}")

    @property
    def code(self) -> TextureKind:
        """`kind` as a `TextureKind`."""
        return TextureKind.parse(self.kind)


@dataclass(frozen=True)
class Material:
    """Surface response.

    kind:
      - `unlit`: constant `color`, no lighting (coverage-only experiments).
      - `phong`: Lambert `color` (times the texture, if any) + Blinn-Phong `specular` with `shininess`;
        `reflectance` > 0 adds a mirror reflection on top (a glossy-coated diffuse surface).
      - `mirror`: ideal mirror; `color` tints the reflection, `reflectance` scales it.
      - `glass`: dielectric with index `ior`; exact unpolarised Fresnel split between reflection and refraction,
        total internal reflection; `color` tints the transmission.
    """

    kind: str = "phong"
    color: tuple[float, float, float] = (0.8, 0.8, 0.8)
    specular: tuple[float, float, float] = (0.0, 0.0, 0.0)
    shininess: float = 32.0
    reflectance: float = 0.0
    ior: float = 1.5
    texture: Texture | None = None

    def __post_init__(self):
        if self.kind not in MATERIAL_KINDS:
            raise SceneError(f"material.kind: unknown material {self.kind!r} (expected one of {MATERIAL_KINDS})")
        _set(
            self,
            color=_color(self.color, "material.color"),
            specular=_color(self.specular, "material.specular"),
            shininess=_number(self.shininess, "material.shininess"),
            reflectance=_number(self.reflectance, "material.reflectance"),
            ior=_number(self.ior, "material.ior"),
        )
        if not (self.shininess >= 0):
            raise SceneError(f"material.shininess: must be >= 0, got {self.shininess!r}")
        if not (0.0 <= self.reflectance <= 1.0):
            raise SceneError(f"material.reflectance: must lie in [0, 1], got {self.reflectance!r}")
        if not (self.ior >= 1.0):
            raise SceneError(f"material.ior: must be >= 1, got {self.ior!r}")

    @property
    def reflects(self) -> bool:
        """Whether rays reflect off this material (mirror, glass, or Phong with `reflectance` > 0)."""
        return self.code in (MaterialKind.MIRROR, MaterialKind.GLASS) or (
            self.code is MaterialKind.PHONG and self.reflectance > 0.0
        )

    @property
    def refracts(self) -> bool:
        """Whether rays refract into this material (glass)."""
        return self.code is MaterialKind.GLASS

    @property
    def code(self) -> MaterialKind:
        """`kind` as a `MaterialKind`."""
        return MaterialKind.parse(self.kind)


@dataclass(frozen=True)
class Object:
    """One triangle mesh with one material; its index in the scene is its ObjectID.

    vertices [V, 3] float64 world space; faces [F, 3] int32; uvs [V, 2] or None; normals [V, 3] (unit,
    for smooth shading) or None (flat shading with the geometric normal).
    """

    name: str
    vertices: np.ndarray = field(repr=False, compare=False)
    faces: np.ndarray = field(repr=False, compare=False)
    material: Material = Material()
    uvs: np.ndarray | None = field(default=None, repr=False, compare=False)
    normals: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        where = f"object {self.name!r}"
        v = np.asarray(self.vertices, dtype=np.float64)
        f = np.asarray(self.faces)
        if v.ndim != 2 or v.shape[1] != 3:
            raise SceneError(f"{where}: vertices must be [V, 3], got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            raise SceneError(f"{where}: vertices contain NaN or Inf")
        if f.ndim != 2 or f.shape[1] != 3 or f.shape[0] == 0:
            raise SceneError(f"{where}: faces must be a non-empty [F, 3] array, got shape {f.shape}")
        if not np.issubdtype(f.dtype, np.integer):
            raise SceneError(f"{where}: faces must be integer indices, got {f.dtype}")
        if f.min() < 0 or f.max() >= v.shape[0]:
            raise SceneError(
                f"{where}: face index out of range [0, {v.shape[0]}): min {int(f.min())}, max {int(f.max())}"
            )
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f.astype(np.int32))
        if self.uvs is not None:
            uv = np.asarray(self.uvs, dtype=np.float64)
            if uv.shape != (v.shape[0], 2) or not np.all(np.isfinite(uv)):
                raise SceneError(f"{where}: uvs must be finite [V, 2] = [{v.shape[0]}, 2], got {uv.shape}")
            object.__setattr__(self, "uvs", uv)
        if self.normals is not None:
            n = np.asarray(self.normals, dtype=np.float64)
            if n.shape != v.shape or not np.all(np.isfinite(n)):
                raise SceneError(f"{where}: normals must be finite [V, 3], got {n.shape}")
            ln = np.linalg.norm(n, axis=1, keepdims=True)
            n = np.where(ln > 0, n / np.where(ln > 0, ln, 1.0), 0.0)
            object.__setattr__(self, "normals", n)

    @property
    def n_triangles(self) -> int:
        return int(self.faces.shape[0])


@dataclass(frozen=True)
class Scene:
    """A whole scene. `max_depth` bounds reflection/refraction recursion (0 = primary rays only)."""

    name: str
    camera: Camera
    objects: tuple[Object, ...]
    lights: tuple[Light, ...] = ()
    ambient: tuple[float, float, float] = (0.05, 0.05, 0.05)
    background: tuple[float, float, float] = (0.0, 0.0, 0.0)
    max_depth: int = 4
    source: str = ""

    def __post_init__(self):
        object.__setattr__(self, "objects", tuple(self.objects))
        object.__setattr__(self, "lights", tuple(self.lights))
        where = self.source or self.name
        try:
            _set(self, ambient=_color(self.ambient, "ambient"), background=_color(self.background, "background"))
        except SceneError as exc:
            raise SceneError(f"{where}: {exc}") from None
        if not isinstance(self.max_depth, int) or self.max_depth < 0:
            raise SceneError(f"{self.source or self.name}: max_depth: must be an integer >= 0, got {self.max_depth!r}")

    @property
    def n_triangles(self) -> int:
        return sum(o.n_triangles for o in self.objects)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """World-space axis-aligned bounds (lo, hi) of all geometry; a unit box when empty."""
        if not self.objects:
            return np.full(3, -1.0), np.full(3, 1.0)
        v = np.concatenate([o.vertices for o in self.objects])
        return v.min(0), v.max(0)

    @classmethod
    def from_trimesh(
        cls,
        meshes,
        camera: Camera,
        materials=None,
        lights=(),
        name: str = "python",
        **kwargs,
    ) -> Scene:
        """Build a scene from trimesh meshes, one object (ObjectID) per mesh, in the given order.

        Args:
            meshes: `trimesh.Trimesh` objects (world space). Each object's name is the mesh's ``metadata["name"]``,
                else the stem of its ``metadata["file_name"]``, else ``mesh<i>`` (also for a repeated name).
            camera: the `Camera`.
            materials: one `Material` for all meshes, a sequence with one per mesh, or None (grey Phong).
            lights: the `Light` sources.
            name: the scene's name.
            **kwargs: further `Scene` fields (``ambient``, ``background``, ``max_depth``).

        UVs are taken from `mesh.visual.uv` when the mesh has one per vertex.

        Raises:
            SceneError: a material count that does not match, or an invalid mesh, material, light or field.
        """
        meshes = list(meshes)
        if materials is None or isinstance(materials, Material):
            mats = [materials or Material()] * len(meshes)
        else:
            mats = list(materials)
            if len(mats) != len(meshes):
                raise SceneError(f"materials: got {len(mats)} materials for {len(meshes)} meshes")
        objects = []
        names: set[str] = set()
        for i, (m, mat) in enumerate(zip(meshes, mats, strict=True)):
            uv = getattr(getattr(m, "visual", None), "uv", None)
            meta = getattr(m, "metadata", None) or {}
            # trimesh names a mesh after the file's geometry ("name", e.g. an OBJ group) or the file ("file_name");
            # a mesh without either, or whose name an earlier mesh took, is "mesh<i>"
            label = str(meta.get("name") or Path(str(meta.get("file_name") or "")).stem or f"mesh{i}")
            label = label if label not in names else f"mesh{i}"
            names.add(label)
            objects.append(
                Object(
                    name=label,
                    vertices=np.asarray(m.vertices, np.float64),
                    faces=np.asarray(m.faces),
                    uvs=None if uv is None or len(uv) != len(m.vertices) else np.asarray(uv, np.float64),
                    material=mat,
                )
            )
        return cls(name=name, camera=camera, objects=tuple(objects), lights=tuple(lights), **kwargs)
