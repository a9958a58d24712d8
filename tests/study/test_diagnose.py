"""Two-level SAS's error by class (`jaxss.study.error_classes`): the level-2 records against a float64 oracle, the
classes against the oracle's ObjectIDs, and the split's bookkeeping, on an unlit scene with a sub-pixel wire."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest
from oracle import closest_hit_f64
from wire import H, W, wire_scene

from jaxss.render import display, prepare
from jaxss.sampling.sas import SampleCache, SASConfig, SASSetting
from jaxss.study import ERROR_CLASSES, ERROR_CLASSES_LEVEL2, error_classes, quadrant_classes
from jaxss.trace import ray_directions


@pytest.fixture(scope="module")
def wired():
    scene = wire_scene()
    prep = prepare(scene, W, H)
    cache = SampleCache(prep, SASConfig(levels=2))
    v0, v1, v2, tri_obj = [], [], [], []
    for i, o in enumerate(scene.objects):
        t = np.asarray(o.vertices, np.float64)[np.asarray(o.faces)]
        v0.append(t[:, 0]), v1.append(t[:, 1]), v2.append(t[:, 2]), tri_obj.append(np.full(len(t), i))
    v0, v1, v2, tri_obj = (np.concatenate(a) for a in (v0, v1, v2, tri_obj))

    def oracle_obj(ox, oy):
        """ObjectIDs (float64 brute force) and whether the hit is clear of an edge, at offsets ox, oy [...]."""
        ys, xs = np.mgrid[0:H, 0:W]
        shape = (H, W) + np.shape(ox)
        xy = np.stack([np.broadcast_to(xs.reshape((H, W) + (1,) * np.ndim(ox)) + ox, shape),
                       np.broadcast_to(ys.reshape((H, W) + (1,) * np.ndim(oy)) + oy, shape)], -1)  # fmt: skip
        d = np.asarray(ray_directions(prep.frame, jnp.asarray(xy.reshape(-1, 2), jnp.float32)), np.float64)
        o = np.broadcast_to(np.asarray(prep.frame.origin, np.float64), d.shape)
        _, tri, _, _, margin = closest_hit_f64(v0, v1, v2, o, d)
        obj = np.where(tri >= 0, tri_obj[np.maximum(tri, 0)], -1).reshape(shape)
        return obj, ((tri < 0) | (margin > 1e-4)).reshape(shape)

    return prep, cache, cache.level2_records(), oracle_obj


def test_level2_records_are_the_level2_rays(wired):
    prep, cache, rec, oracle_obj = wired
    q, k, m = np.meshgrid(np.arange(4), np.arange(4), np.arange(4), indexing="ij")
    ci = 2 * (2 * (q % 2) + k % 2) + m % 2
    cj = 2 * (2 * (q // 2) + k // 2) + m // 2
    obj, clear = oracle_obj((ci + 0.5) / 8, (cj + 0.5) / 8)
    assert clear.mean() > 0.99 and (obj == 2).any()  # the wire is seen
    np.testing.assert_array_equal(rec["obj"][clear], obj[clear])
    view = cache.quadrants(SASSetting(levels=2))
    np.testing.assert_allclose(rec["linear"].mean(axis=-2), view["level2"], atol=1e-6)


def test_classes_follow_the_oracle_and_split_the_whole_error(wired):
    prep, cache, rec, oracle_obj = wired
    setting = SASSetting(levels=2)
    view = cache.quadrants(setting)
    # the blend's quadrant colours are the real image, bit for bit
    assert np.array_equal(np.asarray(display(jnp.asarray(view["sas"]).mean(axis=2))), cache.render(setting).image)
    plain, split = error_classes(cache, setting), error_classes(cache, setting, rec)
    assert list(plain["classes"]) == list(ERROR_CLASSES) and list(split["classes"]) == list(ERROR_CLASSES_LEVEL2)
    flags, sub = view["flags"], view["subflags"]
    unflagged, unrefined = int((~flags).sum()), int((flags[..., None] & ~sub).sum())
    for s in (plain, split):
        assert s["one_minus_ssim"] > 0
        assert sum(c["error_share"] for c in s["classes"].values()) == pytest.approx(1.0, abs=1e-6)
        refined = [c["parts"] for n, c in s["classes"].items() if n.startswith("refined")]
        assert sum(c["parts"] for c in s["classes"].values()) - sum(refined) == unflagged
        assert sum(refined) == unrefined
    # geometry seen by a level-1 ray but not by the centre, against the oracle (quadrants clear of edges)
    qs, ks = np.meshgrid(np.arange(4), np.arange(4), indexing="ij")
    o1, c1 = oracle_obj((2 * (qs % 2) + ks % 2 + 0.5) / 4, (2 * (qs // 2) + ks // 2 + 0.5) / 4)
    oc, cc = oracle_obj(np.array(0.5), np.array(0.5))
    assert not (oc == 2).any() and (o1 == 2).any()  # no centre sees the wire, level-1 rays do
    ok = c1.all(-1) & cc[..., None]
    want = ~flags & (o1 != oc[..., None, None]).any(-1)
    got = quadrant_classes(view, cache.p1.obj, cache.p1.shadow_mask) == ERROR_CLASSES.index("geometry")
    np.testing.assert_array_equal(got[ok], want[ok])
    assert split["classes"]["geometry"]["parts"] == got.sum() > 0  # the wire is sample-blind geometry
    # the image's area: unflagged quadrants, and the sub-cells level 2 left (refined sub-cells hold no error)
    unflagged_area = sum(c["area"] for n, c in split["classes"].items() if not n.startswith("refined"))
    assert unflagged_area == pytest.approx((~flags).mean())
    assert sum(c["area"] for n, c in split["classes"].items() if n.startswith("refined")) == pytest.approx(
        unrefined / sub.size
    )
    # unlit: no shadow bits, so no shadow class has a part; flat colours: where every ray agrees with the centre (or
    # a sub-cell with its level-1 ray), the colour is the grid's, so the classes of agreement hold no error
    for name in ("shadow", "shadow, level 2 only", "refined: shadow"):
        assert split["classes"][name]["parts"] == 0, name
    for name in ("agree", "refined: agree"):
        assert split["classes"][name]["parts"] > 0 and split["classes"][name]["error_share"] < 1e-6, name
    assert split["classes"]["refined: geometry"]["error_share"] > 0
    assert split["classes"]["geometry"]["fixed"]["one_minus_ssim"] < split["one_minus_ssim"]
