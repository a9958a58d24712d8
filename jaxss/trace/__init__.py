"""Ray tracing on the device: BVH build (host), one-ray kernels, BVH traversal, the tile paths, status bits.

Host builds, device traces: `build_bvh` and `build_geometry` run in NumPy once per scene; `closest_hit`,
`any_hit`, `camera_closest_hit` (camera rays through screen tiles), `camera_coverage` (which tile triangles
can show inside screen squares), `light_occluded` and `sun_occluded` (shadow
rays towards point and directional lights, as bundles), `light_beams` and `sun_beams` (which casters can shadow
part of a surface patch) are jitted queries over the flattened arrays. Every
query returns `Status` bits with its answer. This package knows nothing of materials, shading or sampling
methods; it knows scenes only through `jaxss.scene.Camera` (camera rays and their screen tiles).
"""

from jaxss.trace._adjacency import edge_neighbours
from jaxss.trace._beams import (
    BEAM_DILATE,
    BLOCKER,
    LIGHT_SILHOUETTE,
    UNTESTED,
    BeamTiles,
    beam_bits,
    beam_footprints,
    build_beam_tiles,
    light_beams,
    sun_beams,
)
from jaxss.trace._bvh import BVH, build_bvh
from jaxss.trace._camera import CameraFrame, camera_frame, project_points, ray_directions
from jaxss.trace._camera_bins import camera_tiles, trace_camera
from jaxss.trace._coverage import (
    COVERAGE_MARGIN_PX,
    DEPTH_SLACK,
    LIGHT_CREASE,
    OTHER_OBJECT,
    SILHOUETTE,
    CoverageTable,
    camera_coverage,
    coverage_table,
)
from jaxss.trace._geometry import Geometry, Hit, TraceConfig, build_geometry
from jaxss.trace._intersect import (
    OFFSET_ULPS,
    RayPre,
    offset_magnitude,
    offset_origin,
    precompute,
    safe_inverse,
    slab,
    triangle,
)
from jaxss.trace._light_tiles import EPS_LIGHT, EPS_SURFACE, LightTiles, build_light_tiles, light_grid, light_occluded
from jaxss.trace._pad import MIN_BUCKET, bucket
from jaxss.trace._precision import real_dtype
from jaxss.trace._queries import any_hit, closest_hit, closest_hit_bruteforce, mask_hits
from jaxss.trace._status import Status, status_names, status_or
from jaxss.trace._sun_tiles import TIE_ULPS, SunTiles, build_sun_tiles, sun_occluded
from jaxss.trace._tiles import (
    CAMERA_CHUNK,
    ITEM,
    RAYS_PER_BLOCK,
    TILE,
    CameraTiles,
    TileStats,
    build_camera_tiles,
    camera_closest_hit,
    image_blocks,
    pairs_needed,
)
from jaxss.trace._traverse import LOOPS_PER_QUERY
from jaxss.trace._wide import WideBVH, collapse_wide

__all__ = [
    "BEAM_DILATE",
    "BLOCKER",
    "BVH",
    "BeamTiles",
    "LIGHT_CREASE",
    "LIGHT_SILHOUETTE",
    "CAMERA_CHUNK",
    "COVERAGE_MARGIN_PX",
    "DEPTH_SLACK",
    "ITEM",
    "LOOPS_PER_QUERY",
    "MIN_BUCKET",
    "OFFSET_ULPS",
    "OTHER_OBJECT",
    "RAYS_PER_BLOCK",
    "TILE",
    "CameraFrame",
    "CameraTiles",
    "CoverageTable",
    "EPS_LIGHT",
    "EPS_SURFACE",
    "Geometry",
    "Hit",
    "LightTiles",
    "RayPre",
    "SILHOUETTE",
    "Status",
    "SunTiles",
    "TIE_ULPS",
    "TileStats",
    "UNTESTED",
    "TraceConfig",
    "WideBVH",
    "any_hit",
    "bucket",
    "build_bvh",
    "build_camera_tiles",
    "build_geometry",
    "beam_bits",
    "beam_footprints",
    "build_beam_tiles",
    "build_light_tiles",
    "build_sun_tiles",
    "camera_closest_hit",
    "camera_coverage",
    "camera_frame",
    "camera_tiles",
    "closest_hit",
    "closest_hit_bruteforce",
    "collapse_wide",
    "coverage_table",
    "edge_neighbours",
    "image_blocks",
    "light_beams",
    "light_grid",
    "light_occluded",
    "mask_hits",
    "offset_magnitude",
    "offset_origin",
    "pairs_needed",
    "precompute",
    "project_points",
    "ray_directions",
    "real_dtype",
    "safe_inverse",
    "slab",
    "status_names",
    "status_or",
    "sun_beams",
    "sun_occluded",
    "trace_camera",
    "triangle",
]
