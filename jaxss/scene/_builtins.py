"""Built-in scenes: TOML files shipped in ``jaxss/scene/builtin/``, each dominated by one source of aliasing.

All are framed for square images. ``get_scene`` takes a built-in name or a path to a ``.toml`` file.
"""

from __future__ import annotations

import hashlib
import tomllib
from pathlib import Path

from jaxss.scene._load import load_scene
from jaxss.scene._types import Scene, SceneError

SCENES_DIR = Path(__file__).resolve().parent / "builtin"

BUILTIN_SCENES: dict[str, str] = {
    "bunny": "the Stanford bunny (~100k triangles) on a floor, one shadowing point light: default benchmark",
    "fence": "dark posts and sub-pixel wires receding against a bright sky: silhouettes, thin geometry",
    "shadows": "boxes, spheres, a table and posts under a small point light and a sun: hard shadow edges",
    "whitted": "mirror and glass spheres over a checkerboard, max_depth 5: reflection and refraction",
    "texture": "a checker-grid image tiled over a plane seen at a grazing angle to the horizon: texture",
    "duck": "a textured duck mesh on a floor: texture and silhouettes on a mesh with UVs",
}

DEFAULT_SCENE = "bunny"


def list_builtins() -> list[str]:
    """Names of the built-in scenes."""
    return list(BUILTIN_SCENES)


def _unknown(name: str) -> SceneError:
    return SceneError(
        f"unknown scene {name!r}: not a built-in (known: {', '.join(BUILTIN_SCENES)}) and not a path to a .toml file"
    )


def builtin_path(name: str) -> Path:
    """The TOML file of a built-in scene.

    Args:
        name: a name from `BUILTIN_SCENES`.

    Returns:
        Its path under `SCENES_DIR`.

    Raises:
        SceneError: `name` is not a built-in scene.
    """
    if name not in BUILTIN_SCENES:
        raise _unknown(name)
    return SCENES_DIR / f"{name}.toml"


def get_scene(name_or_path) -> Scene:
    """Load a built-in scene by name, or a scene file by path.

    Args:
        name_or_path: a name from `BUILTIN_SCENES`, or a ``str`` or ``Path`` to a ``.toml`` scene file.

    Returns:
        The `Scene`.

    Raises:
        SceneError: an unknown name, or an invalid scene file (the message names the file and the key).
    """
    if isinstance(name_or_path, str) and name_or_path in BUILTIN_SCENES:
        return load_scene(builtin_path(name_or_path))
    path = Path(name_or_path)
    if isinstance(name_or_path, Path) or path.suffix == ".toml" or path.exists():
        return load_scene(name_or_path)
    raise _unknown(str(name_or_path))


def _files_named(data, base: Path):
    """The files a parsed scene file refers to: every ``mesh`` and ``path`` string, relative to `base`."""
    if isinstance(data, dict):
        for k, v in data.items():
            if k in ("mesh", "path") and isinstance(v, str):
                yield base / v
                if v.lower().endswith(".obj"):  # trimesh also reads the material libraries an OBJ names
                    yield from _obj_libraries(base / v)
            else:
                yield from _files_named(v, base)
    elif isinstance(data, list):
        for v in data:
            yield from _files_named(v, base)


def _obj_libraries(obj: Path):
    try:
        with obj.open(errors="replace") as f:
            for line in f:
                if line.startswith("mtllib "):
                    yield obj.parent / line.split(None, 1)[1].strip()
    except OSError:
        return


def scene_digest(name_or_path) -> str:
    """16 hex digits of the SHA-256 of a scene's file and of every mesh and image file it names.

    Editing the scene file or any of its assets changes the digest (study rows are keyed by it, so such an
    edit redoes them). A file that cannot be read is hashed as its path and the error, so loading the scene
    reports it as usual.

    Args:
        name_or_path: what `get_scene` takes.

    Raises:
        SceneError: an unknown name.
    """
    if isinstance(name_or_path, str) and name_or_path in BUILTIN_SCENES:
        path = builtin_path(name_or_path)
    else:
        path = Path(name_or_path)
        if not (isinstance(name_or_path, Path) or path.suffix == ".toml" or path.exists()):
            raise _unknown(str(name_or_path))
    h = hashlib.sha256()
    text, files = _scene_files(path)
    h.update(text + b"\0")
    for f in files:
        h.update(str(f.relative_to(path.parent)).encode() + b"\0" + _file_digest(f) + b"\0")
    return h.hexdigest()[:16]


_DIGESTS: dict[tuple, bytes] = {}
_SCENE_FILES: dict[tuple, tuple[bytes, list[Path]]] = {}


def _scene_files(path: Path) -> tuple[bytes, list[Path]]:
    """A scene file's bytes and the sorted files it names, cached by (path, mtime, size) like `_file_digest` (a
    study hashes each of its runs' scenes; parsing the file is most of that). An unreadable or invalid file gives
    its path and the error, and no files, uncached."""
    try:
        st = path.stat()
        key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
        if key not in _SCENE_FILES:
            text = path.read_bytes()
            _SCENE_FILES[key] = text, sorted(set(_files_named(tomllib.loads(text.decode("utf-8")), path.parent)))
        return _SCENE_FILES[key]
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        return f"{path}: {type(exc).__name__}".encode(), []


def _file_digest(f: Path) -> bytes:
    """SHA-256 of a file's bytes, cached by (path, mtime, size) (a study hashes each run's scene assets)."""
    try:
        st = f.stat()
    except OSError as exc:
        return f"{f}: {type(exc).__name__}".encode()
    key = (str(f.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _DIGESTS:
        try:
            _DIGESTS[key] = hashlib.sha256(f.read_bytes()).digest()
        except OSError as exc:
            return f"{f}: {type(exc).__name__}".encode()
    return _DIGESTS[key]
