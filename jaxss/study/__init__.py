"""Studies: configs as data, sweeps that write one row per run, equal-quality reading, reports and result maps.

A study config (`experiments/configs/*.toml`) is validated against the method registry and expanded into flat
runs (`load_config`, `expand`); `sweep` renders and scores each run against the scene's reference and writes
one JSONL row per run, resumably, then gives every row its `equal_quality` record (equivalent spp and cost
ratios against the uniform curves, `annotate`) and times the headline pairs again, interleaved (`interleaved`,
into ``timings.json``); `write_report` draws what accuracy costs in time from the rows alone (and
`write_render_report` and `write_demo_report` report on single renders: the command line's), and
`update_readme` regenerates a Markdown file's result blocks from committed result files. A sweep runs in this
process or as Ray tasks (`RayOptions`: a local instance or a cluster), with the same rows. This package knows
methods and metrics through their registries; it knows nothing of rays.
"""

from jaxss.study._cluster import TIMER, ClusterError, RayOptions
from jaxss.study._config import (
    FIXED_PARAMS,
    SMOKE_PARAMS,
    ConfigError,
    check_scenes,
    expand,
    load_config,
    method_keys,
    run_hash,
)
from jaxss.study._curves import curve_settings, curve_text, measured_curves
from jaxss.study._diagnose import ERROR_CLASSES, ERROR_CLASSES_LEVEL2, error_classes, quadrant_classes
from jaxss.study._equal import (
    BASELINE_ROLES,
    TARGET_SPP,
    Curve,
    annotate,
    cheapest_match,
    equal_quality,
    equivalent_spp,
    headline,
    interpolate_cost,
    match_threshold,
    scene_curves,
    uniform_curve,
)
from jaxss.study._execute import CacheMismatch, execute, scene_state
from jaxss.study._jsonl import FAILED, STALE, count_stale, move_stale, read_failures
from jaxss.study._maps import write_maps
from jaxss.study._motion import MOTION_SOURCES, motion_config, motion_digest, motion_sweep
from jaxss.study._motion_report import write_motion_report
from jaxss.study._paths import CameraPath, Motion, MotionConfigError, parse_motion
from jaxss.study._plots import error_map, plot_error_time, plot_maps, plot_tradeoff
from jaxss.study._readme import render_readme_maps, update_readme
from jaxss.study._report import headline_pairs, write_report
from jaxss.study._retime import TIMINGS, read_timings_file, run_params, time_settings, timings_current
from jaxss.study._roles import TARGET_METHOD, cost_param, cost_value, of_role, role
from jaxss.study._rows import (
    MATCH_RATIO,
    ReportError,
    cheapest_matches,
    default_rows,
    default_setting,
    find_setting,
    label,
    pareto,
    row_status,
    series_name,
)
from jaxss.study._single import (
    DemoRival,
    DemoRun,
    DemoStudy,
    render_record,
    write_demo_report,
    write_render_report,
)
from jaxss.study._sweep import read_rows, sweep
from jaxss.study._temporal import (
    VISIBILITY_EPS,
    Surface,
    centre_surface,
    flag_churn,
    image_motion,
    reprojection,
    temporal_equivalent_spp,
    visible_from,
)
from jaxss.study._timing import FRAMES, Timing, interleaved, timing

__all__ = [
    "CameraPath",
    "VISIBILITY_EPS",
    "MOTION_SOURCES",
    "Motion",
    "MotionConfigError",
    "Surface",
    "centre_surface",
    "flag_churn",
    "image_motion",
    "motion_config",
    "motion_digest",
    "motion_sweep",
    "parse_motion",
    "reprojection",
    "temporal_equivalent_spp",
    "visible_from",
    "write_motion_report",
    "CacheMismatch",
    "DemoRival",
    "DemoRun",
    "DemoStudy",
    "FIXED_PARAMS",
    "SMOKE_PARAMS",
    "STALE",
    "TIMINGS",
    "count_stale",
    "move_stale",
    "read_timings_file",
    "timings_current",
    "FAILED",
    "TIMER",
    "ClusterError",
    "RayOptions",
    "read_failures",
    "scene_state",
    "time_settings",
    "cheapest_match",
    "curve_settings",
    "curve_text",
    "ERROR_CLASSES",
    "ERROR_CLASSES_LEVEL2",
    "error_classes",
    "quadrant_classes",
    "measured_curves",
    "FRAMES",
    "MATCH_RATIO",
    "BASELINE_ROLES",
    "TARGET_SPP",
    "TARGET_METHOD",
    "cost_param",
    "cost_value",
    "default_rows",
    "find_setting",
    "of_role",
    "role",
    "series_name",
    "Curve",
    "Timing",
    "annotate",
    "equal_quality",
    "default_setting",
    "headline",
    "headline_pairs",
    "interleaved",
    "interpolate_cost",
    "scene_curves",
    "timing",
    "ConfigError",
    "ReportError",
    "cheapest_matches",
    "equivalent_spp",
    "match_threshold",
    "check_scenes",
    "error_map",
    "execute",
    "expand",
    "label",
    "load_config",
    "method_keys",
    "pareto",
    "plot_error_time",
    "plot_maps",
    "plot_tradeoff",
    "read_rows",
    "run_params",
    "row_status",
    "uniform_curve",
    "update_readme",
    "render_readme_maps",
    "run_hash",
    "sweep",
    "write_maps",
    "render_record",
    "write_demo_report",
    "write_render_report",
    "write_report",
]
