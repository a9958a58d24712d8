"""Sampling methods: the registry, the grid and jittered patterns, references, and SAS (`jaxss.sampling.sas`).

Every method takes a `jaxss.render.Prepared` scene and its parameters, declared in a schema, and returns the one
result type `jaxss.render.RenderResult`. `render_method(prep, name, **params)` runs any of them by name;
`register_method` adds one from outside the package. This package knows nothing of metrics.
"""

from jaxss.sampling._frames import warm_frames
from jaxss.sampling._params import Param, ParamError, parse_params
from jaxss.sampling._patterns import (
    check_jittered_spp,
    grid_offsets,
    hash_uniform,
    hash_uniform_device,
    jittered_offsets,
)
from jaxss.sampling._plugins import load_methods, loaded_methods
from jaxss.sampling._reference import (
    REFERENCE_SEED,
    REFERENCE_SPP,
    Reference,
    cache_dir,
    centre_object_ids,
    reference,
    scene_key,
)
from jaxss.sampling._registry import (
    BUILTIN_METHODS,
    METHODS,
    RESERVED_PARAMS,
    ROLES,
    RUN_KEYS,
    Method,
    get_method,
    method_frames,
    methods_of,
    register_method,
    render_method,
    unregister_method,
)
from jaxss.sampling._uniform import (
    FILTERED_PARAMS,
    GRID_PARAMS,
    JITTERED_PARAMS,
    render_filtered,
    render_grid,
    render_jittered,
)

__all__ = [
    "BUILTIN_METHODS",
    "FILTERED_PARAMS",
    "GRID_PARAMS",
    "JITTERED_PARAMS",
    "METHODS",
    "REFERENCE_SEED",
    "REFERENCE_SPP",
    "RESERVED_PARAMS",
    "ROLES",
    "RUN_KEYS",
    "Method",
    "Param",
    "ParamError",
    "Reference",
    "cache_dir",
    "centre_object_ids",
    "get_method",
    "check_jittered_spp",
    "grid_offsets",
    "hash_uniform",
    "hash_uniform_device",
    "jittered_offsets",
    "load_methods",
    "loaded_methods",
    "method_frames",
    "methods_of",
    "parse_params",
    "reference",
    "register_method",
    "render_filtered",
    "render_grid",
    "render_jittered",
    "render_method",
    "scene_key",
    "unregister_method",
    "warm_frames",
]
