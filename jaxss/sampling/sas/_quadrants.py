"""SAS stage 2, the quadrant tests: each pixel quadrant against its three neighbours, every test at once.

One rule, `differ`, says by which tests two samples differ; level 1 applies it between a pixel quadrant's centre
sample and its three neighbours (`flag_quadrants`), level 2 between the four samples of a refined quadrant
(`subcell_flags`). The coverage tests ask the scene, not the samples: they read bits computed beforehand
(`jaxss.sampling.sas._coverage`), and their flags follow the compared tests' in `TESTS` order.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Int

from jaxss.render import FOOTPRINT_CONTRAST, TextureTables, display, texture_step
from jaxss.sampling.sas._config import DEFAULT_FOOTPRINT, TESTS
from jaxss.sampling.sas._coverage import COVERAGE_TESTS, coverage_bits
from jaxss.sampling.sas._measures import COLOR_MEASURES
from jaxss.sampling.sas._pass1 import Pass1

# quadrant q = 2 * (sy > 0) + (sx > 0), signs (sx, sy)
_QUAD_SIGNS = ((-1, -1), (1, -1), (-1, 1), (1, 1))
_FIELDS = ("obj", "display", "shadow_mask", "reflect_obj", "refract_obj", "textured", "normal", "st", "tex")


def _neighbours(a, sx, sy):
    """The three neighbours of quadrant (sx, sy) of every pixel and whether each lies inside the image.

    Returns a list of (value [H, W, ...], inside [H, W]) for (x+sx, y), (x, y+sy), (x+sx, y+sy).
    """
    h, w = a.shape[0], a.shape[1]
    out = []
    for dx, dy in ((sx, 0), (0, sy), (sx, sy)):
        shifted = jnp.roll(a, shift=(-dy, -dx), axis=(0, 1))
        ys = jnp.arange(h)[:, None] + dy
        xs = jnp.arange(w)[None, :] + dx
        inside = (ys >= 0) & (ys < h) & (xs >= 0) & (xs < w)
        out.append((shifted, inside))
    return out


def differ(a: dict, b: dict, tau, normal_cos, footprint, textures: TextureTables | None, measure: str) -> list:
    """By which tests two samples differ, in `TESTS` order (one bool array per test, broadcast shapes).

    The footprint test fails where both samples lie on one textured object, the step between their texture
    coordinates is more than `footprint` of the texture's units (checker squares, or texels: more than the
    texture can be sampled at) and the texture varies at that scale around either sample by more than
    `jaxss.render.FOOTPRINT_CONTRAST` (`jaxss.render.texture_step`).

    Args:
        a, b: the samples' records: ``obj``, ``display`` [..., 3], ``shadow_mask``, ``reflect_obj``,
            ``refract_obj``, ``textured``, ``normal`` [..., 3], ``st`` [..., 2], ``tex``.
        tau: the colour threshold of `measure`.
        normal_cos: the cosine of the normal-angle threshold.
        footprint: the footprint test's threshold, in texture units.
        textures: the scene's `jaxss.render.TextureTables` (None: the footprint test never fails).
        measure: the colour measure's name.

    Returns:
        [geometry, colour, shadow, reflection, refraction, texture, normal, footprint] bool arrays.
    """
    cos = jnp.sum(a["normal"] * b["normal"], axis=-1)
    both_hit = (a["obj"] >= 0) & (b["obj"] >= 0)
    if textures is None:  # a record without the scene's texture tables: no texture to alias
        aliased = jnp.zeros(jnp.broadcast_shapes(a["tex"].shape, b["tex"].shape), bool)
    else:
        same = (a["tex"] >= 0) & (a["tex"] == b["tex"]) & (a["obj"] == b["obj"])
        step, con_a = texture_step(textures, a["tex"], a["st"], b["st"])
        _, con_b = texture_step(textures, b["tex"], b["st"], a["st"])
        aliased = same & (step > footprint) & (jnp.maximum(con_a, con_b) > FOOTPRINT_CONTRAST)
    return [
        a["obj"] != b["obj"],
        COLOR_MEASURES[measure].fn(a["display"], b["display"]) > tau,
        a["shadow_mask"] != b["shadow_mask"],
        a["reflect_obj"] != b["reflect_obj"],
        a["refract_obj"] != b["refract_obj"],
        a["textured"] != b["textured"],
        both_hit & (cos < normal_cos),
        aliased,
    ]


_FOOTPRINT = TESTS.index("footprint")
N_COMPARED = len(TESTS) - len(COVERAGE_TESTS)  # the tests `differ` computes by comparing samples
if TESTS[N_COMPARED:] != COVERAGE_TESTS:  # the coverage tests come last: their flags are appended
    raise ImportError(f"TESTS must end with {COVERAGE_TESTS}, got {TESTS}")


def _footprint_if_enabled(enabled, textures: TextureTables | None, tests):
    """``tests(textures)`` where the footprint test is enabled, else ``tests(None)`` (the test never fails).

    The footprint test's texture lookups cost several times all the other tests together on a textured scene,
    so they run only for the settings that enable it. The switch is a traced branch (`jax.lax.cond`): one
    program still serves every variant, and the flags of the enabled tests are the same bits either way.
    """
    if textures is None:
        return tests(None)
    return jax.lax.cond(enabled[_FOOTPRINT], lambda: tests(textures), lambda: tests(None))


@partial(jax.jit, static_argnames=("measure",))
def flag_quadrants(
    p1: Pass1,
    tau,
    normal_cos,
    enabled: Bool[Array, " NT"],
    footprint=DEFAULT_FOOTPRINT,
    coverage: Int[Array, "H W 4"] | None = None,
    *,
    measure: str = "max_channel",
) -> tuple[Bool[Array, "H W 4"], Bool[Array, "NT H W 4"]]:
    """SAS stage 2: compare each pixel quadrant with its three neighbours by every enabled test.

    Quadrant q = 2 * (sy > 0) + (sx > 0) of a pixel faces the neighbours (x + sx, y), (x, y + sy) and
    (x + sx, y + sy); a neighbour outside the image counts as equal. Thresholds and the enabled tests are
    traced: changing them does not recompile.

    Args:
        p1: the pass-1 record.
        tau: the colour threshold of `measure` (traced scalar).
        normal_cos: the cosine of the normal-angle threshold (traced scalar).
        enabled: bool [len(TESTS)] over `TESTS` (traced).
        footprint: the footprint test's threshold (traced scalar; see `differ`).
        coverage: [H, W, 4] the quadrants' coverage bits (`quadrant_coverage`), which the coverage tests read;
            None: those tests have nothing to read and never fail.
        measure: the colour measure's name (static).

    Returns:
        (flags [H, W, 4]: any enabled test failed, per-test flags [len(TESTS), H, W, 4] in `TESTS` order, masked by
        `enabled`).
    """
    here = {k: getattr(p1, k) for k in _FIELDS}

    def quadrant_tests(textures):
        per_test = []
        for sx, sy in _QUAD_SIGNS:
            acc = None
            shifted = {k: _neighbours(v, sx, sy) for k, v in here.items()}
            for j in range(3):
                inside = shifted["obj"][j][1]
                there = {k: v[j][0] for k, v in shifted.items()}
                d = jnp.stack(differ(here, there, tau, normal_cos, footprint, textures, measure)) & inside
                acc = d if acc is None else acc | d
            per_test.append(acc)
        return jnp.stack(per_test, axis=-1)  # [8, H, W, 4]

    tests = _footprint_if_enabled(enabled, p1.textures, quadrant_tests) & enabled[:N_COMPARED, None, None, None]
    tests = _with_coverage(tests, coverage, enabled)
    return jnp.any(tests, axis=0), tests


def _with_coverage(tests, coverage, enabled):
    """The compared tests' flags [8, ...] and the coverage tests' [4, ...] (from `coverage` bits, or none)."""
    if coverage is None:
        cov = [jnp.zeros(tests.shape[1:], bool)] * len(COVERAGE_TESTS)
    else:
        cov = coverage_bits(coverage, enabled)
    return jnp.concatenate([tests, jnp.stack(cov)], axis=0)


def sample_record(linear, features) -> dict:
    """The test record of shaded samples: their display colours and `jaxss.render.Features` fields.

    Args:
        linear: [..., 3] linear colours.
        features: the samples' `Features` (leaves [...] or [..., 3]).

    Returns:
        A dict with the fields `differ` reads.
    """
    rec = {k: getattr(features, k) for k in _FIELDS if k != "display"}
    rec["display"] = display(linear)
    return rec


@partial(jax.jit, static_argnames=("measure",))
def subcell_flags(
    linear,
    features,
    textures: TextureTables | None,
    tau,
    normal_cos,
    enabled: Bool[Array, " NT"],
    footprint,
    coverage: Int[Array, "N 4"] | None = None,
    *,
    measure: str = "max_channel",
) -> tuple[Bool[Array, "N 4"], Bool[Array, "NT N 4"]]:
    """SAS level 2: the four samples of each refined quadrant against each other, by every enabled test.

    Sample k of a quadrant is its 1/4-pixel cell k (the 2 x 2 grid inside the quadrant, k = 2 j + i); within a
    2 x 2 grid each cell's three neighbours are the other three, so cell k fails when any of them differs from
    it by an enabled test (the level-1 rule, one level down).

    Args:
        linear: [N, 4, 3] the samples' linear colours.
        features: their `Features` (leaves [N, 4, ...]).
        textures: the scene's `jaxss.render.TextureTables` (for the footprint test; None: it never fails).
        tau: the colour threshold of `measure` (traced scalar).
        normal_cos: the cosine of the normal-angle threshold (traced scalar).
        enabled: bool [len(TESTS)] over `TESTS` (traced).
        footprint: the footprint test's threshold (traced scalar).
        coverage: [N, 4] the cells' coverage bits (`cell_coverage`); None: the coverage tests never fail.
        measure: the colour measure's name (static).

    Returns:
        (flags [N, 4], per-test flags [len(TESTS), N, 4] masked by `enabled`).
    """
    rec = sample_record(linear, features)

    def cell_tests(tables):
        acc = None
        for shift in (1, 2, 3):
            other = {k: jnp.roll(v, -shift, axis=1) for k, v in rec.items()}
            d = jnp.stack(differ(rec, other, tau, normal_cos, footprint, tables, measure))
            acc = d if acc is None else acc | d
        return acc

    tests = _footprint_if_enabled(enabled, textures, cell_tests) & enabled[:N_COMPARED, None, None]
    tests = _with_coverage(tests, coverage, enabled)
    return jnp.any(tests, axis=0), tests
