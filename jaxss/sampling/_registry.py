"""The method registry: every sampling method by name, with its parameter schema and what studies need to know.

`METHODS` maps a name to a `Method`: its render and frames functions, its `Param` schema, and the metadata the
command line, the configs, the labels, the reports, the plots and the equal-quality code read instead of
asking for a method by name (its `role`, its `cost` parameter, how to label a setting). `render_method` is how
studies, the command line and notebooks run a method: unknown parameters are errors naming the known ones.

A new sampling method is a module with a render function returning `jaxss.render.RenderResult`, a frames
function (`warm_frames` makes one from `jaxss.render.sample_frames`) and a schema, plus one registration: an
entry of `_BUILTIN` below, or ``register_method(Method(...))`` from the researcher's own code (the serial
sweep, the report and the Python API then take it like a built-in). Nothing below this module imports the
registry. SAS takes its parameters as one record (`jaxss.sampling.sas.SASSetting`); its hooks
(`jaxss.sampling.sas._method`) make that record from the keywords.
"""

from __future__ import annotations

import hashlib
import inspect
from collections.abc import Callable
from dataclasses import dataclass

from jaxss.render import Prepared, RenderResult
from jaxss.sampling._params import Param, ParamError, parse_params
from jaxss.sampling._uniform import (
    FILTERED_PARAMS,
    GRID_PARAMS,
    JITTERED_PARAMS,
    filtered_frames,
    grid_frames,
    jittered_frames,
    render_filtered,
    render_grid,
    render_jittered,
)
from jaxss.sampling.sas import SAS_PARAMS
from jaxss.sampling.sas import _method as sas_method

# What a method is to a study (`Method.role`):
#   uniform:  a baseline that makes an error curve along its `cost` parameter (the equivalent spp are read off it);
#   baseline: another sampler a study sets the methods under study against (its own series; no curve);
#   adaptive: a method under study: the headline ratios set its cheapest matching setting against the baselines.
ROLES = ("uniform", "baseline", "adaptive")
# Keys of a run record that are not method parameters (the bookkeeping of `jaxss.study.expand`).
RUN_KEYS = ("study", "scene", "method", "width", "height", "repeats", "ref_spp", "smoke")
# Names no method parameter may take: the run records' keys, and the options `jaxss render` has of its own (each
# method parameter becomes an option of the same name).
RESERVED_PARAMS = RUN_KEYS + (
    "list",
    "out",
    "devices",
    "unit_blocks",
    "score",
    "rays_per_pixel",
    "time_per_frame",
    "help",
    "no_compile_cache",
    "command",
    "func",
)


def _format(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


@dataclass(frozen=True)
class Method:
    """A sampling method of the registry.

    Attributes:
        name: its registry name.
        render: ``render(prep, repeats=N, **params) -> RenderResult``, called with every parameter of the
            schema by keyword (defaults filled in) and `repeats` timed frames after a warm-up.
        params: its parameter schema.
        doc: one line on what it is.
        frames: ``frames(prep, **params) -> frame``: a warm function that renders one frame (as `render`
            times it, binning included) and waits for it, for timing methods interleaved (see `warm_frames`).
        role: what it is to a study, one of `ROLES` (default ``baseline``).
        cost: the parameter its cost grows with (``spp``), named in its labels and along which a ``uniform``
            method's curve runs; None: none.
        curve: the values of `cost` a scene's uniform curve is measured at outside a study (``jaxss render
            --score``); only for ``uniform`` methods.
        label_fn: ``label_fn(run, extras) -> str`` for a setting (a run record: ``method`` and its parameters;
            `extras` the bracket of its other parameters, see `extras`); None: `Method.label`'s default.
        series_fn: ``series_fn(run, extras) -> str``, the name of the curve a setting is drawn on; None: the
            default.
        named: parameters its label names itself (left out of the label's bracket of other parameters).
        canonical: ``canonical(params) -> dict``, the parameters as they decide the image (for SAS, tau
            resolved to the measure's default), for finding a setting among rows; None: the parsed parameters.
        highlights: (label, parameters) of the settings a report's summary lists for it where rows hold them
            (the first of the first adaptive method always, with a line saying when no row has it).
        expand_run: ``expand_run(run, fixed) -> run``: a config's run of this method made canonical (parameters
            that play no part dropped, so a setting runs once); None: as it is.
        quality: ``quality(prep, params, cache) -> (RenderResult, extra)``: a result whose image and flags a
            study checks bit-equal to the real run's and scores instead (SAS's sample cache); None: the run's.
        budget: ``budget(prep, params, rays_per_pixel=..., seconds_per_frame=..., repeats=...) -> (params,
            record)``: the parameters that meet a budget (``jaxss render --rays-per-pixel / --time-per-frame``);
            None: the method takes no budget.
        budget_picks: the parameters a budget chooses (given beside a budget, an error).
    """

    name: str
    render: Callable[..., RenderResult]
    params: tuple[Param, ...]
    doc: str
    frames: Callable[..., Callable[[], object]]
    role: str = "baseline"
    cost: str | None = None
    curve: tuple = ()
    label_fn: Callable[[dict], str] | None = None
    series_fn: Callable[[dict], str] | None = None
    named: tuple[str, ...] = ("seed",)
    canonical: Callable[[dict], dict] | None = None
    highlights: tuple[tuple[str, dict], ...] = ()
    expand_run: Callable[[dict, dict], dict] | None = None
    quality: Callable | None = None
    budget: Callable | None = None
    budget_picks: tuple[str, ...] = ()

    def __post_init__(self):
        def bad(what, problem):
            return ParamError(what, f"method {self.name!r}: {problem}")

        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise ParamError("name", f"a method's name is an identifier, got {self.name!r}")
        if self.role not in ROLES:
            raise bad("role", f"unknown role {self.role!r} (known: {', '.join(ROLES)})")
        names = [p.name for p in self.params]
        if len(set(names)) != len(names):
            raise bad("params", f"parameter names repeat: {names}")
        if self.cost is not None and self.cost not in names:
            raise bad("cost", f"{self.cost!r} is none of its parameters ({', '.join(names) or 'none'})")
        if self.role == "uniform" and (self.cost is None or not self.curve):
            raise bad("role", "a uniform method makes a curve: it needs a cost parameter and the curve's values")
        for v in self.curve:
            self.param(self.cost).parse(v)
        for p in self.params:
            if p.name in RESERVED_PARAMS:
                raise bad("params", f"{p.name!r} is reserved (run records' keys and jaxss render's own options: "
                          f"{', '.join(RESERVED_PARAMS)})")  # fmt: skip
        for _, params in self.highlights:
            self.parse(params)
        for k in self.budget_picks:
            self.param(k)

    @property
    def param_names(self) -> tuple[str, ...]:
        """The names of its parameters, in schema order."""
        return tuple(p.name for p in self.params)

    def param(self, name: str) -> Param:
        """The schema entry of parameter `name`.

        Raises:
            ParamError: the method has no such parameter.
        """
        for p in self.params:
            if p.name == name:
                return p
        raise ParamError(name, f"unknown parameter of method {self.name!r} (known: {', '.join(self.param_names)})")

    def parse(self, params: dict) -> dict:
        """`params` validated against the schema, defaults filled in (see `parse_params`)."""
        return parse_params(self.name, self.params, params)

    def run_params(self, run: dict) -> dict:
        """The parameters a run record sets (its keys of the schema whose value is not None)."""
        return {k: run[k] for k in self.param_names if run.get(k) is not None}

    def canonical_params(self, run: dict) -> dict:
        """A run's parameters as they decide its image (`canonical`), without its seed (seeds are crossed)."""
        p = self.parse(self.run_params(run))
        p = self.canonical(p) if self.canonical is not None else p
        return {k: v for k, v in p.items() if k != "seed"}

    def extras(self, run: dict, skip: tuple[str, ...] = ()) -> str:
        """The run's parameters off their defaults that its label does not name, as `` [jitter, angle_deg 20]``.

        Args:
            run: a run record.
            skip: parameters left out beside `named` and `cost`.

        Returns:
            ``""`` when every other parameter has its default.
        """
        parts = []
        for p in self.params:
            v = run.get(p.name)
            if p.name in self.named or p.name == self.cost or p.name in skip or v is None or v == p.default:
                continue
            if p.kind is bool:
                parts.append(p.name if v else f"no {p.name}")
            elif p.kind is tuple or p.kind is list:
                parts.append(f"{p.name} {'+'.join(map(_format, v))}")
            else:
                parts.append(f"{p.name} {_format(v)}")
        return f" [{', '.join(parts)}]" if parts else ""

    def label(self, run: dict) -> str:
        """A short name of a setting: its name, its cost (``grid 16 spp``) and its other parameters off their
        defaults (`extras`); or `label_fn`'s."""
        if self.label_fn is not None:
            return self.label_fn(run, self.extras(run))
        head = self.name
        if self.cost is not None and run.get(self.cost) is not None:
            head += f" {_format(run[self.cost])} {self.cost}"
        return head + self.extras(run)

    def series(self, run: dict) -> str:
        """The name of the curve a setting is drawn on: ``grid (uniform)`` for a uniform method, else its name
        and its parameters off their defaults other than its cost (`extras`); or `series_fn`'s."""
        if self.series_fn is not None:
            return self.series_fn(run, self.extras(run))
        if self.role == "uniform":
            return f"{self.name} (uniform)"
        return self.name + self.extras(run)

    def order(self, run: dict) -> tuple:
        """A sort key of settings: the index of each parameter's value among its choices, in schema order."""
        key = []
        for p in self.params:
            v = run.get(p.name)
            if p.choices is not None and p.kind is not tuple:
                key.append(p.choices.index(v) if v in p.choices else len(p.choices))
        return tuple(key)

    def source_digest(self) -> str:
        """A digest of the module that defines its render function when that lies outside jaxss ("" inside: the
        run digest covers jaxss's own sources), so a run hash changes when a registered method's code does."""
        module = inspect.getmodule(self.render)
        if module is None or module.__name__.split(".")[0] == "jaxss":
            return ""
        try:
            text = inspect.getsource(module)
        except (OSError, TypeError):  # no source to read (an interactive session): what names the code instead
            fns = (self.render, self.frames)
            text = repr([(module.__name__, getattr(f, "__qualname__", repr(f))) for f in fns])
            text += repr([p.record() for p in self.params])
        return hashlib.sha256(text.encode()).hexdigest()[:16]


_BUILTIN = (
    Method(
        "grid",
        render_grid,
        GRID_PARAMS,
        "the uniform n x n grid, box filter",
        grid_frames,
        role="uniform",
        cost="spp",
        curve=(1, 4, 9, 16, 25, 36, 64),
    ),
    Method(
        "jittered",
        render_jittered,
        JITTERED_PARAMS,
        "one keyed uniform sample per stratum, box filter",
        jittered_frames,
        role="uniform",
        cost="spp",
        curve=(1, 4, 9, 16, 25, 36, 64),
    ),
    Method(
        "filtered",
        render_filtered,
        FILTERED_PARAMS,
        "the grid with each sample's texture lookup filtered over its footprint (mip maps, box-filtered checkers)",
        filtered_frames,
        role="baseline",
        cost="spp",
        series_fn=lambda run, extras: "filtered (textures filtered)" + extras,
        highlights=(("filtered textures, 1 spp", {"spp": 1}),),
    ),
    Method(
        "sas",
        sas_method.render,
        SAS_PARAMS,
        "selective and adaptive supersampling (Jin et al. 2009)",
        sas_method.frames,
        role="adaptive",
        label_fn=sas_method.label,
        series_fn=sas_method.series,
        named=sas_method.NAMED,
        canonical=sas_method.canonical,
        highlights=sas_method.HIGHLIGHTS,
        expand_run=sas_method.expand_run,
        quality=sas_method.quality,
        budget=sas_method.budget,
        budget_picks=sas_method.BUDGET_PICKS,
    ),
)
BUILTIN_METHODS = tuple(m.name for m in _BUILTIN)
METHODS: dict[str, Method] = {m.name: m for m in _BUILTIN}


def register_method(method: Method, replace: bool = False) -> Method:
    """Add a sampling method to the registry, so the command line, the configs, the serial sweep, the reports
    and `render_method` take it like a built-in.

    Args:
        method: the `Method` (its schema and metadata are checked when it is made).
        replace: replace a method registered before under the same name (never a built-in).

    Returns:
        `method`.

    Raises:
        ParamError: the name is taken (by a built-in, or by another method without `replace`), or `method` is
            not a `Method`.
    """
    if not isinstance(method, Method):
        raise ParamError("method", f"register_method takes a jaxss.sampling.Method, got {type(method).__name__}")
    if method.name in BUILTIN_METHODS:
        raise ParamError("method", f"{method.name!r} is a built-in method; choose another name")
    if method.name in METHODS and not replace:
        raise ParamError("method", f"{method.name!r} is registered already (pass replace=True to replace it)")
    METHODS[method.name] = method
    return method


def unregister_method(name: str) -> None:
    """Remove a method added by `register_method` (a built-in stays).

    Args:
        name: the method's name.

    Raises:
        ParamError: `name` is a built-in, or no method of that name is registered.
    """
    if name in BUILTIN_METHODS:
        raise ParamError("method", f"{name!r} is a built-in method and stays")
    if name not in METHODS:
        raise ParamError("method", f"no method {name!r} is registered")
    del METHODS[name]


def methods_of(role: str) -> tuple[Method, ...]:
    """The registered methods of `role` (one of `ROLES`), in registry order."""
    if role not in ROLES:
        raise ParamError("role", f"unknown role {role!r} (known: {', '.join(ROLES)})")
    return tuple(m for m in METHODS.values() if m.role == role)


def get_method(name: str) -> Method:
    """The registry entry of method `name`.

    Args:
        name: a name from `METHODS`.

    Returns:
        Its `Method`.

    Raises:
        ParamError: an unknown method (the message lists the known ones).
    """
    if name not in METHODS:
        raise ParamError("method", f"unknown method {name!r} (known: {', '.join(METHODS)})")
    return METHODS[name]


def render_method(prep: Prepared, name: str, *, repeats: int = 5, **params) -> RenderResult:
    """Run the sampling method `name` with its parameters.

    Args:
        prep: the prepared scene.
        name: a name from `METHODS`.
        repeats: timed frames after the warm-up (medians reported).
        **params: the method's parameters (see `METHODS[name].params`); missing ones take their defaults.

    Returns:
        The method's `RenderResult`.

    Raises:
        ParamError: an unknown method, an unknown parameter, or a bad value (the message names it).
    """
    method = get_method(name)
    return method.render(prep, repeats=repeats, **method.parse(params))


def method_frames(prep: Prepared, name: str, **params) -> Callable[[], object]:
    """A warm function that renders one frame of method `name` and waits for it (see `Method.frames`).

    Args:
        prep: the prepared scene.
        name: a name from `METHODS`.
        **params: the method's parameters, checked against its schema.

    Returns:
        ``frame()``: one frame, binning included; compiled before it is returned.

    Raises:
        ParamError: an unknown method or parameter, or a bad value.
    """
    method = get_method(name)
    return method.frames(prep, **method.parse(params))
