"""One SAS setting as one record: the method's parameter schema `SAS_PARAMS` and the parsed `SASSetting`.

`SASSetting` holds the values of every parameter of `SAS_PARAMS`, validated against it when it is made, with the
colour threshold resolved to the measure's default where none is given. What the stages need is derived from it
in one place: the enabled tests over `TESTS`, the cosine of the normal angle, the traced thresholds of the tests,
the static `SASConfig` it compiles to and the `RenderResult.method` record of a run. The frame, the sample cache,
the budget modes and the command line take the record; the registry takes the parameters as keywords and makes
the record from them.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from jaxss.sampling._params import Param, ParamError, parse_params
from jaxss.sampling.sas._config import (
    DEFAULT_FOOTPRINT,
    DEFAULT_NORMAL_ANGLE_DEG,
    LEVELS,
    TESTS,
    VARIANTS,
    SASConfig,
    enabled_mask,
)
from jaxss.sampling.sas._measures import COLOR_MEASURES

SAS_PARAMS = (
    Param("variant", str, "both", "which quadrant tests run (see VARIANTS)", choices=tuple(VARIANTS)),
    Param("tau", float, None, "colour threshold of the measure (None: the measure's default)", low=0.0, nullable=True),
    Param("measure", str, "max_channel", "colour measure of the colour test", choices=tuple(COLOR_MEASURES)),
    Param(
        "normal_angle_deg",
        float,
        DEFAULT_NORMAL_ANGLE_DEG,
        "normal test: angle between neighbours, degrees",
        low=0.0,
        high=180.0,
    ),
    Param(
        "tests",
        tuple,
        None,
        "tests that replace the variant's (names from TESTS; None: the variant's)",
        choices=TESTS,
        nullable=True,
    ),
    Param(
        "footprint",
        float,
        DEFAULT_FOOTPRINT,
        "footprint test: flag a texture step between neighbours of more than this many checker squares or texels",
        low=0.0,
    ),
    Param("jitter", bool, False, "jitter the extra rays inside their cells (1/4 pixel; 1/8 at level 2)"),
    Param("seed", int, 0, "jitter seed (the 16-spp jittered sampler's keys; at level 2 the 64-spp one's)"),
    Param(
        "levels",
        int,
        1,
        "adaptive levels: 1 = the paper; 2 = the four samples of a refined quadrant are tested against each other "
        "and each failing 1/4-pixel cell gets four more rays (the 8 x 8 grid)",
        choices=LEVELS,
    ),
)
_DEFAULT = {p.name: p.default for p in SAS_PARAMS}
# The parameters that are part of the compiled programs (`SASConfig` fields); the others are traced.
STATIC_FIELDS = ("measure", "jitter", "seed", "levels")


@dataclass(frozen=True)
class SASSetting:
    """One SAS setting: every parameter of `SAS_PARAMS`, validated on construction.

    ``SASSetting(variant="features", tau=0.1)`` names what differs from the defaults; `parse` takes a dict of
    parameters (a config's, the command line's). A value of the wrong type or out of range is a `ParamError`
    at construction, so every setting in hand is a valid one; ints given for a float become floats and a list
    of tests a tuple.

    Attributes:
        variant: which quadrant tests run (a name from `VARIANTS`).
        tau: the colour threshold; None given means the measure's default, which is filled in (a float).
        measure: the colour measure of the colour test (a name from `COLOR_MEASURES`).
        normal_angle_deg: the normal test's angle between neighbours, in degrees.
        tests: names from `TESTS` that replace the variant's tests, or None (the variant's).
        footprint: the footprint test's threshold, in checker squares or texels.
        jitter: jitter the extra rays inside their cells.
        seed: the jitter seed.
        levels: adaptive levels, 1 (the paper) or 2.
    """

    variant: str = _DEFAULT["variant"]
    tau: float | None = _DEFAULT["tau"]
    measure: str = _DEFAULT["measure"]
    normal_angle_deg: float = _DEFAULT["normal_angle_deg"]
    tests: tuple[str, ...] | None = _DEFAULT["tests"]
    footprint: float = _DEFAULT["footprint"]
    jitter: bool = _DEFAULT["jitter"]
    seed: int = _DEFAULT["seed"]
    levels: int = _DEFAULT["levels"]

    def __post_init__(self):
        p = parse_params("sas", SAS_PARAMS, {f.name: getattr(self, f.name) for f in dataclasses.fields(self)})
        if p["tau"] is None:
            p["tau"] = COLOR_MEASURES[p["measure"]].default_tau
        for k, v in p.items():
            object.__setattr__(self, k, v)

    @classmethod
    def parse(cls, params: dict) -> SASSetting:
        """The setting of a dict of SAS parameters (missing ones take their defaults).

        Args:
            params: {name: value} with names from `SAS_PARAMS`.

        Returns:
            The `SASSetting`.

        Raises:
            ParamError: an unknown parameter (the message lists the known ones) or a bad value.
        """
        return cls(**parse_params("sas", SAS_PARAMS, params))

    @property
    def enabled(self) -> np.ndarray:
        """The enabled tests as bool [len(TESTS)] over `TESTS` (the variant's, or `tests` where given)."""
        return enabled_mask(self.variant, self.tests)

    @property
    def normal_cos(self) -> float:
        """The cosine of the normal test's angle (the threshold the test compares)."""
        return float(np.cos(np.radians(self.normal_angle_deg)))

    @property
    def thresholds(self) -> tuple:
        """The traced inputs of the quadrant and sub-cell tests: (tau, normal_cos, enabled [len(TESTS)], footprint).

        Scalars are float32 device values and the mask a device array, so another setting's values reuse the
        compiled tests.
        """
        return (
            jnp.float32(self.tau),
            jnp.float32(self.normal_cos),
            jnp.asarray(self.enabled),
            jnp.float32(self.footprint),
        )

    def config(self, base: SASConfig | None = None) -> SASConfig:
        """The static `SASConfig` of this setting: its measure, jitter, seed and levels over `base`'s other fields.

        Args:
            base: static settings beyond the setting (refinement blocks, shading); None: the defaults. Its
                measure, jitter, seed and levels must be their defaults or this setting's.

        Returns:
            The `SASConfig` the setting's programs are compiled for.

        Raises:
            ParamError: `base` sets one of the setting's static fields to another value (the message names it).
        """
        own = {k: getattr(self, k) for k in STATIC_FIELDS}
        if base is None:
            return SASConfig(**own)
        default = SASConfig()
        for k, v in own.items():
            b = getattr(base, k)
            if b != getattr(default, k) and b != v:
                raise ParamError(k, f"{v!r} contradicts config.{k} = {b!r}: give it in the setting only")
        return dataclasses.replace(base, **own)

    def method_record(self) -> dict:
        """The `RenderResult.method` of a run of this setting: its parameters and the enabled tests by name.

        Returns:
            ``{"name": "sas", "variant", "tau", "measure", "normal_angle_deg", "tests", "jitter", "seed",
            "levels"}``, and ``footprint`` where the footprint test is enabled.
        """
        enabled = self.enabled
        return {
            "name": "sas",
            "variant": self.variant,
            "tau": float(self.tau),
            "measure": self.measure,
            "normal_angle_deg": self.normal_angle_deg,
            "tests": [t for t, e in zip(TESTS, enabled, strict=True) if e],
            "jitter": self.jitter,
            "seed": self.seed,
            "levels": self.levels,
            **({"footprint": float(self.footprint)} if enabled[TESTS.index("footprint")] else {}),
        }
