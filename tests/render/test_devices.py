"""One frame over several devices: the image of one device, bit for bit, with the same ray counts.

The CPU offers several host devices when asked before JAX starts (``XLA_FLAGS``), so the two-device renders run
in a child process; the parent checks what it prints. Small work units make every pass several units per device.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from jaxss.render import UNIT_BLOCKS, pad_units, prepare, units
from jaxss.scene import get_scene

CHILD = r"""
import json, sys
import jax
import numpy as np
from jaxss.render import block_mesh, prepare
from jaxss.sampling import render_method
from jaxss.sampling.sas import SampleCache, SASConfig
from jaxss.scene import get_scene

assert len(jax.devices()) == 2, jax.devices()
def compare(a, b, status, flags):
    return {
        "linear": bool(np.array_equal(a.linear, b.linear)),
        "image": bool(np.array_equal(a.image, b.image)),
        "max_diff": float(np.abs(a.linear - b.linear).max()),
        "rays": [a.rays, b.rays],
        "status": status,
        "flags": flags,
    }


out = {}
for scene, size in json.loads(sys.argv[1]):
    sc = get_scene(scene)
    one = prepare(sc, size, size, unit_blocks=4)
    two = prepare(sc, size, size, mesh=block_mesh(), unit_blocks=4)
    shards = sorted({str(s.device) for s in two.dev.geom.tri_verts.addressable_shards})
    runs = [
        ("grid", "grid", {"spp": 4}),
        ("jittered", "jittered", {"spp": 4, "seed": 3}),
        ("sas", "sas", {"variant": "both", "tau": 0.05}),
        ("sas 2 levels", "sas", {"variant": "both", "tau": 0.05, "levels": 2}),
    ]
    for what, name, kw in runs:
        a, b = render_method(one, name, repeats=0, **kw), render_method(two, name, repeats=0, **kw)
        flags = None
        if name == "sas":
            same = [np.array_equal(a.maps[k], b.maps[k]) for k in ("flags", "level_density")]
            flags = bool(all(same))
        out[f"{sc.name} {what}"] = {**compare(a, b, [a.status, b.status], flags), "replicated_on": shards}
    ca, cb = SampleCache(one, SASConfig()), SampleCache(two, SASConfig())
    ra = ca.render("both", 0.05, "max_channel", 30.0, None)
    rb = cb.render("both", 0.05, "max_channel", 30.0, None)
    flags = bool(np.array_equal(ra.flags, rb.flags))
    out[f"{sc.name} sample cache"] = {**compare(ra, rb, [ca.status, cb.status], flags), "replicated_on": shards}
print("RESULT " + json.dumps(out))
"""


@pytest.mark.slow
def test_a_frame_on_two_devices_is_the_one_device_frame_bit_for_bit():
    # fence: every stage of the uniform samplers, SAS at one and two levels and its sample cache, several units
    # per device. Scenes with
    # secondary rays take minutes to compile twice here; `experiments/bench_devices.py` checks whitted's bits.
    scenes = [["fence", 40]]
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, json.dumps(scenes)], env=env, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT "))
    got = json.loads(line[len("RESULT ") :])
    assert len(got) == 5
    for what, r in got.items():
        assert r["linear"] and r["image"] and r["max_diff"] == 0.0, what
        assert r["rays"][0] == r["rays"][1] and r["status"][0] == r["status"][1], what
        assert r["flags"] in (None, True), what
        assert len(r["replicated_on"]) == 2, what  # the scene data lies on both devices
    assert got["fence sas"]["rays"][0]["primary"] > 40 * 40  # the refinement traced rays
    # the second level, each device on its share of both levels, traced rays of its own
    assert got["fence sas 2 levels"]["rays"][0]["primary"] > got["fence sas"]["rays"][0]["primary"]


def test_work_units_cover_every_block_once_in_equal_shares():
    prep = prepare(get_scene("fence"), 40, 40, unit_blocks=4)
    n = 25  # 5 x 5 tiles of 8 x 8 pixels, one sample
    assert pad_units(n, 4, None) == 28 and pad_units(n, 25, None) == 25
    blocks = (np.arange(28),)
    work = units(blocks, 4, None, n_real=n)
    assert [w[0] for w in work] == [0] * 7 and all(w[1] is not None for w in work)
    assert np.array_equal(np.concatenate([w[1][0] for w in work]), np.arange(28))
    assert prep.unit_blocks == 4 and prepare(get_scene("fence"), 40, 40).unit_blocks == UNIT_BLOCKS
    with pytest.raises(ValueError, match="unit_blocks"):
        prepare(get_scene("fence"), 40, 40, unit_blocks=0)
    with pytest.raises(ValueError, match="whole number"):
        units((np.arange(10),), 4, None)
