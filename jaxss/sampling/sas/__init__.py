"""Selective and adaptive supersampling (Jin et al., HPG 2009) as fixed-shape stages, one module per stage.

pass 1 (`pass1`) -> quadrant tests (`flag_quadrants`, colour measures in `COLOR_MEASURES`; beyond the paper the
footprint test, the coverage tests that ask the camera tiles what no sample hit, and the thin-shadow tests that
ask the lights' cells which casters can shadow a footprint: `quadrant_coverage`, `cell_coverage`,
`shadow_coverage`) -> compaction (`compact`) -> refinement (`refine`; at two levels the cell tests `subcell_flags`
and a second refinement) -> blend (`blend`); `sas_frame` runs one frame, `render_sas` is the method. Each takes
one `SASSetting`, the parsed record of the parameters in `SAS_PARAMS`. Beside them: the budget modes
(`budget_threshold`, `budget_threshold_time`) and the sample cache for cheap threshold sweeps (`SampleCache`).
Knows scenes only through `jaxss.render.Prepared`.
"""

from jaxss.sampling.sas._blend import blend, blend_quadrants
from jaxss.sampling.sas._budget import RayBudget, TimeBudget, TimeRun, budget_threshold, budget_threshold_time
from jaxss.sampling.sas._cache import SampleCache
from jaxss.sampling.sas._compact import Compacted, compact
from jaxss.sampling.sas._config import (
    DEFAULT_FOOTPRINT,
    DEFAULT_NORMAL_ANGLE_DEG,
    LEVELS,
    PAPER_TESTS,
    QUADS_PER_BLOCK,
    QUADS_PER_TILE,
    REFINE_BLOCKS,
    TESTS,
    VARIANTS,
    SASConfig,
    enabled_mask,
)
from jaxss.sampling.sas._coverage import (
    BEAM_UNTESTED,
    COVERAGE_TESTS,
    cell_coverage,
    quadrant_coverage,
    shadow_coverage,
)
from jaxss.sampling.sas._frame import SASFrame, render_sas, sas_frame, sas_frames
from jaxss.sampling.sas._measures import (
    COLOR_MEASURES,
    LUMINANCE_FLOOR,
    ColorMeasure,
    delta_e2000,
    delta_e2000_lab,
    lab,
    luminance,
    luminance_contrast,
    max_channel,
)
from jaxss.sampling.sas._pass1 import Pass1, pass1
from jaxss.sampling.sas._quadrants import differ, flag_quadrants, subcell_flags
from jaxss.sampling.sas._refine import Refined, quadrant_ray_positions, refine, refine_chunk
from jaxss.sampling.sas._setting import SAS_PARAMS, SASSetting

__all__ = [
    "BEAM_UNTESTED",
    "REFINE_BLOCKS",
    "COLOR_MEASURES",
    "COVERAGE_TESTS",
    "DEFAULT_FOOTPRINT",
    "DEFAULT_NORMAL_ANGLE_DEG",
    "LEVELS",
    "PAPER_TESTS",
    "LUMINANCE_FLOOR",
    "QUADS_PER_BLOCK",
    "QUADS_PER_TILE",
    "SAS_PARAMS",
    "TESTS",
    "VARIANTS",
    "ColorMeasure",
    "Compacted",
    "Pass1",
    "RayBudget",
    "Refined",
    "SASConfig",
    "SASFrame",
    "SASSetting",
    "SampleCache",
    "TimeBudget",
    "TimeRun",
    "blend",
    "blend_quadrants",
    "budget_threshold",
    "budget_threshold_time",
    "cell_coverage",
    "compact",
    "delta_e2000",
    "delta_e2000_lab",
    "enabled_mask",
    "differ",
    "flag_quadrants",
    "subcell_flags",
    "lab",
    "luminance",
    "luminance_contrast",
    "max_channel",
    "pass1",
    "quadrant_coverage",
    "shadow_coverage",
    "quadrant_ray_positions",
    "refine",
    "refine_chunk",
    "render_sas",
    "sas_frames",
    "sas_frame",
]
