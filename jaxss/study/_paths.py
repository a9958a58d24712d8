"""Camera paths of motion studies: a study config's ``[motion]`` table, validated, and the cameras along a path.

A motion study (`jaxss.study.motion_sweep`) renders every method of its config on every frame of a camera path per
scene. The path belongs to the experiment, not to the scene file (one scene can be studied under several paths): a
config's ``[motion]`` table holds the frame counts and, per scene, the path's end (``position``, ``look_at``) and
optionally its start (``from_position``, ``from_look_at``; default: the scene's own camera). Position and look-at
move linearly from start to end over the frames; the up vector and field of view are the scene camera's::

    [motion]
    frames = 48             # frames of the full study (>= 2)
    smoke_frames = 4        # frames in smoke mode (>= 2)
    profile = [{ method = "grid", spp = 16 }, { method = "sas", variant = "both" }]

    [motion.paths.fence]
    position = [0.2, 0.85, 5.0]
    look_at = [0.6, 0.95, 0.0]
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from jaxss.io import InputError
from jaxss.scene import Camera, SceneError

_MOTION_KEYS = {"frames", "smoke_frames", "profile", "paths"}
_PATH_KEYS = {"position", "look_at", "from_position", "from_look_at"}


class MotionConfigError(InputError):
    """A ``[motion]`` table is invalid; the message names the file and the key."""


@dataclass(frozen=True)
class CameraPath:
    """A straight camera path: position and look-at move linearly from start to end.

    Attributes:
        position, look_at: the end of the path (world space).
        from_position, from_look_at: its start (None: the scene camera's).
    """

    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    from_position: tuple[float, float, float] | None = None
    from_look_at: tuple[float, float, float] | None = None

    def cameras(self, camera: Camera, frames: int) -> list[Camera]:
        """The `frames` cameras along the path, `camera`'s up vector and field of view kept.

        Args:
            camera: the scene's camera (the start where the path names none).
            frames: how many (>= 2); the first is the start and the last the end.

        Raises:
            SceneError: a camera along the path is invalid (look-at at its position, up along the view).
        """
        p0 = np.asarray(self.from_position or camera.position, np.float64)
        l0 = np.asarray(self.from_look_at or camera.look_at, np.float64)
        p1, l1 = np.asarray(self.position, np.float64), np.asarray(self.look_at, np.float64)
        out = []
        for s in np.linspace(0.0, 1.0, frames):
            pos, at = p0 + s * (p1 - p0), l0 + s * (l1 - l0)
            out.append(replace(camera, position=tuple(pos.tolist()), look_at=tuple(at.tolist())))
        return out


@dataclass(frozen=True)
class Motion:
    """A validated ``[motion]`` table.

    Attributes:
        frames: frames of the full study.
        smoke_frames: frames in smoke mode.
        paths: the camera path of each scene.
        profile: the settings whose temporal profile is drawn (each a partial run: ``method`` and parameters).
    """

    frames: int
    smoke_frames: int
    paths: dict[str, CameraPath]
    profile: tuple[dict, ...]

    def n_frames(self, smoke: bool) -> int:
        """Frames of the study in the given mode."""
        return self.smoke_frames if smoke else self.frames


def _vec(value, where: str):
    ok = isinstance(value, list) and len(value) == 3
    ok = ok and all(isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x) for x in value)
    if not ok:
        raise MotionConfigError(f"{where}: expected three finite numbers, got {value!r}")
    return tuple(float(x) for x in value)


def _frames(value, where: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < 2:
        raise MotionConfigError(f"{where}: expected an integer >= 2 (a temporal error needs two frames), got {value!r}")
    return value


def parse_motion(table, path, scenes) -> Motion:
    """Validate a config's ``[motion]`` table.

    Args:
        table: the table as TOML read it.
        path: the config file (named in messages).
        scenes: every scene the study may render (its scenes and its smoke scenes): each needs a path.

    Raises:
        MotionConfigError: an unknown or missing key, a bad value, or a scene without a path (the message names
            the file and the key).
    """
    where = f"{Path(path)}: motion"
    if not isinstance(table, dict):
        raise MotionConfigError(f"{where}: expected a table, got {table!r}")
    for k in table:
        if k not in _MOTION_KEYS:
            raise MotionConfigError(f"{where}.{k}: unknown key (known: {', '.join(sorted(_MOTION_KEYS))})")
    for k in ("frames", "smoke_frames", "paths"):
        if k not in table:
            raise MotionConfigError(f"{where}.{k}: missing")
    frames = _frames(table["frames"], f"{where}.frames")
    smoke_frames = _frames(table["smoke_frames"], f"{where}.smoke_frames")
    paths_t = table["paths"]
    if not isinstance(paths_t, dict):
        raise MotionConfigError(f"{where}.paths: expected a table of scene paths, got {paths_t!r}")
    paths = {}
    for scene, p in paths_t.items():
        key = f"{where}.paths.{scene}"
        if not isinstance(p, dict):
            raise MotionConfigError(f"{key}: expected a table, got {p!r}")
        for k in p:
            if k not in _PATH_KEYS:
                raise MotionConfigError(f"{key}.{k}: unknown key (known: {', '.join(sorted(_PATH_KEYS))})")
        vecs = {k: _vec(v, f"{key}.{k}") for k, v in p.items()}
        for k in ("position", "look_at"):
            if k not in p:
                raise MotionConfigError(f"{key}.{k}: missing (the path's end)")
        paths[scene] = CameraPath(**vecs)
    for s in scenes:
        if s not in paths:
            raise MotionConfigError(f"{where}.paths.{s}: missing (every scene of the study needs a camera path)")
    profile = table.get("profile", [])
    if not isinstance(profile, list) or not all(isinstance(e, dict) and "method" in e for e in profile):
        raise MotionConfigError(f"{where}.profile: expected a list of tables with a method, got {profile!r}")
    return Motion(frames, smoke_frames, paths, tuple(dict(e) for e in profile))


def path_cameras(motion: Motion, scene: str, camera: Camera, frames: int, where: str = "") -> list[Camera]:
    """The cameras of `scene`'s path, its problems named as config errors.

    Args:
        motion: the validated table.
        scene: the scene's name in the config.
        camera: the scene's camera.
        frames: how many frames.
        where: the config file (named in messages).

    Raises:
        MotionConfigError: a camera along the path is invalid.
    """
    try:
        return motion.paths[scene].cameras(camera, frames)
    except SceneError as exc:
        raise MotionConfigError(f"{where}: motion.paths.{scene}: a camera along the path is invalid ({exc})") from None
