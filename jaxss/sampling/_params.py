"""Parameter schemas of the sampling methods: each parameter's name, type, default, range and meaning.

A method's schema is the one place its parameter names live: `render_method` checks calls against it, the
command line checks its flags against it, and study configs are validated against it (and a config's own
tables against a schema of the same entries). Unknown names are errors, never swallowed.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable
from dataclasses import dataclass

from jaxss.io import InputError


class ParamError(InputError):
    """A method parameter is unknown or has a bad value. `param` names it; the message starts with it."""

    def __init__(self, param: str, problem: str):
        super().__init__(f"{param}: {problem}")
        self.param = param
        self.problem = problem


@dataclass(frozen=True)
class Param:
    """One parameter of a sampling method.

    Attributes:
        name: the keyword argument.
        kind: `int`, `float`, `bool`, `str`, `tuple` (a tuple of strings) or `list` (a non-empty list of values,
            each parsed by `each`).
        default: the value when not given.
        doc: what it means, with units.
        low, high: inclusive bounds for numbers (None: unbounded).
        choices: the allowed values (strings), or of each element for a tuple.
        nullable: whether None is allowed (it then means "the method's default", see `doc`).
        check: an extra rule: returns a problem (a message) or None.
        each: for a `list`, the entry each element is parsed by (None: elements of any kind).
    """

    name: str
    kind: type
    default: object
    doc: str
    low: float | None = None
    high: float | None = None
    choices: tuple | None = None
    nullable: bool = False
    check: Callable[[object], str | None] | None = None
    each: Param | None = None

    def parse(self, value):
        """The validated value (ints given for a float become floats; lists for a tuple become tuples).

        Args:
            value: the given value.

        Returns:
            The value, converted as above; for a `list`, a list of the elements as `each` parses them.

        Raises:
            ParamError: a value of the wrong type, out of range, not among the choices, or failing `check` (for
                a `list`, also an element that `each` rejects: the message names this parameter).
        """
        if value is None:
            if self.nullable:
                return None
            raise ParamError(self.name, "must be given (None is not allowed)")
        bad = ParamError(self.name, f"expected {self._kind_name()}, got {value!r}")
        if self.kind is bool:
            if not isinstance(value, bool):
                raise bad
        elif self.kind is int:
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                raise bad
            value = int(value)
        elif self.kind is float:
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise bad
            value = float(value)
            if value != value or value in (float("inf"), float("-inf")):
                raise ParamError(self.name, f"must be finite, got {value!r}")
        elif self.kind is str:
            if not isinstance(value, str):
                raise bad
        elif self.kind is tuple:
            if isinstance(value, str) or not isinstance(value, (list, tuple)):
                raise bad
            value = tuple(value)
            if not all(isinstance(v, str) for v in value):
                raise bad
        elif self.kind is list:
            return self._parse_list(value, bad)
        if self.low is not None and value < self.low:
            raise ParamError(self.name, f"must be >= {self.low:g}, got {value!r}")
        if self.high is not None and value > self.high:
            raise ParamError(self.name, f"must be <= {self.high:g}, got {value!r}")
        if self.choices is not None:
            for v in value if self.kind is tuple else (value,):
                if v not in self.choices:
                    raise ParamError(self.name, f"unknown value {v!r} (known: {', '.join(map(str, self.choices))})")
        if self.check is not None:
            problem = self.check(value)
            if problem:
                raise ParamError(self.name, problem)
        return value

    def _parse_list(self, value, bad: ParamError) -> list:
        if isinstance(value, str) or not isinstance(value, (list, tuple)) or not value:
            raise bad
        if self.each is not None:
            try:
                value = [self.each.parse(v) for v in value]
            except ParamError as exc:
                raise ParamError(self.name, exc.problem) from None
        value = list(value)
        problem = self.check(value) if self.check is not None else None
        if problem:
            raise ParamError(self.name, problem)
        return value

    def _kind_name(self) -> str:
        return {
            bool: "true or false",
            int: "an integer",
            float: "a number",
            str: "a string",
            tuple: "a list of strings",
            list: "a non-empty list of values",
        }[self.kind] + (" or None" if self.nullable else "")

    def record(self) -> dict:
        """The parameter as a JSON-ready dict (for documentation and notebooks)."""
        return {
            "name": self.name,
            "type": self.kind.__name__,
            "default": self.default,
            "range": [self.low, self.high],
            "choices": list(self.choices) if self.choices is not None else None,
            "nullable": self.nullable,
            "doc": self.doc,
            **({"each": self.each.record()} if self.each is not None else {}),
        }


def parse_params(method: str, schema: tuple[Param, ...], params: dict) -> dict:
    """Check `params` against `schema` and fill in the defaults.

    Args:
        method: the method's name (for messages).
        schema: its parameters.
        params: the given keyword arguments.

    Returns:
        Every parameter of the schema, validated, in schema order.

    Raises:
        ParamError: an unknown name (the message lists the known ones) or a bad value.
    """
    known = {p.name: p for p in schema}
    for k in params:
        if k not in known:
            raise ParamError(k, f"unknown parameter of method {method!r} (known: {', '.join(known) or 'none'})")
    return {p.name: p.parse(params[p.name]) if p.name in params else p.default for p in schema}


def perfect_square(low: int, high: int, what: str) -> Callable[[int], str | None]:
    """A `Param.check` for sample counts n * n with low <= n * n <= high."""

    def check(spp):
        n = int(round(spp**0.5))
        if n * n != spp or not low <= spp <= high:
            return f"{what} needs a perfect square from {low} to {high} (1, 4, 9, 16, ...), got {spp}"
        return None

    check.__doc__ = f"""Whether `spp` suits {what}: None, or the problem (a perfect square from {low} to {high}).

    Args:
        spp: samples per pixel.
    """
    return check
