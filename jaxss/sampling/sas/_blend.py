"""SAS stage 5, blend: a flagged quadrant is the mean of its four rays (or cells, at level 2), an unflagged one the
centre colour."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from jaxss.render import display
from jaxss.sampling.sas._config import QUADS_PER_BLOCK
from jaxss.sampling.sas._pass1 import Pass1


@jax.jit
def blend_quadrants(
    centre_linear: Float[Array, "H W 3"], quads: Int[Array, "K 16"], rgb: Float[Array, "K 16 3"]
) -> tuple[Float[Array, "H W 3"], Float[Array, "H W 3"]]:
    """The blend of SAS: refined quadrants take their colour, the others the pixel's centre colour.

    Args:
        centre_linear: [H, W, 3] the pass-1 colours (linear RGB).
        quads: [K, 16] quadrant ids pixel * 4 + q; -1 entries are skipped.
        rgb: [K, 16, 3] the colour of each quadrant in `quads` (the mean of its four rays, or at level 2 of its
            four cells).

    Returns:
        (linear [H, W, 3], display [H, W, 3]); a pixel is the mean of its four quadrants.
    """
    h, w = centre_linear.shape[:2]
    n = h * w * 4
    quad = jnp.repeat(centre_linear.reshape(h * w, 1, 3), 4, axis=1).reshape(n, 3)
    q = quads.reshape(-1)
    quad = quad.at[jnp.where(q >= 0, q, n)].set(rgb.reshape(-1, 3), mode="drop")
    lin = quad.reshape(h, w, 4, 3).mean(axis=2)
    return lin, display(lin)


def blend(p1: Pass1, blocks: list):
    """SAS stage 5: the image from pass 1 and the refined quadrants.

    Args:
        p1: the pass-1 record.
        blocks: `Refined.blocks`: [(quads [K, 16], mean colours [K, 16, 3]), ...].

    Returns:
        (linear [H, W, 3], display [H, W, 3]): a refined quadrant is the mean of its four rays, the others the
        centre colour, the pixel the mean of its quadrants (linear RGB).
    """
    if not blocks:
        quads = jnp.full((1, QUADS_PER_BLOCK), -1, jnp.int32)
        rgb = jnp.zeros((1, QUADS_PER_BLOCK, 3), p1.linear.dtype)
    else:
        quads = jnp.concatenate([q for q, _ in blocks])
        rgb = jnp.concatenate([c for _, c in blocks])
    return blend_quadrants(p1.linear, quads, rgb)
