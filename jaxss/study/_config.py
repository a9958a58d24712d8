"""Study configs: experiments as data, validated against the method registry and expanded into flat runs.

A config (TOML, see `experiments/configs/`) says what is fixed (`[fixed]`: resolution, repeats, reference
samples, seeds, colour measure), what is under study (`[study]`: scenes and a list of methods, each with lists
of parameter values to cross) and a `[smoke]` table of overrides that makes the whole study run in seconds.
`expand` turns it into a list of flat dicts, one per run. Method parameter names and values are checked
against each method's schema in `jaxss.sampling.METHODS`, the one place they are declared; the `[fixed]` and
`[smoke]` tables against schemas of the same `Param` entries here (`FIXED_PARAMS`, `SMOKE_PARAMS`), which reuse
the methods' entries where a key is one of their parameters.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import tomllib
from pathlib import Path

from jaxss.io import InputError, provenance
from jaxss.sampling import METHODS, Param, ParamError, check_jittered_spp
from jaxss.scene import BUILTIN_SCENES, scene_digest

# ``motion``: a camera path per scene, for a motion study (`jaxss.study.motion_sweep`, validated there)
_TOP_KEYS = {"name", "description", "command", "expected_minutes", "under_study", "fixed", "study", "smoke", "motion"}


def _ssim_size(n: int) -> str | None:
    """Whether an image side suits SSIM's 11 x 11 window: None, or the problem."""
    return None if n >= 16 else f"must be at least 16 (SSIM uses an 11 x 11 window), got {n!r}"


# What `[fixed]` may hold: every run's resolution, timing and reference, and the values crossed with the
# methods (seeds) or filled in where a method does not sweep them (measure). Missing keys stay unset.
FIXED_PARAMS = (
    Param("width", int, None, "image width in pixels", check=_ssim_size),
    Param("height", int, None, "image height in pixels", check=_ssim_size),
    Param("repeats", int, None, "timed frames of each run after its warm-up", low=0),
    Param(
        "ref_spp",
        int,
        None,
        "samples per pixel of the references (the jittered sampler's)",
        low=1,
        check=check_jittered_spp,
    ),
    Param("seeds", list, (0,), "seeds, crossed with every method that has a seed", each=METHODS["sas"].param("seed")),
    METHODS["sas"].param("measure"),
)
# What `[smoke]` may hold: replacements of the fixed values and of the scenes; beside them, any parameter of a
# method of the study, whose value list replaces that method's (swept or at its default; each value checked and
# normalised by the schema of each method of the study that takes the key, see `_validate` and `expand`).
SMOKE_PARAMS = FIXED_PARAMS + (
    Param("scenes", list, None, "scenes that replace the study's", each=Param("scene", str, None, "a scene")),
)
_FIXED_KEYS = tuple(p.name for p in FIXED_PARAMS)
_FIXED = {p.name: p for p in FIXED_PARAMS}
_FIXED_DEFAULT = {p.name: p.default for p in FIXED_PARAMS}
_SMOKE_OWN = tuple(p.name for p in SMOKE_PARAMS)
# Seeds come from `fixed.seeds` (crossed with every method that has a seed), not from a method's own table.
_NOT_SWEPT = {"seed"}


class ConfigError(InputError):
    """A study config is invalid; the message names the file and the key."""


def load_config(path) -> dict:
    """Read and validate a study config.

    Args:
        path: the TOML file.

    Returns:
        The config as a dict, with ``_path`` added.

    Raises:
        ConfigError: unreadable or invalid TOML, an unknown or missing key, a bad value (the message names the
            file and the key).
    """
    path = Path(path)
    try:
        cfg = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such config file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read config ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    _validate(cfg, path)
    cfg["_path"] = str(path)
    return cfg


def method_keys(name: str) -> list[str]:
    """The keys a ``[[study.methods]]`` table of method `name` may hold: ``name`` and its swept parameters."""
    return ["name"] + [k for k in METHODS[name].param_names if k not in _NOT_SWEPT]


def check_scenes(scenes, key: str, where: str = ""):
    """Check scene names of a config or a command line.

    Args:
        scenes: the names (built-in scene names or ``.toml`` paths).
        key: the config key or option they came from (named in the message).
        where: a prefix of the message (the config file).

    Raises:
        ConfigError: an entry is neither a built-in scene nor a ``.toml`` path.
    """
    for s in scenes:
        if s not in BUILTIN_SCENES and not str(s).endswith(".toml"):
            raise ConfigError(f"{where}{key}: unknown scene {s!r} (known: {', '.join(BUILTIN_SCENES)})")


def _validate(cfg: dict, path: Path):
    def err(key, msg):
        return ConfigError(f"{path}: {key}: {msg}")

    for k in cfg:
        if k not in _TOP_KEYS:
            raise err(k, f"unknown key (known: {', '.join(sorted(_TOP_KEYS))})")
    for k in ("name", "fixed", "study"):
        if k not in cfg:
            raise err(k, "missing")
    _check_table(err, "fixed", cfg["fixed"], FIXED_PARAMS)
    smoke = cfg.get("smoke", {})
    if not isinstance(smoke, dict):
        raise err("smoke", f"expected a table, got {smoke!r}")
    own = {p.name for p in SMOKE_PARAMS}
    _check_table(err, "smoke", {k: v for k, v in smoke.items() if k in own}, SMOKE_PARAMS)
    study = cfg["study"]
    scenes = study.get("scenes")
    if not isinstance(scenes, list) or not scenes:
        raise err("study.scenes", "expected a non-empty list of scene names")
    check_scenes(scenes, "study.scenes", f"{path}: ")
    check_scenes(cfg.get("smoke", {}).get("scenes", []), "smoke.scenes", f"{path}: ")
    methods = study.get("methods")
    if not isinstance(methods, list) or not methods:
        raise err("study.methods", "expected a non-empty list of [[study.methods]] tables")
    for i, m in enumerate(methods):
        name = m.get("name")
        if name not in METHODS:
            raise err(f"study.methods[{i}].name", f"unknown method {name!r} (known: {', '.join(METHODS)})")
        keys = method_keys(name)
        for k, v in m.items():
            if k not in keys:
                hint = "; seeds come from fixed.seeds" if k in _NOT_SWEPT else ""
                raise err(f"study.methods[{i}].{k}", f"unknown key for {name} (known: {', '.join(keys)}){hint}")
            if k == "name":
                continue
            if not isinstance(v, list):
                raise err(f"study.methods[{i}].{k}", f"expected a list of values, got {v!r}")
            for x in v:
                try:
                    METHODS[name].param(k).parse(x)
                except ParamError as exc:
                    raise err(f"study.methods[{i}].{k}", exc.problem) from None
    # `[smoke]` beside the fixed keys and the scenes: any parameter of a method of the study (seeds aside) replaces
    # that method's values (its swept list, or its default), checked by that method's schema
    takes = {k for m in methods for k in METHODS[m["name"]].param_names if k not in _NOT_SWEPT}
    for key, values in smoke.items():
        if key in own:
            continue
        if key not in takes:
            known = ", ".join(sorted(own | takes))
            hint = "; seeds come from fixed.seeds" if key in _NOT_SWEPT else ""
            raise err(f"smoke.{key}", f"unknown key: neither a fixed key nor a parameter of the study's methods "
                      f"(known: {known}){hint}")  # fmt: skip
        for m in methods:
            if key in METHODS[m["name"]].param_names:
                each = Param(key, list, None, f"values of {m['name']}'s {key}", each=METHODS[m["name"]].param(key))
                _check_table(err, "smoke", {key: values}, (each,))


def _check_table(err, table: str, values, schema: tuple[Param, ...]):
    """Check a config table against its schema: every key known, every value one its entry parses."""
    if not isinstance(values, dict):
        raise err(table, f"expected a table, got {values!r}")
    known = {p.name: p for p in schema}
    for k, v in values.items():
        if k not in known:
            raise err(f"{table}.{k}", f"unknown key (known: {', '.join(sorted(known))})")
        try:
            known[k].parse(v)
        except ParamError as exc:
            raise err(f"{table}.{k}", exc.problem) from None


def expand(cfg: dict, smoke: bool = False, scenes: list[str] | None = None) -> list[dict]:
    """The runs of a study as flat dicts (scene, method and its parameters, resolution, seed, ...).

    Args:
        cfg: a config from `load_config`.
        smoke: apply the config's ``[smoke]`` overrides.
        scenes: scene names that replace the study's (or the smoke mode's).

    Returns:
        One dict per distinct run (a setting whose parameter plays no part runs once).
    """
    fixed = dict(cfg["fixed"])
    study = cfg["study"]
    over = cfg.get("smoke", {}) if smoke else {}
    fixed.update({k: v for k, v in over.items() if k in _FIXED_KEYS})
    fixed = {k: _FIXED[k].parse(v) for k, v in fixed.items()}  # normalised as the schema reads them
    scenes = scenes or over.get("scenes", study["scenes"])
    runs = []
    for scene in scenes:
        for m in study["methods"]:
            method = METHODS[m["name"]]
            axes = {k: v for k, v in m.items() if k != "name"}
            for k in method.param_names:  # a smoke value list replaces the method's (its swept list or default)
                if smoke and k in over and k not in _SMOKE_OWN:
                    axes[k] = over[k]
            # every value normalised by its schema (10 and 10.0 of a float are one setting, hashed once)
            axes = {k: [method.param(k).parse(x) for x in v] for k, v in axes.items()}
            keys = sorted(axes)
            for seed in fixed.get("seeds", _FIXED_DEFAULT["seeds"]):
                for values in itertools.product(*(axes[k] for k in keys)):
                    run = {
                        "study": cfg["name"],
                        "scene": scene,
                        "method": m["name"],
                        **dict(zip(keys, values, strict=True)),
                    }
                    if method.expand_run is not None:  # what plays no part dropped: the setting runs once
                        run = method.expand_run(run, fixed)
                    if "seed" in method.param_names:
                        run["seed"] = seed
                    run.update({k: fixed[k] for k in ("width", "height", "repeats", "ref_spp") if k in fixed})
                    run["smoke"] = smoke
                    runs.append(run)
    # runs that do not depend on the seed (the grid): keep one of each
    seen, out = set(), []
    for r in runs:
        h = run_hash(r)
        if h not in seen:
            seen.add(h)
            out.append(r)
    return out


def run_hash(run: dict) -> str:
    """A run's key: 16 hex digits of the SHA-256 of its sorted JSON, its scene's content and the run code's digest.

    Args:
        run: one run of `expand`.

    A sweep resumes by these keys and keeps only the rows of its current runs, so a row is redone after any
    change that could change it: the scene's file or its meshes and images (`jaxss.scene.scene_digest`), the
    image-making sources, the metrics, the code that runs and scores a row, or the version of a package that
    decodes the scene's inputs (`jaxss.io.provenance.run_digest`); for a method registered from outside jaxss,
    the module that defines it (`jaxss.sampling.Method.source_digest`).
    """
    key = {"run": run, "code": provenance.run_digest(), "scene": scene_digest(run["scene"])}
    method = METHODS.get(run["method"])
    if method is not None and method.source_digest():  # a method registered from outside jaxss: its module too
        key["method_code"] = method.source_digest()
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
