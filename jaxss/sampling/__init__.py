"""Sampling methods: the registry, the grid and jittered patterns, references, and SAS (`jaxss.sampling.sas`).

Every method takes a `jaxss.render.Prepared` scene and its parameters, declared in a schema, and returns the one
result type `jaxss.render.RenderResult`. `render_method(prep, name, **params)` runs any of them by name. This
package knows nothing of metrics.
"""

from jaxss.sampling._params import Param, ParamError, parse_params
from jaxss.sampling._patterns import (
    check_jittered_spp,
    grid_offsets,
    hash_uniform,
    hash_uniform_device,
    jittered_offsets,
)
from jaxss.sampling._reference import (
    REFERENCE_SEED,
    REFERENCE_SPP,
    Reference,
    cache_dir,
    centre_object_ids,
    reference,
    scene_key,
)
from jaxss.sampling._registry import METHODS, Method, get_method, method_frames, render_method
from jaxss.sampling._uniform import (
    FILTERED_PARAMS,
    GRID_PARAMS,
    JITTERED_PARAMS,
    render_filtered,
    render_grid,
    render_jittered,
)

__all__ = [
    "FILTERED_PARAMS",
    "GRID_PARAMS",
    "JITTERED_PARAMS",
    "METHODS",
    "REFERENCE_SEED",
    "REFERENCE_SPP",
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
    "method_frames",
    "parse_params",
    "reference",
    "render_filtered",
    "render_grid",
    "render_jittered",
    "render_method",
    "scene_key",
]
