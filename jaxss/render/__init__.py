"""Rendering: scene compilation and `Effects`, Whitted shading, display colour, and the samples-to-pixels pipeline.

`prepare` compiles a host scene for one camera and resolution (device tables, BVH, screen tiles); `shade`
turns closest hits into radiance with only the effects the scene calls for; `render_samples` turns sub-pixel
sample positions into an image, its ray counts and times, as the one result type `RenderResult`. Given a device
mesh (`block_mesh`), `prepare` shards every frame's ray blocks over it, with the one-device image. This
package knows nothing of sampling patterns or metrics.
"""

from jaxss.render._color import display, to_uint8
from jaxss.render._compile import DeviceScene, HostScene, compile_scene
from jaxss.render._devices import (
    AXIS,
    UNIT_BLOCKS,
    active,
    block_mesh,
    camera_units,
    computed_blocks,
    first,
    local,
    over_units,
    pad_rows,
    pad_units,
    replicate,
    shard,
    shards,
    units,
)
from jaxss.render._effects import Effects, derive_effects
from jaxss.render._mip import MipTables, build_mips, checker_box, mip_contrast, mip_lookup
from jaxss.render._prepare import Prepared, bin_camera, prepare
from jaxss.render._result import RAY_KINDS, RenderResult
from jaxss.render._samples import (
    SampleFrames,
    pixel_sums,
    render_samples,
    sample_frames,
    shade_blocks,
    shade_camera_blocks,
    time_runs,
    trace_blocks,
    trace_units,
)
from jaxss.render._shading import (
    Features,
    RayCounts,
    ShadeConfig,
    ShadeResult,
    exact_config,
    reflect,
)
from jaxss.render._surface import ShadowRays, shadow_rays
from jaxss.render._textures import FOOTPRINT_CONTRAST, TextureTables, texture_step, texture_tables
from jaxss.render._tree import shade

__all__ = [
    "AXIS",
    "UNIT_BLOCKS",
    "active",
    "block_mesh",
    "camera_units",
    "computed_blocks",
    "first",
    "local",
    "over_units",
    "pad_rows",
    "pad_units",
    "replicate",
    "shard",
    "shards",
    "units",
    "RAY_KINDS",
    "FOOTPRINT_CONTRAST",
    "MipTables",
    "TextureTables",
    "build_mips",
    "checker_box",
    "mip_contrast",
    "mip_lookup",
    "texture_step",
    "texture_tables",
    "DeviceScene",
    "Effects",
    "Features",
    "HostScene",
    "Prepared",
    "RayCounts",
    "RenderResult",
    "SampleFrames",
    "ShadeConfig",
    "exact_config",
    "ShadeResult",
    "ShadowRays",
    "bin_camera",
    "compile_scene",
    "derive_effects",
    "display",
    "prepare",
    "reflect",
    "render_samples",
    "sample_frames",
    "shade",
    "shade_camera_blocks",
    "shadow_rays",
    "time_runs",
    "to_uint8",
    "pixel_sums",
    "shade_blocks",
    "trace_blocks",
    "trace_units",
]
