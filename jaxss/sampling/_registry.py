"""The method registry: every sampling method by name, with its parameter schema.

`METHODS` maps a name to a `Method` (its render function and `Param` schema). `render_method` is how studies,
the command line and notebooks run a method: unknown parameters are errors naming the known ones. A new
sampling method is a module of this package with a render function returning `jaxss.render.RenderResult` and a
schema, plus one entry here; nothing below this module imports the registry. SAS takes its parameters as one
record (`jaxss.sampling.sas.SASSetting`); its entry here makes that record from the keywords.
"""

from __future__ import annotations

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
from jaxss.sampling.sas import SAS_PARAMS, SASSetting, render_sas, sas_frames


@dataclass(frozen=True)
class Method:
    """A sampling method of the registry.

    Attributes:
        name: its registry name.
        render: ``render(prep, repeats=..., **params) -> RenderResult``.
        params: its parameter schema.
        doc: one line on what it is.
        frames: ``frames(prep, **params) -> frame``: a warm function that renders one frame (as `render`
            times it, binning included) and waits for it, for timing methods interleaved.
    """

    name: str
    render: Callable[..., RenderResult]
    params: tuple[Param, ...]
    doc: str
    frames: Callable[..., Callable[[], object]]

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


def _render_sas(prep: Prepared, repeats: int = 5, **params) -> RenderResult:
    """`render_sas` with its setting's parameters as keywords (the registry's protocol)."""
    return render_sas(prep, SASSetting.parse(params), repeats)


def _sas_frames(prep: Prepared, **params) -> Callable[[], object]:
    """`sas_frames` with its setting's parameters as keywords (the registry's protocol)."""
    return sas_frames(prep, SASSetting.parse(params))


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("grid", render_grid, GRID_PARAMS, "the uniform n x n grid, box filter", grid_frames),
        Method(
            "jittered",
            render_jittered,
            JITTERED_PARAMS,
            "one keyed uniform sample per stratum, box filter",
            jittered_frames,
        ),
        Method(
            "filtered",
            render_filtered,
            FILTERED_PARAMS,
            "the grid with each sample's texture lookup filtered over its footprint (mip maps, box-filtered checkers)",
            filtered_frames,
        ),
        Method("sas", _render_sas, SAS_PARAMS, "selective and adaptive supersampling (Jin et al. 2009)", _sas_frames),
    )
}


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
