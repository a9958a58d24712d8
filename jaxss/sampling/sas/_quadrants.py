"""SAS stage 2, the quadrant tests: each pixel quadrant against its three neighbours, every test at once."""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool

from jaxss.sampling.sas._measures import COLOR_MEASURES
from jaxss.sampling.sas._pass1 import Pass1

# quadrant q = 2 * (sy > 0) + (sx > 0), signs (sx, sy)
_QUAD_SIGNS = ((-1, -1), (1, -1), (-1, 1), (1, 1))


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


@partial(jax.jit, static_argnames=("measure",))
def flag_quadrants(
    p1: Pass1, tau, normal_cos, enabled: Bool[Array, " 7"], *, measure: str = "max_channel"
) -> tuple[Bool[Array, "H W 4"], Bool[Array, "7 H W 4"]]:
    """SAS stage 2: compare each pixel quadrant with its three neighbours by every enabled test.

    Quadrant q = 2 * (sy > 0) + (sx > 0) of a pixel faces the neighbours (x + sx, y), (x, y + sy) and
    (x + sx, y + sy); a neighbour outside the image counts as equal. Thresholds and the enabled tests are
    traced: changing them does not recompile.

    Args:
        p1: the pass-1 record.
        tau: the colour threshold of `measure` (traced scalar).
        normal_cos: the cosine of the normal-angle threshold (traced scalar).
        enabled: bool [7] over `TESTS` (traced).
        measure: the colour measure's name (static).

    Returns:
        (flags [H, W, 4]: any enabled test failed, per-test flags [7, H, W, 4] in `TESTS` order, masked by
        `enabled`).
    """
    fn = COLOR_MEASURES[measure].fn
    per_test = []
    for sx, sy in _QUAD_SIGNS:
        geo = col = shd = rfl = rfr = tex = nrm = False
        for (obj_n, inside), (c_n, _), (s_n, _), (rl_n, _), (rr_n, _), (t_n, _), (n_n, _) in zip(
            _neighbours(p1.obj, sx, sy),
            _neighbours(p1.display, sx, sy),
            _neighbours(p1.shadow_mask, sx, sy),
            _neighbours(p1.reflect_obj, sx, sy),
            _neighbours(p1.refract_obj, sx, sy),
            _neighbours(p1.textured, sx, sy),
            _neighbours(p1.normal, sx, sy),
            strict=True,
        ):
            geo = geo | (inside & (obj_n != p1.obj))
            col = col | (inside & (fn(p1.display, c_n) > tau))
            shd = shd | (inside & (s_n != p1.shadow_mask))
            rfl = rfl | (inside & (rl_n != p1.reflect_obj))
            rfr = rfr | (inside & (rr_n != p1.refract_obj))
            tex = tex | (inside & (t_n != p1.textured))
            cos = jnp.sum(n_n * p1.normal, axis=-1)
            both_hit = (p1.obj >= 0) & (obj_n >= 0)
            nrm = nrm | (inside & both_hit & (cos < normal_cos))
        per_test.append(jnp.stack([geo, col, shd, rfl, rfr, tex, nrm]))
    tests = jnp.stack(per_test, axis=-1)  # [7, H, W, 4]
    tests = tests & enabled[:, None, None, None]
    return jnp.any(tests, axis=0), tests
