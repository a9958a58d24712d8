"""Rendering: scene compilation and `Effects`, Whitted shading, display colour, and the samples-to-pixels pipeline.

`prepare` compiles a host scene for one camera and resolution (device tables, BVH, screen tiles); `shade`
turns closest hits into radiance with only the effects the scene calls for; `render_samples` turns sub-pixel
sample positions into an image, its ray counts and times, as the one result type `RenderResult`. This
package knows nothing of sampling patterns or metrics.
"""

from jaxss.render._color import display, to_uint8
from jaxss.render._compile import DeviceScene, HostScene, compile_scene
from jaxss.render._effects import Effects, derive_effects
from jaxss.render._prepare import Prepared, bin_camera, prepare
from jaxss.render._result import RAY_KINDS, RenderResult
from jaxss.render._samples import (
    SampleFrames,
    render_samples,
    sample_frames,
    shade_camera_blocks,
    time_runs,
    trace_blocks,
)
from jaxss.render._shading import (
    Features,
    RayCounts,
    ShadeConfig,
    ShadeResult,
    reflect,
    shade,
)
from jaxss.render._surface import ShadowRays, shadow_rays

__all__ = [
    "RAY_KINDS",
    "DeviceScene",
    "Effects",
    "Features",
    "HostScene",
    "Prepared",
    "RayCounts",
    "RenderResult",
    "SampleFrames",
    "ShadeConfig",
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
    "trace_blocks",
]
