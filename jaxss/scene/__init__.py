"""The host scene: types, the TOML scene-file reader, mesh primitives and the built-in scenes.

Host only: nothing here imports JAX. Downstream, `jaxss.render.compile_scene` turns a `Scene` into device
arrays. Geometry is in world space once loaded; an object's index in `Scene.objects` is its ObjectID.
"""

from jaxss.scene._builtins import (
    BUILTIN_SCENES,
    DEFAULT_SCENE,
    SCENES_DIR,
    builtin_path,
    get_scene,
    list_builtins,
    scene_digest,
)
from jaxss.scene._files import read_image, read_mesh
from jaxss.scene._load import load_scene
from jaxss.scene._mitsuba import INTEGRANDS, cross_check_scene, export_mitsuba, mitsuba_dict
from jaxss.scene._primitives import PRIMITIVES, box, cylinder, plane, sphere, wire
from jaxss.scene._srgb import linear_to_srgb, srgb_to_linear
from jaxss.scene._transform import apply_transform, transform_matrix
from jaxss.scene._types import (
    LIGHT_KINDS,
    MATERIAL_KINDS,
    TEXTURE_KINDS,
    Camera,
    Light,
    LightKind,
    Material,
    MaterialKind,
    Object,
    Scene,
    SceneError,
    Texture,
    TextureKind,
)

__all__ = [
    "INTEGRANDS",
    "cross_check_scene",
    "export_mitsuba",
    "mitsuba_dict",
    "BUILTIN_SCENES",
    "DEFAULT_SCENE",
    "LIGHT_KINDS",
    "MATERIAL_KINDS",
    "PRIMITIVES",
    "SCENES_DIR",
    "TEXTURE_KINDS",
    "Camera",
    "Light",
    "LightKind",
    "Material",
    "MaterialKind",
    "Object",
    "Scene",
    "SceneError",
    "Texture",
    "TextureKind",
    "apply_transform",
    "box",
    "builtin_path",
    "cylinder",
    "get_scene",
    "linear_to_srgb",
    "list_builtins",
    "load_scene",
    "plane",
    "scene_digest",
    "read_image",
    "read_mesh",
    "sphere",
    "srgb_to_linear",
    "transform_matrix",
    "wire",
]
