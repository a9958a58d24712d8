"""Motion studies: camera paths, the reprojection through the centre hits against an analytic one, flag churn, the
grid-equivalent spp of a temporal error, and a whole study in smoke mode (resumed without rendering)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import jaxss.study._motion as motion_module
from jaxss.render import prepare
from jaxss.scene import Camera, get_scene
from jaxss.study import (
    VISIBILITY_EPS,
    CameraPath,
    MotionConfigError,
    Surface,
    centre_surface,
    flag_churn,
    image_motion,
    motion_config,
    motion_sweep,
    parse_motion,
    reprojection,
    temporal_equivalent_spp,
    visible_from,
    write_report,
)
from jaxss.study._config import expand
from jaxss.study._motion import motion_hash
from jaxss.study._rows import ReportError
from jaxss.trace import closest_hit_bruteforce

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "experiments" / "configs" / "beyond_motion.toml"
F = {"frames": 4, "smoke_frames": 2}


def test_a_path_runs_from_the_scene_camera_to_its_end_linearly():
    cam = Camera((0.0, 1.0, 5.0), (0.0, 1.0, 0.0), fov_deg=40.0)
    cams = CameraPath(position=(1.0, 1.0, 5.0), look_at=(1.0, 2.0, 0.0)).cameras(cam, 5)
    assert cams[0] == cam and cams[-1].position == (1.0, 1.0, 5.0) and cams[-1].look_at == (1.0, 2.0, 0.0)
    assert cams[2].position == pytest.approx((0.5, 1.0, 5.0)) and cams[2].look_at == pytest.approx((0.5, 1.5, 0.0))
    assert all(c.fov_deg == 40.0 and c.up == cam.up for c in cams)
    start = CameraPath((1, 1, 5), (1, 1, 0), from_position=(-1.0, 1.0, 5.0), from_look_at=(-1.0, 1.0, 0.0))
    assert start.cameras(cam, 3)[0].position == (-1.0, 1.0, 5.0)


@pytest.mark.parametrize(
    "table, key",
    [
        ({"frames": 4, "smoke_frames": 2, "paths": {}, "speed": 1}, "motion.speed: unknown key"),
        ({"frames": 1, "smoke_frames": 2, "paths": {}}, "motion.frames: expected an integer >= 2"),
        ({"frames": 4, "paths": {}}, "motion.smoke_frames: missing"),
        ({"frames": 4, "smoke_frames": 2, "paths": {}}, "motion.paths.fence: missing"),
        ({**F, "paths": {"fence": {"position": [0, 1]}}}, "motion.paths.fence.position: expected"),
        ({**F, "paths": {"fence": {"position": [0, 0, 1]}}}, "motion.paths.fence.look_at: missing"),
        (
            {
                "frames": 4,
                "smoke_frames": 2,
                "paths": {"fence": {"position": [0, 0, 1], "look_at": [0, 0, 0], "fov": 1}},
            },
            "motion.paths.fence.fov: unknown key",
        ),  # fmt: skip
    ],
)
def test_a_bad_motion_table_names_the_file_and_the_key(table, key):
    with pytest.raises(MotionConfigError, match=f"study.toml: {key}"):
        parse_motion(table, "study.toml", ["fence"])


def _plane_surface(cam: Camera, w: int, h: int, planes) -> Surface:
    """Pixel-centre rays of `cam` against axis planes z = z0 limited to x-ranges (object i: planes[i]), nearest
    first: an analytic `centre_surface`."""
    right, up, fwd = cam.basis()
    tan = np.tan(np.radians(cam.fov_deg) / 2)
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    d = fwd + (2 * xs / w - 1)[..., None] * right * tan * w / h + (1 - 2 * ys / h)[..., None] * up * tan
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    o = np.asarray(cam.position)
    obj, best = np.full((h, w), -1, np.int32), np.full((h, w), np.inf)
    for i, (z0, x_lo, x_hi) in enumerate(planes):
        t = (z0 - o[2]) / d[..., 2]
        x = o[0] + t * d[..., 0]
        hit = (t > 0) & (x >= x_lo) & (x <= x_hi) & (t < best)
        obj[hit], best[hit] = i, t[hit]
    point = np.where((obj >= 0)[..., None], o + best[..., None] * d, np.nan)
    return Surface(obj, point, d, cam)


def test_the_reprojection_of_a_sideways_camera_is_the_exact_shift_and_leaves_out_what_was_hidden():
    w = h = 48
    a = Camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), fov_deg=40.0)
    step = 0.05
    b = Camera((step, 0.0, 5.0), (step, 0.0, 0.0), fov_deg=40.0)
    wall = (0.0, -100.0, 100.0)  # a wall at z = 0 filling the view
    plank = (2.0, -0.3, 0.3)  # a plank in front of it, at z = 2
    prev, cur = _plane_surface(a, w, h, [wall, plank]), _plane_surface(b, w, h, [wall, plank])
    # seen from the previous camera at z = 5, a wall point x is behind the plank where 0.6 x lies in [-0.3, 0.3]
    hidden = (cur.obj == 0) & (np.abs(0.6 * cur.point[..., 0]) <= 0.3)
    motion, valid = reprojection(prev, cur, ~hidden)
    tan = np.tan(np.radians(20.0))
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    for obj, depth in ((0, 5.0), (1, 3.0)):  # the camera moves right: each surface was further right before
        shift = step * w / (2 * depth * tan)
        sel = cur.obj == obj
        np.testing.assert_allclose(motion[..., 0][sel], xs[sel] + shift, atol=1e-9)
        np.testing.assert_allclose(motion[..., 1][sel], ys[sel], atol=1e-9)
    u, v = motion[..., 0] - 0.5, motion[..., 1] - 0.5
    inside = (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
    assert hidden.sum() > 10 and (~inside).sum() > 10  # both kinds of disocclusion occur
    assert np.array_equal(valid, inside & ~hidden)
    # the plank's edges stay: a pixel beside it keeps the plank's flicker in the compensated error
    assert valid[(cur.obj == 0) & ~hidden & inside].size > 0
    assert image_motion(motion, valid & (cur.obj == 0)) == pytest.approx(step * w / (2 * 5.0 * tan), rel=1e-6)


def test_flag_churn_is_zero_for_flags_carried_by_the_motion_and_counts_every_change():
    rng = np.random.default_rng(0)
    f0 = rng.random((10, 12, 4)) < 0.3
    f1 = np.roll(f0, 2, axis=1)  # content moved 2 px right: pixel x was at x - 2
    flags = np.stack([f0, f1])
    ys, xs = np.mgrid[0:10, 0:12] + 0.5
    motion = np.zeros((2, 10, 12, 2))
    motion[1] = np.stack([xs - 2, ys], -1)
    valid = np.zeros((2, 10, 12), bool)
    valid[1, :, 2:] = True
    assert flag_churn(flags, motion, valid) == 0.0
    assert flag_churn(flags) == pytest.approx(np.mean(f1 != f0))
    assert flag_churn(np.stack([f0, f0, ~f0])) == pytest.approx(0.5)


def test_the_equivalent_spp_of_a_temporal_error_reads_the_grid_curve_in_log_spp():
    grid = [(16, 0.01), (1, 0.08), (4, 0.04)]
    assert temporal_equivalent_spp(0.04, grid) == (4.0, "4.0")
    spp, _ = temporal_equivalent_spp(0.02, grid)
    assert spp == pytest.approx(np.exp(np.log(4) + (2 / 3) * np.log(4)))  # 2/3 of the way in error, in log spp
    assert temporal_equivalent_spp(0.001, grid) == (None, "> 16")
    assert temporal_equivalent_spp(0.5, grid) == (None, "< 1")


@pytest.mark.slow
def test_a_motion_study_in_smoke_mode_scores_every_setting_and_resumes_without_rendering(tmp_path, monkeypatch):
    out = tmp_path / "motion"
    motion_sweep(CONFIG, out, smoke=True, progress=False)
    rows = [json.loads(x) for x in (out / "results.jsonl").read_text().splitlines()]
    info = json.loads((out / "scenes.json").read_text())["fence"]
    cfg, motion = motion_config(CONFIG)
    runs = expand(cfg, smoke=True)
    assert [r["hash"] for r in rows] == [motion_hash(r, 4, motion.paths["fence"]) for r in runs]
    assert info["frames"] == 4 and info["floor_te"] > 0 and 0.5 < info["valid_share"] <= 1
    # the path's 0.35 px per frame over 47 steps at 256 px: here 3 steps at 32 px
    assert 0.3 < info["image_motion_px"] < 1.2
    for r in rows:
        assert np.isfinite([r["te"], r["te_mc"], r["ssim_error_mean"], *r["frame_seconds_all"]]).all()
        assert len(r["frame_seconds_all"]) == 4 and r["binning_seconds_median"] > 0 and r["status"] == []
        assert r["te_mc_pixels"] + r["te_mc_left_out"] == 3 * 32 * 32
    grid = {r["run"]["spp"]: r for r in rows if r["run"]["method"] == "grid"}
    assert grid[64]["te_ratio_grid64"] == 1.0 and grid[64]["rays_per_pixel"] == 64
    sas = [r for r in rows if r["run"]["method"] == "sas"]
    assert sas and all(0 <= r["flag_churn"] <= 1 and 1 <= r["rays_per_pixel"] <= 64 for r in sas)
    with np.load(out / "profiles" / "fence.npz") as z:
        assert z["reference"].shape == (4, 32, 3) and set(z.files) == {"reference"} | {r["hash"] for r in rows}
    report = (out / "report" / "report.md").read_text()
    assert "grid 16 spp" in report and (out / "report" / "fence_32x32_profile.png").exists()
    # the visibility rays (BVH any-hit) against brute-force closest hits from the previous camera, frame 1
    scene = get_scene("fence")
    cams = motion.paths["fence"].cameras(scene.camera, 4)
    prep = prepare(replace(scene, camera=cams[1]), 32, 32)
    surf = centre_surface(prep)
    vis = visible_from(prep, cams[0], surf)
    o = np.asarray(cams[0].position)
    hit = (surf.obj >= 0).ravel()
    d = np.where(hit[:, None], np.nan_to_num(surf.point.reshape(-1, 3)) - o, surf.direction.reshape(-1, 3))
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    t = np.asarray(closest_hit_bruteforce(prep.dev.geom, f32(np.broadcast_to(o, d.shape)), f32(d)).t)
    seen = np.where(hit, t >= 1 - VISIBILITY_EPS, np.isinf(t))
    tie = hit & (np.abs(t - (1 - VISIBILITY_EPS)) < 1e-5)
    assert hit.sum() > 300 and (~vis).sum() > 0  # the fence's posts hide some of what frame 1 sees
    assert (vis.ravel() == seen)[~tie].all() and tie.sum() <= 2
    with pytest.raises(ReportError, match="a motion study's rows"):
        write_report(out)  # the sweep's own report, not the equal-quality one
    before = (out / "results.jsonl").read_bytes()

    def no_render(*a, **k):
        raise AssertionError("a current row was rendered again")

    monkeypatch.setattr(motion_module, "render_method", no_render)
    motion_sweep(CONFIG, out, smoke=True, progress=False)  # every row current: nothing rendered, rows kept
    assert (out / "results.jsonl").read_bytes() == before


def test_the_committed_motion_rows_are_current():
    """The committed beyond_motion rows are of this code, this config and these scenes (no stale row)."""
    res = ROOT / "experiments" / "results" / "beyond_motion" / "results.jsonl"
    rows = [json.loads(x) for x in res.read_text().splitlines()]
    cfg, motion = motion_config(CONFIG)
    want = [motion_hash(r, motion.frames, motion.paths[r["scene"]]) for r in expand(cfg)]
    assert [r["hash"] for r in rows] == want, "stale beyond_motion rows: rerun `jaxss sweep` on its config"
