"""The ray tree's stream limit: a sample that lost a branch says so by name, and references lose none.

The scenes are the hard-case suite's glass scenes (`tests/test_hard_cases.py`). The depth-2 frame with two streams
and its `stream_limit` bit are checked there (`test_branches_beyond_the_stream_limit_are_counted_not_dropped_silently`),
in one test, so that its program is compiled once and not by both test workers at the same time.
"""

from __future__ import annotations

import pytest
from test_hard_cases import _glass_scene

from jaxss.render import ShadeConfig, exact_config, prepare
from jaxss.sampling import reference
from jaxss.scene import get_scene


def test_references_trace_the_whole_tree_of_a_deep_glass_scene(monkeypatch):
    # Depth 5: the default four streams drop branches from level 2 on (the hard-case test of the untruncated
    # tree shows it); a reference is rendered with 2**5 streams, which drop none.
    import jaxss.sampling._reference as refmod

    prep = prepare(_glass_scene(5), 16, 16)
    assert exact_config(prep.effects).max_streams == 32 and ShadeConfig().max_streams == 4
    seen = {}

    def record(prep, **kw):
        seen.update(kw)
        raise RuntimeError("recorded")

    monkeypatch.setattr(refmod, "render_jittered", record)
    with pytest.raises(RuntimeError, match="recorded"):
        reference(prep, spp=4, use_cache=False)
    assert seen["config"].max_streams == 32 and seen["samples_per_call"] == 1
    # without glass one stream holds every ray, and the settings stay the defaults
    flat = prepare(get_scene("fence"), 32, 32)
    assert exact_config(flat.effects) == ShadeConfig()
