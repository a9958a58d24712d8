"""Affine transforms of meshes on the host (NumPy, float64): the scene file's ``transform`` table."""

from __future__ import annotations

import numbers

import numpy as np

from jaxss.scene._primitives import _number, _vector


def transform_matrix(translate=(0.0, 0.0, 0.0), rotate_deg=(0.0, 0.0, 0.0), scale=1.0) -> np.ndarray:
    """The 4x4 affine matrix ``T @ Rz @ Ry @ Rx @ S``: scale, then rotate about X, Y, Z (degrees), then translate.

    Args:
        translate: the translation, three numbers.
        rotate_deg: the rotation angles about X, Y and Z in degrees, three numbers.
        scale: one number or three; components must be non-zero (a negative determinant mirrors the mesh, and
            whoever applies it must then flip the face winding).

    Returns:
        [4, 4] float64 matrix acting on column vectors (homogeneous coordinates).

    Raises:
        ValueError: an argument that is not finite numbers of the right count, or a zero scale component (the
            message starts with the argument's name).
    """
    t = _vector("translate", translate, 3)
    rx, ry, rz = np.radians(_vector("rotate_deg", rotate_deg, 3))
    if isinstance(scale, numbers.Real) and not isinstance(scale, bool):
        s = np.full(3, _number("scale", scale))
    else:
        s = _vector("scale", scale, 3)
    if np.any(s == 0.0):
        raise ValueError(f"scale: components must be non-zero, got {scale!r}")

    def rot(axis: int, angle: float) -> np.ndarray:
        c, sn = np.cos(angle), np.sin(angle)
        i, k = [(1, 2), (2, 0), (0, 1)][axis]
        m = np.eye(3)
        m[i, i] = c
        m[i, k] = -sn
        m[k, i] = sn
        m[k, k] = c
        return m

    m = np.eye(4)
    m[:3, :3] = rot(2, rz) @ rot(1, ry) @ rot(0, rx) @ np.diag(s)
    m[:3, 3] = t
    return m


def apply_transform(matrix, vertices, normals=None) -> tuple[np.ndarray, np.ndarray | None]:
    """Apply a 4x4 affine ``matrix`` to points and (optionally) normals.

    Args:
        matrix: [4, 4] affine matrix acting on column vectors (as from `transform_matrix`).
        vertices: [N, 3] points.
        normals: optional [N, 3] normals; they use the inverse transpose of the linear part and are
            renormalised (zero normals stay zero).

    Returns:
        (vertices [N, 3] float64, normals [N, 3] float64 or None when no normals are given).

    Raises:
        ValueError: `matrix` is not 4x4.
        numpy.linalg.LinAlgError: normals are given and the linear part is singular.
    """
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape != (4, 4):
        raise ValueError(f"matrix: expected a 4x4 matrix, got shape {m.shape}")
    lin = m[:3, :3]
    v = np.asarray(vertices, dtype=np.float64) @ lin.T + m[:3, 3]
    if normals is None:
        return v, None
    n = np.asarray(normals, dtype=np.float64) @ np.linalg.inv(lin)
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.where(ln > 0.0, n / np.where(ln > 0.0, ln, 1.0), 0.0)
    return v, n
