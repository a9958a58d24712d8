"""jaxss: selective and adaptive supersampling experiments on a pure-JAX ray tracer.

The public names, by stage (data flows one way: scene -> device arrays -> passes -> image -> metrics):
"""

from jaxss.builtins import get_scene, list_builtins
from jaxss.camera_tiles import build_camera_tiles, camera_closest_hit
from jaxss.compile import Effects, compile_scene, derive_effects
from jaxss.metrics import psnr, score, ssim
from jaxss.render import prepare, render_grid, render_samples
from jaxss.sampling import METHODS, reference, render_method
from jaxss.sas import VARIANTS, budget_threshold, budget_threshold_time, render_sas
from jaxss.sas_cache import SampleCache
from jaxss.scene import Camera, Light, Material, Object, Scene, SceneError, Texture
from jaxss.scene_io import load_scene
from jaxss.tracer import Hit, TraceConfig, any_hit, build_geometry, closest_hit, closest_hit_bruteforce

__version__ = "0.1.0"

__all__ = [
    "METHODS",
    "VARIANTS",
    "Camera",
    "Effects",
    "Hit",
    "Light",
    "Material",
    "Object",
    "SampleCache",
    "Scene",
    "SceneError",
    "Texture",
    "TraceConfig",
    "any_hit",
    "budget_threshold",
    "budget_threshold_time",
    "build_camera_tiles",
    "build_geometry",
    "camera_closest_hit",
    "closest_hit",
    "closest_hit_bruteforce",
    "compile_scene",
    "derive_effects",
    "get_scene",
    "list_builtins",
    "load_scene",
    "prepare",
    "psnr",
    "reference",
    "render_grid",
    "render_method",
    "render_samples",
    "render_sas",
    "score",
    "ssim",
]
