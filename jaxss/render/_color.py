"""Display encoding on the device: linear RGB -> display image (SPEC section 1), and 8-bit quantisation.

Shading is linear RGB; the display image is clip(linear, 0, 1) encoded with the sRGB transfer function, the one
formula of `jaxss.scene.linear_to_srgb` run with jax.numpy. colour-science is the reference in the tests.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxss.scene import linear_to_srgb


@jax.jit
def display(linear: Float[Array, "... 3"]) -> Float[Array, "... 3"]:
    """The display image of a linear-RGB image.

    One compiled program, wherever it is called: a frame that encodes inside its own program (the SAS blend) and
    one that encodes afterwards (the uniform samplers) give the same bits for the same linear values.

    Args:
        linear: linear RGB, any leading shape.

    Returns:
        clip(linear, 0, 1), sRGB-encoded, in [0, 1] (jax array of the input's dtype).
    """
    return linear_to_srgb(jnp.asarray(linear), jnp)


def to_uint8(display_image) -> np.ndarray:
    """Quantise a display image in [0, 1] to 8 bits (round half up).

    Args:
        display_image: [..., 3] values in [0, 1] (values outside are clipped).

    Returns:
        uint8 array of the same shape.
    """
    return np.clip(np.floor(np.asarray(display_image, np.float64) * 255.0 + 0.5), 0, 255).astype(np.uint8)
