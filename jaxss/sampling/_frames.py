"""The helper that makes a method's ``frames`` function: a warm one-frame function from a compiled frame source."""

from __future__ import annotations

from collections.abc import Callable

import jax


def warm_frames(frames) -> Callable[[], object]:
    """A method's ``frame()`` from a compiled frame source: one frame, waited for, compiled before it is returned.

    Args:
        frames: any object with a ``frame()`` method that renders one frame as the method's render function
            times it (binning included), such as `jaxss.render.sample_frames` of the offsets a sampler built on
            `jaxss.render.render_samples` passes it.

    Returns:
        ``frame()``, which renders one frame and blocks until it is done; it has run once (compile, warm-up).
    """

    def frame():
        return jax.block_until_ready(frames.frame())

    frame()
    return frame
