"""A scene made ready for one camera and resolution: compiled to the device and binned into screen tiles.

This module owns the work done once per (scene, resolution): `compile_scene` (BVH, device tables, light
cells, `Effects`) and the camera's screen-tile binning (device passes, `jaxss.trace.camera_tiles`). Every
render, sampling method and study takes a `Prepared`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from jaxss.render._compile import DeviceScene, HostScene, compile_scene
from jaxss.render._effects import Effects
from jaxss.scene import Scene, SceneError
from jaxss.trace import CameraFrame, CameraTiles, TileStats, TraceConfig, camera_frame, camera_tiles, real_dtype


class Prepared(NamedTuple):
    """A scene made ready for one camera and resolution (host work done once)."""

    scene: Scene
    dev: DeviceScene
    effects: Effects
    host: HostScene
    tiles: CameraTiles
    tile_stats: TileStats
    frame: CameraFrame
    width: int
    height: int


def prepare(scene: Scene, width: int, height: int, trace: TraceConfig = TraceConfig()) -> Prepared:
    """Compile `scene` for the device and bin its triangles into the camera's screen tiles at `width` x `height`.

    Args:
        scene: the host scene (at least one triangle).
        width: image width in pixels (> 0).
        height: image height in pixels (> 0).
        trace: static traversal settings the BVH is built for.

    Returns:
        The `Prepared` scene; its `effects` say which effects every program compiled for it contains.

    Raises:
        ValueError: a resolution that is not two positive integers.
        SceneError: a scene without triangles, or one whose scale around the camera the float32 camera path
            cannot trace (triangles would be dropped; the message says how many).
    """
    if not (isinstance(width, int) and isinstance(height, int)) or width <= 0 or height <= 0:
        raise ValueError(f"resolution: width and height must be positive integers, got {width} x {height}")
    if scene.n_triangles == 0:
        raise SceneError(f"{scene.source or scene.name}: the scene is empty (no triangles): nothing to render")
    dev, effects, host = compile_scene(scene, trace)
    frame = camera_frame(scene.camera, width, height)
    tiles, stats = camera_tiles(dev.geom, frame, width, height)  # binned on the device
    if stats.n_dropped:
        raise SceneError(
            f"{scene.source or scene.name}: {stats.n_dropped} of {scene.n_triangles} triangles cannot be traced in "
            f"{np.dtype(real_dtype()).name} from this camera (their edge planes or 1/volume over- or underflow: "
            "the scene is far too large or too small around the camera); rescale the scene"
        )
    return Prepared(scene, dev, effects, host, tiles, stats, frame, width, height)


def bin_camera(prep: Prepared) -> Prepared:
    """`prep` with its camera frame and screen tiles made again: the work a frame redoes when the camera moves.

    Timed frames call it first, so a frame's time includes the camera's binning (`prepare` already did it
    once; the same lists come out, so images do not change).

    Args:
        prep: the prepared scene.

    Returns:
        The `Prepared` with a new `frame`, `tiles` and `tile_stats` (whose ``seconds`` is this binning's).
    """
    frame = camera_frame(prep.scene.camera, prep.width, prep.height)
    tiles, stats = camera_tiles(prep.dev.geom, frame, prep.width, prep.height)
    return prep._replace(tiles=tiles, tile_stats=stats, frame=frame)
