"""What a motion study measures between frames: where each pixel was, what changed, and the grid's TE curve.

`centre_surface` traces the pixel centres of a frame (the surfaces a camera sees), `visible_from` whether each of
them could be seen from another camera, and `reprojection` carries them into the previous frame's camera, giving the
motion and the pixels hidden or off screen there (disocclusions), the inputs of the motion-compensated
`jaxss.metrics.temporal_error`. `flag_churn` says how much of SAS's refinement moves between
frames; `temporal_equivalent_spp` reads a temporal error off the uniform grid's curve.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jaxss.render import Prepared
from jaxss.scene import Camera
from jaxss.study._equal import equivalent_spp
from jaxss.trace import any_hit, camera_closest_hit, image_blocks, project_points, ray_directions, status_names

# A surface point is visible from a camera when nothing lies on the segment between them short of this share of
# its length (the point's own surface ends the segment).
VISIBILITY_EPS = 1e-4
GRID_TOP = 64  # temporal errors are given as ratios to this grid's


class Surface(NamedTuple):
    """What a frame's pixel-centre rays hit (host arrays, float64).

    Attributes:
        obj: [H, W] ObjectID (-1: background).
        point: [H, W, 3] world-space hit points (background: NaN).
        direction: [H, W, 3] unit ray directions.
        camera: the frame's camera.
    """

    obj: np.ndarray
    point: np.ndarray
    direction: np.ndarray
    camera: Camera


def centre_surface(prep: Prepared) -> Surface:
    """Trace the pixel centres of `prep`'s camera (its tiles binned for it: `jaxss.render.bin_camera`).

    Args:
        prep: the prepared scene at this frame's camera.

    Raises:
        RuntimeError: the query reports a status bit (the camera-tile path sets none, so this is a bug).
    """
    w, h = prep.width, prep.height
    xy, bt, pix = image_blocks(w, h, np.array([[0.5, 0.5]], np.float32))
    hit = camera_closest_hit(prep.dev.geom, prep.tiles, prep.frame, jnp.asarray(xy), jnp.asarray(bt))
    d = np.asarray(ray_directions(prep.frame, jnp.asarray(xy)), np.float64).reshape(-1, 3)
    t = np.asarray(hit.t, np.float64).ravel()
    o = np.asarray(hit.obj).ravel()
    p = pix.ravel()
    keep = p >= 0
    status = int(np.bitwise_or.reduce(np.asarray(hit.status).ravel()[keep]))
    if status:
        raise RuntimeError(f"pixel centres of {prep.scene.name}: status {status_names(status)}")
    obj = np.full(w * h, -1, np.int32)
    direction = np.zeros((w * h, 3))
    tt = np.full(w * h, np.inf)
    obj[p[keep]], direction[p[keep]], tt[p[keep]] = o[keep], d[keep], t[keep]
    origin = np.asarray(prep.scene.camera.position, np.float64)
    with np.errstate(invalid="ignore"):
        point = np.where((obj >= 0)[:, None], origin + tt[:, None] * direction, np.nan)
    return Surface(obj.reshape(h, w), point.reshape(h, w, 3), direction.reshape(h, w, 3), prep.scene.camera)


def visible_from(prep: Prepared, camera: Camera, surface: Surface) -> np.ndarray:
    """Whether each pixel's surface point could be seen from `camera`'s position: an any-hit ray through the BVH
    from there to the point, short of it by `VISIBILITY_EPS` of the way (background pixels: along their direction,
    to infinity).

    Args:
        prep: the prepared scene (its geometry; any camera).
        camera: the other camera (the previous frame's).
        surface: the pixel-centre surfaces of this frame.

    Returns:
        [H, W] bool.

    Raises:
        RuntimeError: a ray reports a status bit (a traversal that could not finish exactly).
    """
    h, w = surface.obj.shape
    hit = (surface.obj >= 0).ravel()
    o = np.asarray(camera.position, np.float64)
    pts = np.nan_to_num(surface.point.reshape(-1, 3))
    d = np.where(hit[:, None], pts - o, surface.direction.reshape(-1, 3))
    t_max = np.where(hit, 1.0 - VISIBILITY_EPS, np.inf)
    dt = prep.dev.geom.tris.dtype  # the working precision
    blocked, status = any_hit(
        prep.dev.geom,
        jnp.asarray(np.broadcast_to(o, d.shape), dt),
        jnp.asarray(d, dt),
        jnp.asarray(t_max, dt),
        config=prep.host.trace,
    )
    bits = int(np.bitwise_or.reduce(np.asarray(status)))
    if bits:
        raise RuntimeError(f"visibility rays of {prep.scene.name}: status {status_names(bits)}")
    return ~np.asarray(blocked).reshape(h, w)


def reprojection(prev: Surface, cur: Surface, visible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where each pixel of frame `cur` was in frame `prev`, and whether its surface was on screen and seen there.

    A hit point is projected through the previous camera; a background pixel by its direction alone (it lies at
    infinity). A pixel is valid when its previous position lies between four pixel centres and its surface was
    `visible` from the previous camera: otherwise it was off screen or hidden there (a disocclusion). What the four
    centres around the previous position saw does not matter: the images are read there as they are, so a pixel
    beside a wire keeps the wire's flicker in the compensated error.

    Args:
        prev, cur: the surfaces of consecutive frames (same size).
        visible: [H, W] bool, `visible_from(prep, prev.camera, cur)`.

    Returns:
        (motion [H, W, 2] previous positions in pixels, pixel centres at +0.5; valid [H, W] bool).
    """
    h, w = cur.obj.shape
    hit = cur.obj >= 0
    cam = prev.camera
    pts = np.where(hit[..., None], cur.point, np.asarray(cam.position) + cur.direction).reshape(-1, 3)
    x, y, depth = project_points(cam, w, h, np.nan_to_num(pts))
    x, y, depth = x.reshape(h, w), y.reshape(h, w), depth.reshape(h, w)
    u, v = x - 0.5, y - 0.5
    inside = (depth > 0) & (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
    return np.stack([x, y], -1), inside & np.asarray(visible, bool)


def image_motion(motion: np.ndarray, valid: np.ndarray) -> float:
    """The median distance in pixels between each valid pixel and its previous position (NaN: none valid).

    Args:
        motion: [H, W, 2] previous positions, as `reprojection` gives.
        valid: [H, W] bool, the pixels to read (the hits among them: background moves only when the camera turns).
    """
    h, w = valid.shape
    ys, xs = np.mgrid[0:h, 0:w]
    d = np.hypot(motion[..., 0] - (xs + 0.5), motion[..., 1] - (ys + 0.5))
    return float(np.median(d[valid])) if valid.any() else float("nan")


def flag_churn(flags: np.ndarray, motions=None, valids=None) -> float:
    """The share of quadrant flags that differ from the previous frame's, mean over frames t >= 1.

    Without `motions`, a flag is compared with the same pixel's; with them, with the pixel nearest its previous
    position, over the valid pixels (a static scene seen by a moving camera then churns only where sampling does).

    Args:
        flags: [T, H, W, 4] bool, the refined quadrants of each frame.
        motions: optional [T, H, W, 2] previous positions (entry 0 unread), as `reprojection` gives.
        valids: [T, H, W] bool with `motions`.
    """
    f = np.asarray(flags, bool)
    t, h, w = f.shape[:3]
    shares = []
    for k in range(1, t):
        if motions is None:
            shares.append(float(np.mean(f[k] != f[k - 1])))
            continue
        m, ok = motions[k], valids[k]
        if not ok.any():
            continue
        px = np.clip(np.floor(m[..., 0]), 0, w - 1).astype(np.int64)
        py = np.clip(np.floor(m[..., 1]), 0, h - 1).astype(np.int64)
        shares.append(float(np.mean(f[k][ok] != f[k - 1][py[ok], px[ok]])))
    return float(np.mean(shares)) if shares else float("nan")


def temporal_equivalent_spp(te: float, grid: list[tuple[int, float]]) -> tuple[float | None, str]:
    """The uniform grid's spp whose temporal error equals `te`, interpolated in log spp (first crossing).

    Args:
        te: a run's temporal error.
        grid: (spp, temporal error) of the grid runs of the same scene and path.

    Returns:
        (spp, text) as `jaxss.study.equivalent_spp`: (None, "> 64") below every grid point, (None, "< 1") above.
    """
    pts = sorted(grid)
    return equivalent_spp(te, (np.array([p[0] for p in pts], float), np.array([p[1] for p in pts], float)))
