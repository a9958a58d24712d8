"""jaxss: selective and adaptive supersampling experiments on a pure-JAX ray tracer.

The pipeline runs one way, one subpackage per stage:

    jaxss.scene     host scene: types, TOML reader, primitives, built-in scenes (no JAX)
    jaxss.trace     BVH build, one-ray kernels, BVH traversal, the camera-tile path, status bits
    jaxss.render    scene compilation and Effects, shading, display colour, samples -> pixels
    jaxss.sampling  the method registry, grid and jittered patterns, references, SAS (jaxss.sampling.sas)
    jaxss.metrics   SSIM, PSNR, edge metrics, FLIP
    jaxss.study     study configs, sweeps, reports, maps
    jaxss.cli       the command line and the main job
    jaxss.io        atomic writes and provenance (used by every stage)

The most used names are re-exported here, grouped by stage.

With the environment variable ``JAXSS_DEBUG_NANS=1``, importing jaxss turns on `jax_debug_nans` (a NaN made by
a jitted program raises): `make test-nans` sets it, and every process that imports jaxss honours it, child
processes and the workers of a local Ray instance included (they inherit the environment).
"""

# Imports in stage order (not alphabetical), so the listing reads as the pipeline.
# ruff: noqa: I001

import os as _os

# scene
from jaxss.scene import (
    Camera,
    Light,
    Material,
    MaterialKind,
    Object,
    Scene,
    SceneError,
    Texture,
    TextureKind,
    get_scene,
    list_builtins,
    load_scene,
)

# trace
from jaxss.trace import (
    Hit,
    Status,
    TraceConfig,
    any_hit,
    build_camera_tiles,
    build_geometry,
    camera_closest_hit,
    closest_hit,
    closest_hit_bruteforce,
    status_names,
)

# render
from jaxss.render import Effects, Prepared, RenderResult, compile_scene, derive_effects, prepare, render_samples

# sampling
from jaxss.sampling import METHODS, Param, ParamError, Reference, reference, render_grid, render_method
from jaxss.sampling.sas import (
    COLOR_MEASURES,
    TESTS,
    VARIANTS,
    SampleCache,
    SASSetting,
    budget_threshold,
    budget_threshold_time,
    render_sas,
)

# metrics
from jaxss.metrics import psnr, score, ssim

if _os.environ.get("JAXSS_DEBUG_NANS") == "1":
    import jax as _jax

    _jax.config.update("jax_debug_nans", True)

__version__ = "0.1.0"

__all__ = [
    "COLOR_MEASURES",
    "METHODS",
    "TESTS",
    "VARIANTS",
    "Camera",
    "Effects",
    "Hit",
    "Light",
    "Material",
    "MaterialKind",
    "Object",
    "Param",
    "ParamError",
    "Prepared",
    "Reference",
    "RenderResult",
    "SASSetting",
    "SampleCache",
    "Scene",
    "SceneError",
    "Status",
    "Texture",
    "TextureKind",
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
    "status_names",
]
