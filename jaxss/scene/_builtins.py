"""Built-in scenes: TOML files shipped in ``jaxss/scene/builtin/``, each dominated by one source of aliasing.

All are framed for square images. ``get_scene`` takes a built-in name or a path to a ``.toml`` file.
"""

from __future__ import annotations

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
