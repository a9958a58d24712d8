"""A scene made ready for one camera and resolution: compiled to the device and binned into screen tiles.

This module owns the work done once per (scene, resolution): `compile_scene` (BVH, device tables, light
cells, `Effects`) and the camera's screen-tile binning (device passes, `jaxss.trace.camera_tiles`). Every
render, sampling method and study takes a `Prepared`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from jax.sharding import Mesh

from jaxss.render._compile import DeviceScene, HostScene, compile_scene
from jaxss.render._devices import UNIT_BLOCKS, active, local, replicate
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
    mesh: Mesh | None = None  # the devices a frame's ray blocks are sharded over (None: one device)
    unit_blocks: int = UNIT_BLOCKS  # blocks of 64 camera rays per work unit: the shape camera passes compile for


def prepare(
    scene: Scene,
    width: int,
    height: int,
    trace: TraceConfig = TraceConfig(),
    mesh: Mesh | None = None,
    unit_blocks: int = UNIT_BLOCKS,
) -> Prepared:
    """Compile `scene` for the device and bin its triangles into the camera's screen tiles at `width` x `height`.

    Args:
        scene: the host scene (at least one triangle).
        width: image width in pixels (> 0).
        height: image height in pixels (> 0).
        trace: static traversal settings the BVH is built for.
        mesh: a device mesh (`jaxss.render.block_mesh`) to shard every frame's ray blocks over, the scene data
            replicated on each device; the image and ray counts are those of one device, bit for bit. None, or a
            mesh of one device: one device.
        unit_blocks: blocks of 64 camera rays per work unit: camera passes are cut into units of this shape,
            dealt to the devices in equal shares (the default keeps a 256 x 256 pass of one sample per pixel
            one unit).

    Returns:
        The `Prepared` scene; its `effects` say which effects every program compiled for it contains.

    Raises:
        ValueError: a resolution that is not two positive integers.
        SceneError: a scene without triangles, or one whose scale around the camera the float32 camera path
            cannot trace (triangles would be dropped; the message says how many).
    """
    if not (isinstance(width, int) and isinstance(height, int)) or width <= 0 or height <= 0:
        raise ValueError(f"resolution: width and height must be positive integers, got {width} x {height}")
    if not isinstance(unit_blocks, int) or isinstance(unit_blocks, bool) or unit_blocks < 1:
        raise ValueError(f"unit_blocks: expected a positive integer, got {unit_blocks!r}")
    if scene.n_triangles == 0:
        raise SceneError(f"{scene.source or scene.name}: the scene is empty (no triangles): nothing to render")
    dev, effects, host = compile_scene(scene, trace)
    mesh = active(mesh)
    frame = camera_frame(scene.camera, width, height)
    tiles, stats = camera_tiles(dev.geom, frame, width, height)  # binned on the device
    if stats.n_dropped:
        raise SceneError(
            f"{scene.source or scene.name}: {stats.n_dropped} of {scene.n_triangles} triangles cannot be traced in "
            f"{np.dtype(real_dtype()).name} from this camera (their edge planes or 1/volume over- or underflow: "
            "the scene is far too large or too small around the camera); rescale the scene"
        )
    dev, tiles = replicate((dev, tiles), mesh)  # on every device of a mesh (binned on the first, as on one)
    return Prepared(scene, dev, effects, host, tiles, stats, frame, width, height, mesh, unit_blocks)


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
    geom = prep.dev.geom if active(prep.mesh) is None else local(prep.dev.geom, 0, prep.mesh)
    tiles, stats = camera_tiles(geom, frame, prep.width, prep.height)  # on the first device of a mesh
    return prep._replace(tiles=replicate(tiles, prep.mesh), tile_stats=stats, frame=frame)
