"""Mesh and image files read for scenes: trimesh for meshes, Pillow for images (host only, NumPy).

This module owns turning a file into arrays, with errors that name the file. It knows nothing of scene files'
keys (`jaxss.scene._reader` does) nor of JAX.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxss.scene._srgb import srgb_to_linear
from jaxss.scene._types import SceneError


def _read_image(path: Path) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            im.load()
            rgb = im.convert("RGB")
    except (OSError, UnidentifiedImageError, ValueError) as exc:
        raise ValueError(f"cannot read image file '{path}': {exc}") from exc
    arr = np.asarray(rgb, dtype=np.uint8)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"image file '{path}' is not a non-empty RGB image (shape {arr.shape})")
    return srgb_to_linear(arr / 255.0).astype(np.float32)


def read_image(path) -> np.ndarray:
    """Read an image file (any format Pillow reads) as linear RGB.

    Args:
        path: the image file (str or path-like).

    Returns:
        [h, w, 3] float32 linear RGB (row 0 = top), decoded from 8-bit sRGB.

    Raises:
        SceneError: the file cannot be read or is not a non-empty RGB image (the message names the file).
    """
    try:
        return _read_image(Path(path))
    except ValueError as exc:
        raise SceneError(str(exc)) from exc


def _read_mesh(path: Path, smooth: bool):
    import trimesh

    try:
        loaded = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many kinds of errors on bad files
        raise ValueError(f"cannot read mesh file '{path}': {type(exc).__name__}: {exc}") from exc
    if isinstance(loaded, trimesh.Scene):
        parts = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
        loaded = trimesh.util.concatenate(parts) if parts else None
    if not isinstance(loaded, trimesh.Trimesh):
        raise ValueError(f"mesh file '{path}' holds no triangle mesh (got {type(loaded).__name__})")
    v = np.asarray(loaded.vertices, dtype=np.float64)
    f = np.asarray(loaded.faces)
    if f.ndim != 2 or f.shape[0] == 0 or f.shape[1] != 3:
        raise ValueError(f"mesh file '{path}' has no faces")
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] == 0:
        raise ValueError(f"mesh file '{path}' has no vertices")
    bad = ~np.all(np.isfinite(v), axis=1)
    if bad.any():
        raise ValueError(
            f"mesh file '{path}' has {int(bad.sum())} vertices with NaN or Inf coordinates "
            f"(first: vertex {int(np.argmax(bad))})"
        )
    if f.min() < 0 or f.max() >= v.shape[0]:
        raise ValueError(
            f"mesh file '{path}' has face indices out of range [0, {v.shape[0]}): "
            f"min {int(f.min())}, max {int(f.max())}"
        )
    uv = getattr(loaded.visual, "uv", None) if getattr(loaded.visual, "kind", None) == "texture" else None
    if uv is not None:
        uv = np.asarray(uv, dtype=np.float64)
        if uv.shape != (v.shape[0], 2):
            uv = None
        elif not np.all(np.isfinite(uv)):
            raise ValueError(f"mesh file '{path}' has NaN or Inf texture coordinates")
    normals = None
    if smooth:
        normals = np.asarray(loaded.vertex_normals, dtype=np.float64)
        normals = np.where(np.isfinite(normals), normals, 0.0)
    return v, f.astype(np.int32), uv, normals


def read_mesh(path, smooth: bool = False):
    """Read a mesh file (any format trimesh reads; the meshes of a multi-mesh file are concatenated).

    Args:
        path: the mesh file (str or path-like).
        smooth: whether to return trimesh's per-vertex normals (non-finite components set to 0).

    Returns:
        ``(vertices, faces, uvs or None, normals or None)``: vertices [V, 3] float64, faces [F, 3] int32,
        uvs [V, 2] float64 when the file has texture coordinates for every vertex, normals [V, 3] float64 when
        `smooth`; positions in the file's own (local) space.

    Raises:
        SceneError: an invalid file (the message names the file): unreadable, no triangle mesh, no faces or
            no vertices, NaN or Inf vertex or texture coordinates, or face indices out of range.
    """
    try:
        return _read_mesh(Path(path), smooth)
    except ValueError as exc:
        raise SceneError(str(exc)) from exc
