"""The working precision of device arrays: float32, or float64 when JAX runs with x64 enabled.

Host code that packs scene, camera or sample arrays for the device asks `real_dtype()`, so the same
programs run in float64 under `JAX_ENABLE_X64=1` (the float32-against-float64 tests do this).
"""

from __future__ import annotations

import jax
import numpy as np


def real_dtype():
    """np.float64 when JAX's x64 mode is on, else np.float32."""
    return np.float64 if jax.config.jax_enable_x64 else np.float32
