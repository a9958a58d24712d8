"""One frame over several devices: the image of one device, bit for bit, with the same ray counts.

The CPU offers several host devices when asked before JAX starts (``XLA_FLAGS``), so the two-device renders (and
`jaxss render --devices`) run in a child process; the parent checks what it prints and the files it writes. Small
work units make every pass several units per device; the one-device frames keep the default units (one per pass),
so the image is also the same whatever the units. The child compiles nearly all of its programs itself (on an empty
compile cache 46 s of its 57 s, as much after the paper smoke study's fence at the same size as without it).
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
import contextlib, io, json, sys
import jax
import numpy as np
from jaxss.cli import main
from jaxss.render import block_mesh, prepare
from jaxss.sampling import render_method
from jaxss.sampling.sas import SampleCache, SASConfig, SASSetting
from jaxss.scene import get_scene

assert len(jax.devices()) == 2, jax.devices()
def compare(a, b, status, flags):
    return {
        "linear": bool(np.array_equal(a.linear, b.linear)),
        "image": bool(np.array_equal(a.image, b.image)),
        "max_diff": float(np.abs(a.linear - b.linear).max()),
        "rays": [a.rays, b.rays],
        "status": [int(s) for s in status],
        "flags": flags,
    }


RUNS = {
    "grid": ("grid", {"spp": 4}),
    "jittered": ("jittered", {"spp": 4, "seed": 3}),
    "sas": ("sas", {"variant": "both", "tau": 0.05}),
    "sas 2 levels": ("sas", {"variant": "both", "tau": 0.05, "levels": 2}),
}
out = {}
for scene, size, whats in json.loads(sys.argv[1]):
    sc = get_scene(scene)
    one = prepare(sc, size, size)
    two = prepare(sc, size, size, mesh=block_mesh(), unit_blocks=4)
    shards = sorted({str(s.device) for s in two.dev.geom.tri_verts.addressable_shards})
    for what in whats:
        if what == "sample cache":
            ca, cb = SampleCache(one, SASConfig()), SampleCache(two, SASConfig())
            ra = ca.render(SASSetting("both", 0.05))
            rb = cb.render(SASSetting("both", 0.05))
            flags = bool(np.array_equal(ra.flags, rb.flags))
            out[f"{sc.name} {what}"] = {**compare(ra, rb, [ca.status, cb.status], flags), "replicated_on": shards}
            continue
        name, kw = RUNS[what]
        a, b = render_method(one, name, repeats=0, **kw), render_method(two, name, repeats=0, **kw)
        flags = None
        if name == "sas":
            flags = bool(all(np.array_equal(a.maps[k], b.maps[k]) for k in ("flags", "level_density")))
        out[f"{sc.name} {what}"] = {**compare(a, b, [a.status, b.status], flags), "replicated_on": shards}
        out[f"{sc.name} {what}"]["effects"] = one.effects.record()

# the command line: --devices 2 and --devices 1 write their files for the parent to compare; 3 is too many here
folder, cli = sys.argv[2], json.loads(sys.argv[3])
for n in (1, 2, 3):
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        units = ["--unit-blocks", "4"] if n > 1 else []
        rc = main([*cli, *units, "--devices", str(n), "--out", f"{folder}/devices{n}.png"])
    out[f"cli --devices {n}"] = {"rc": rc, "stderr": err.getvalue()}
print("RESULT " + json.dumps(out))
"""

ALL = ["grid", "jittered", "sas", "sas 2 levels", "sample cache"]
# the sas run of the fence, whose programs the renders above compiled already: on two devices in work units of 4
# blocks, on one in the default units
CLI = ["--no-compile-cache", "render", "fence", "--method", "sas", "--variant", "both", "--tau", "0.05"]
CLI += ["--width", "32", "--height", "32"]


@pytest.mark.slow(seconds=90)
def test_a_frame_on_two_devices_is_the_one_device_frame_bit_for_bit(tmp_path):
    # fence: every stage of the uniform samplers, SAS at one and two levels and its sample cache, several units
    # per device; whitted (shadows, mirror reflections through the BVH, a checker texture) through the
    # grid; then `jaxss render --devices`. Its SAS frame would double the compile time here;
    # `experiments/bench_devices.py` checks whitted's.
    # whitted cut to one bounce with its glass sphere made diffuse: shadows, BVH secondary rays and a texture at a
    # fraction of the depth-5 glass program's compile
    from jaxss.scene import builtin_path

    text = builtin_path("whitted").read_text()
    assert "\nmax_depth = 5\n" in text
    assert 'kind = "glass"' in text
    cut = text.replace("\nmax_depth = 5\n", "\nmax_depth = 1\n").replace('kind = "glass"', 'kind = "phong"')
    (tmp_path / "whitted1.toml").write_text(cut)
    scenes = [["fence", 32, ALL], [str(tmp_path / "whitted1.toml"), 32, ["grid"]]]
    # the suite's own XLA settings (tests/conftest.py) too
    flags = f"{os.environ.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count=2".strip()
    env = dict(os.environ, XLA_FLAGS=flags, JAX_PLATFORMS="cpu")
    env["JAXSS_CACHE"] = str(tmp_path / "cache")
    argv = [sys.executable, "-c", CHILD, json.dumps(scenes), str(tmp_path), json.dumps(CLI)]
    proc = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT "))
    got = json.loads(line[len("RESULT ") :])
    frames = {k: v for k, v in got.items() if not k.startswith("cli ")}
    assert sorted(frames) == sorted([f"fence {w}" for w in ALL] + ["whitted grid"])
    for what, r in frames.items():
        assert r["linear"] and r["image"] and r["max_diff"] == 0.0, what
        assert r["rays"][0] == r["rays"][1] and r["status"][0] == r["status"][1], what
        assert r["flags"] in (None, True), what
        assert len(r["replicated_on"]) == 2, what  # the scene data lies on both devices
    assert got["fence sas"]["rays"][0]["primary"] > 32 * 32  # the refinement traced rays
    # the second level, each device on its share of both levels, traced rays of its own
    assert got["fence sas 2 levels"]["rays"][0]["primary"] > got["fence sas"]["rays"][0]["primary"]
    # the effects each scene was chosen for were in the frames, and traced rays
    whitted = got["whitted grid"]
    assert whitted["effects"]["shadows"] == [True] and whitted["effects"]["depth"] == 1
    assert whitted["effects"]["reflection"] and whitted["effects"]["textures"] and not whitted["effects"]["refraction"]
    assert min(whitted["rays"][0][k] for k in ("shadow", "reflection")) > 0

    # `jaxss render --devices 2`: the one-device image bit for bit (PNG and float arrays), the same record
    for n in (1, 2):
        assert got[f"cli --devices {n}"]["rc"] == 0, got[f"cli --devices {n}"]["stderr"][-2000:]
    recs = [json.loads((tmp_path / f"devices{n}.json").read_text()) for n in (1, 2)]
    assert [r["devices"] for r in recs] == [{"n": 1, "unit_blocks": UNIT_BLOCKS}, {"n": 2, "unit_blocks": 4}]
    for key in ("rays", "rays_per_pixel", "status", "method", "dropped_branches"):
        assert recs[0][key] == recs[1][key], key
    assert [m.replace("devices1", "devices2") for m in recs[0]["maps"]] == recs[1]["maps"]
    assert recs[1]["rays"] == got["fence sas"]["rays"][0]  # the library's frame, ray for ray
    assert recs[1]["rays"]["primary"] > 32 * 32
    with np.load(tmp_path / "devices1.npz") as a, np.load(tmp_path / "devices2.npz") as b:
        assert np.array_equal(a["image"], b["image"]) and np.array_equal(a["density"], b["density"])
        assert a["density"].max() > 1.0
    from PIL import Image

    for suffix in ("", "_flags", "_density"):
        one, two = (np.asarray(Image.open(tmp_path / f"devices{n}{suffix}.png")) for n in (1, 2))
        assert one.shape[:2] in ((32, 32), (64, 64)) and np.array_equal(one, two), suffix
    # more devices than the process has: one line naming the option, exit status 2, nothing written
    three = got["cli --devices 3"]
    assert three["rc"] == 2
    err = three["stderr"].strip()
    assert len(err.splitlines()) == 1 and err.startswith("jaxss: error: --devices: 3 asked for, but JAX sees 2")
    assert "Traceback" not in err and not list(tmp_path.glob("devices3*")) and not list(tmp_path.glob(".*.tmp"))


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
