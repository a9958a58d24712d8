"""The checks every scene value passes, from a scene file or from Python: finite vectors, colours and numbers.

The scene types (`jaxss.scene.Camera`, `Light`, `Material`, `Texture`, `Scene`) run them on construction, so
the TOML reader and the Python API share one validation; a failure is a `SceneError` naming the field.
"""

from __future__ import annotations

import numpy as np

from jaxss.io import InputError


class SceneError(InputError):
    """A scene (file or Python object) is invalid. The message names the file, the key and the value."""


def _vec3(value, where: str) -> tuple[float, float, float]:
    """`value` as 3 finite floats, or a `SceneError` naming `where` (the one check of every scene vector)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise SceneError(f"{where}: expected 3 numbers, got {value!r}") from exc
    if arr.shape != (3,):
        raise SceneError(f"{where}: expected 3 numbers, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise SceneError(f"{where}: values must be finite, got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _color(value, where: str) -> tuple[float, float, float]:
    """`value` as a linear RGB colour: 3 finite floats >= 0."""
    rgb = _vec3(value, where)
    if min(rgb) < 0.0:
        raise SceneError(f"{where}: colour components must be >= 0, got {value!r}")
    return rgb


def _number(value, where: str) -> float:
    """`value` as a finite float."""
    try:
        x = float(value)
    except (TypeError, ValueError) as exc:
        raise SceneError(f"{where}: expected a number, got {value!r}") from exc
    if not np.isfinite(x):
        raise SceneError(f"{where}: must be finite, got {value!r}")
    return x


def _set(obj, **values):
    """Set fields of a frozen dataclass (its `__post_init__` stores the checked values)."""
    for k, v in values.items():
        object.__setattr__(obj, k, v)
