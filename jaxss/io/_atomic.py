"""Write files whole or not at all: write to a temporary name in the same folder, then rename."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from jaxss.io._faults import checkpoint


def write_bytes(path, data: bytes) -> Path:
    """Write `data` to `path` whole or not at all: a temporary file in the same folder, synced, then renamed.

    Args:
        path: the file to write (its folder is created).
        data: the bytes.

    Returns:
        `path` as a `Path`.

    Raises:
        OSError: the folder or file cannot be written (no temporary file is left behind).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, _mode(path))  # mkstemp makes the file private (0600); the result gets a plain file's mode
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        checkpoint("write")
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _mode(path: Path) -> int:
    """The permission bits `path` keeps (when it exists) or a new file gets (0666 less the umask)."""
    try:
        return path.stat().st_mode & 0o777
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def write_text(path, text: str) -> Path:
    """`write_bytes` of `text` encoded as UTF-8 to `path`."""
    return write_bytes(path, text.encode("utf-8"))


def write_json(path, obj) -> Path:
    """`write_text` of `obj` as indented standard JSON to `path` (NumPy scalars and arrays become numbers and lists).

    Non-finite floats are written as ``null`` (`finite_json`): standard JSON has no NaN or Infinity token.

    Args:
        path: the file to write.
        obj: dicts, lists, strings, numbers, None, NumPy values.

    Returns:
        `path` as a `Path`.
    """
    return write_text(path, dumps(obj, indent=2) + "\n")


def dumps(obj, **kwargs) -> str:
    """`json.dumps` of `finite_json(obj)` as standard JSON (no NaN or Infinity token; NumPy values converted).

    Args:
        obj: what `write_json` takes.
        **kwargs: further options of `json.dumps` (``indent``, ``sort_keys``).
    """
    return json.dumps(finite_json(obj), allow_nan=False, default=_default, **kwargs)


def finite_json(obj):
    """`obj` with NumPy values made plain and every non-finite float (NaN, +-Inf) replaced by None.

    Numbers that must be finite (scores) are checked before they are recorded; what is left non-finite is an
    absent number (a time not measured), written as ``null``.

    Args:
        obj: dicts, lists, tuples, numbers, NumPy values and anything else (kept as it is).
    """
    if isinstance(obj, (np.generic, np.ndarray)):
        obj = obj.tolist()
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_json(v) for v in obj]
    return obj


def write_png(path, image_uint8: np.ndarray) -> Path:
    """`write_bytes` of `image_uint8` ([H, W] or [H, W, 3] uint8) encoded as PNG to `path`."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.asarray(image_uint8)).save(buf, format="PNG")
    return write_bytes(path, buf.getvalue())


def write_npz(path, **arrays) -> Path:
    """`write_bytes` of the named `arrays` as a compressed NumPy ``.npz`` archive to `path`."""
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return write_bytes(path, buf.getvalue())


def _default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
