"""The suite checks jaxss's annotations at run time: jaxtyping's import hook with beartype over the whole package
(`--jaxtyping-packages` in pyproject.toml's pytest options), so a wrong shape, dtype or type fails the test that
makes it."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from conftest import geometry, soup
from jaxtyping import TypeCheckError


def test_a_wrong_shape_or_type_fails_where_the_annotation_is():
    from jaxss.sampling import Param
    from jaxss.trace import closest_hit

    g = geometry(*soup(8))
    o = jnp.zeros((4, 3), jnp.float32)
    d = jnp.ones((4, 3), jnp.float32)
    assert np.asarray(closest_hit(g, o, d).t).shape == (4,)  # as annotated: [N, 3] rays
    with pytest.raises(TypeCheckError, match="directions"):
        closest_hit(g, o, d[:, :2])  # [N, 2]: not rays
    with pytest.raises(TypeCheckError, match="origins"):
        closest_hit(g, o.astype(jnp.int32), d)  # not a float array
    with pytest.raises(TypeCheckError, match="doc"):
        Param("spp", int, 1, doc=3)  # a plain annotation (str) is checked too
