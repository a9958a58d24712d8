"""Pinhole camera rays: image-plane positions in pixel units to world-space rays.

This module owns the image-plane convention of SPEC section 1: pixel (x, y) covers [x, x+1) x [y, y+1),
x to the right, y down, centre (x + 0.5, y + 0.5); vertical field of view; aspect = W / H. It knows nothing
of scenes beyond `Camera`, nor of sampling patterns.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxss.scene import Camera
from jaxss.trace._precision import real_dtype


class CameraFrame(NamedTuple):
    """Device form of a camera for a W x H image (traced arrays: a new camera does not recompile)."""

    origin: Float[Array, " 3"]
    forward: Float[Array, " 3"]
    right: Float[Array, " 3"]  # scaled by tan(fov / 2) * aspect: the half-width of the image plane at depth 1
    up: Float[Array, " 3"]  # scaled by tan(fov / 2)
    size: Float[Array, " 2"]  # (W, H)


def camera_frame(camera: Camera, width: int, height: int) -> CameraFrame:
    """The device form of `camera` for a `width` x `height` image, the input of `ray_directions`.

    Args:
        camera: the pinhole camera (world space, vertical field of view).
        width, height: the image size in pixels.

    Returns:
        A `CameraFrame` of traced arrays in the working precision (`real_dtype`): the origin, the unit forward
        axis, the right axis scaled by tan(fov / 2) * W / H, the true up axis scaled by tan(fov / 2), and the
        size (W, H).
    """
    right, up, fwd = camera.basis()
    tan_half = np.tan(np.radians(camera.fov_deg) / 2.0)
    aspect = width / height
    f32 = lambda x: jnp.asarray(np.asarray(x, np.float64), real_dtype())  # noqa: E731
    return CameraFrame(
        origin=f32(camera.position),
        forward=f32(fwd),
        right=f32(right * tan_half * aspect),
        up=f32(up * tan_half),
        size=f32([width, height]),
    )


def ray_directions(frame: CameraFrame, xy: Float[Array, "... 2"]) -> Float[Array, "... 3"]:
    """Unit world-space directions of the camera rays through image-plane positions `xy`.

    Args:
        frame: the camera, from `camera_frame`.
        xy: [..., 2] image-plane positions in pixel units, x to the right, y down; the centre of pixel (x, y) is
            (x + 0.5, y + 0.5).

    Returns:
        [..., 3] unit directions in world space; the rays start at `frame.origin`.
    """
    sx = 2.0 * xy[..., 0] / frame.size[0] - 1.0
    sy = 1.0 - 2.0 * xy[..., 1] / frame.size[1]
    d = frame.forward[None, :] * jnp.ones_like(sx)[..., None] + sx[..., None] * frame.right + sy[..., None] * frame.up
    inv = 1.0 / jnp.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2 + d[..., 2] ** 2)
    return d * inv[..., None]


def project_points(camera: Camera, width: int, height: int, points: np.ndarray):
    """Project world points onto the image plane of `camera` (host side, NumPy, float64).

    Args:
        camera: the pinhole camera.
        width, height: the image size in pixels.
        points: [P, 3] world-space points.

    Returns:
        (x, y, depth), each [P] float64: x and y in pixel units (x to the right, y down), depth the distance
        along the camera's forward axis. For points with depth <= 0 (at or behind the camera plane) x and y are
        computed as if at depth 1 and are no projection: test the depth first.
    """
    right, up, fwd = camera.basis()
    tan_half = np.tan(np.radians(camera.fov_deg) / 2.0)
    aspect = width / height
    rel = np.asarray(points, np.float64) - np.asarray(camera.position, np.float64)
    z = rel @ fwd
    zs = np.where(z > 0, z, 1.0)
    sx = (rel @ right) / (zs * tan_half * aspect)
    sy = (rel @ up) / (zs * tan_half)
    return (sx + 1.0) * 0.5 * width, (1.0 - sy) * 0.5 * height, z
