"""Footprint beams (`light_beams`, `sun_beams`) against a float64 separating-axis oracle that knows nothing of the
light cells: a triangle that meets a beam (the pyramid from a point light to a footprint, or the prism along a
directional light) is always found, through the grown cell lists, for lit lanes (any triangle) and shadowed
ones (light-silhouette triangles only); beams too wide for their cell are flagged untested."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from jaxss.scene import Camera
from jaxss.trace import (
    BLOCKER,
    LIGHT_SILHOUETTE,
    UNTESTED,
    beam_bits,
    beam_footprints,
    build_beam_tiles,
    camera_frame,
    edge_neighbours,
)


def _separated(a, b, axes):
    """[...] whether point sets a [..., Pa, 3] and b [..., Pb, 3] are separated along one of axes [..., K, 3]."""
    pa = np.einsum("...pk,...ak->...ap", a, axes)  # [..., K, Pa]
    pb = np.einsum("...pk,...ak->...ap", b, axes)
    return np.any((pa.max(-1) < pb.min(-1)) | (pb.max(-1) < pa.min(-1)), axis=-1)


def _overlap(volume, vol_edges, vol_faces, tri):
    """Exact overlap [N, T] of convex volumes (vertices [N, V, 3], edge directions [N, E, 3], face normals
    [N, F, 3]) and triangles [T, 3, 3], by the separating-axis theorem in float64 (on the pairs whose boxes meet)."""
    n, t = volume.shape[0], tri.shape[0]
    box = (volume.min(1)[:, None] <= tri.max(1)[None]) & (tri.min(1)[None] <= volume.max(1)[:, None])
    li, ti = np.nonzero(box.all(-1))
    te = tri[ti][:, [1, 2, 0]] - tri[ti]  # [K, 3, 3]
    tn = np.cross(te[:, 0], te[:, 1])[:, None]  # [K, 1, 3]
    cross = np.cross(vol_edges[li][:, :, None, :], te[:, None, :, :]).reshape(len(li), -1, 3)
    axes = np.concatenate([vol_faces[li], tn, cross], axis=1)
    out = np.zeros((n, t), bool)
    out[li, ti] = ~_separated(volume[li], tri[ti], axes)
    return out


def _footprints(rng, n, centre_of, size):
    """n random parallelogram footprints [n, 4, 3] (corners in order around), centred at centre_of(n)."""
    p = centre_of(n)
    a, b = rng.normal(size=(2, n, 3)) * size[:, None]
    return np.stack([p - a - b, p + a - b, p + a + b, p - a + b], axis=1)


def _triangles(rng, near, t, size):
    """t random triangles [t, 3, 3] of about `size`, around the first t points of `near` [M, 3]."""
    c = near[:t] + rng.normal(size=(t, 3)) * size
    return c[:, None, :] + rng.normal(size=(t, 3, 3)) * size


def _edges_of(tri):
    """The triangles' edges as degenerate triangles (p, q, q) [3T, 3, 3]: `_overlap` then tests segments."""
    p, q = tri, tri[:, [1, 2, 0]]
    return np.stack([p, q, q], axis=2).reshape(-1, 3, 3)


def _check(bits, exact, lit, untested_ok):
    question = np.where(lit, BLOCKER, LIGHT_SILHOUETTE)
    flagged = (bits & question) > 0
    missed = exact & ~flagged
    assert not missed.any(), f"{int(missed.sum())} beams that meet a triangle were not flagged"
    tested = (bits & UNTESTED) == 0
    assert tested.mean() > untested_ok  # most beams fit their grown cell and were tested
    return flagged, tested


def test_point_light_beams_find_every_triangle_that_meets_them():
    rng = np.random.default_rng(0)
    light = np.array([0.3, -0.2, 0.5])
    n = 600
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    dist = rng.uniform(1.5, 3.0, n)
    size = np.exp(rng.uniform(np.log(0.002), np.log(0.03), n))
    foot = _footprints(rng, n, lambda k: light + dist[:k, None] * dirs[:k], size)
    # triangles between the light and the footprints, near the beams (hits and near misses)
    frac = rng.uniform(0.3, 1.0, (n, 1))
    mid = light + frac * (foot.mean(1) - light) + rng.normal(size=(n, 3)) * frac * size[:, None]
    tri = _triangles(rng, mid, 300, 0.005)
    bt = build_beam_tiles(
        jnp.asarray(tri, jnp.float32), jnp.full((300, 3), -1, jnp.int32), jnp.arange(300), light=light
    )
    lit = rng.random(n) < 0.5
    bits, counters = beam_bits(
        bt, jnp.asarray(foot, jnp.float32), jnp.full(n, -1, jnp.int32), jnp.asarray(lit), jnp.ones(n, bool)
    )
    bits = np.asarray(bits)
    # the pyramid from the light to the footprint, less its ends (the test's relative epsilons): a frustum
    lo, hi = 0.01, 0.99
    vol = np.concatenate([light + lo * (foot - light), light + hi * (foot - light)], axis=1)
    lateral = foot - light
    base = foot[:, [1, 2, 3, 0]] - foot
    faces = np.concatenate([np.cross(lateral, lateral[:, [1, 2, 3, 0]]), np.cross(base[:, :1], base[:, 1:2])], axis=1)
    # a lit beam asks for any triangle, a shadowed one for an edge (all are boundary edges here)
    edges = np.concatenate([lateral, base], 1)
    exact = np.where(lit, _overlap(vol, edges, faces, tri).any(1), _overlap(vol, edges, faces, _edges_of(tri)).any(1))
    assert exact.sum() > 50 and (~exact).sum() > 50, exact.sum()  # both kinds of beams occur
    flagged, tested = _check(bits, exact, lit, 0.9)
    assert int(counters["overflow"]) == int((~tested).sum())
    # the test is conservative, not exact (a triangle's corner near a beam may pass): most flags are real
    precision = (flagged & exact & tested).sum() / max((flagged & tested).sum(), 1)
    assert precision > 0.5, precision


def test_sun_beams_find_every_triangle_above_them():
    rng = np.random.default_rng(1)
    to_light = np.array([0.3, 1.0, 0.2]) / np.linalg.norm([0.3, 1.0, 0.2])
    n = 600
    size = np.exp(rng.uniform(np.log(0.002), np.log(0.03), n))
    foot = _footprints(rng, n, lambda k: np.c_[rng.uniform(-1, 1, k), np.zeros(k), rng.uniform(-1, 1, k)], size)
    up = rng.uniform(0.05, 0.8, (n, 1))
    tri = _triangles(rng, foot.mean(1) + up * to_light, 300, 0.005)
    bt = build_beam_tiles(
        jnp.asarray(tri, jnp.float32), jnp.full((300, 3), -1, jnp.int32), jnp.arange(300), to_light=to_light
    )
    lit = rng.random(n) < 0.5
    bits, _ = beam_bits(
        bt, jnp.asarray(foot, jnp.float32), jnp.full(n, -1, jnp.int32), jnp.asarray(lit), jnp.ones(n, bool)
    )
    lo, hi = 1e-3, 2.0
    vol = np.concatenate([foot + lo * to_light, foot + hi * to_light], axis=1)
    base = foot[:, [1, 2, 3, 0]] - foot
    edges = np.concatenate([np.broadcast_to(to_light, (n, 1, 3)), base], axis=1)
    faces = np.concatenate([np.cross(base, to_light), np.cross(base[:, :1], base[:, 1:2])], axis=1)
    exact = np.where(lit, _overlap(vol, edges, faces, tri).any(1), _overlap(vol, edges, faces, _edges_of(tri)).any(1))
    assert exact.sum() > 50 and (~exact).sum() > 50, exact.sum()
    flagged, tested = _check(np.asarray(bits), exact, lit, 0.9)
    precision = (flagged & exact & tested).sum() / max((flagged & tested).sum(), 1)
    assert precision > 0.5, precision


@pytest.mark.parametrize("kind", ["point", "sun"])
def test_only_light_silhouette_triangles_answer_a_shadowed_beam(kind):
    """Two triangles of a closed pair facing the light alike share an edge that is no silhouette: a shadowed
    beam through their interiors is not flagged, a lit one is; with the pair split (no neighbours) both are."""
    quad = np.array([[-1, 1, -1], [1, 1, -1], [1, 1, 1], [-1, 1, 1]], np.float64)  # y = 1, facing +y
    faces = np.array([[0, 2, 1], [0, 3, 2]])
    tri = quad[faces]
    adj_pair = edge_neighbours(quad, faces, np.zeros(2, np.int32))  # the diagonal (0, 2) joins them
    assert (adj_pair >= 0).sum() == 2
    foot = np.array([[[0.1, 0, 0.1], [0.12, 0, 0.1], [0.12, 0, 0.12], [0.1, 0, 0.12]]])
    where = dict(light=np.array([0.0, 5.0, 0.0])) if kind == "point" else dict(to_light=np.array([0.0, 1.0, 0.0]))
    for adj, shadowed in ((adj_pair, 0), (np.full((2, 3), -1, np.int32), LIGHT_SILHOUETTE)):
        bt = build_beam_tiles(jnp.asarray(tri, jnp.float32), jnp.asarray(adj), jnp.zeros(2, jnp.int32), **where)
        for lit, want in ((True, BLOCKER), (False, shadowed)):
            bits, _ = beam_bits(
                bt, jnp.asarray(foot, jnp.float32), jnp.full(1, -1), jnp.asarray([lit]), jnp.ones(1, bool)
            )
            assert int(bits[0]) == want, (adj.tolist(), lit)


def test_beam_footprints_lie_on_the_plane_under_the_square_corners():
    cam = Camera(position=(0.0, 2.0, 3.0), look_at=(0.0, 0.0, 0.0), fov_deg=40.0)
    frame = camera_frame(cam, 64, 48)
    plane = jnp.asarray([[[-5, 0, -5], [5, 0, 5], [5, 0, -5]]], jnp.float32)
    xy = jnp.asarray([[32.0, 40.0]])
    corners, ok = beam_footprints(frame, xy, 0.25, plane)
    assert bool(ok[0])
    c = np.asarray(corners[0], np.float64)
    assert np.abs(c[:, 1]).max() < 1e-5  # on the plane y = 0
    # each corner is where the camera ray through the square's corner meets it
    from jaxss.trace import ray_directions

    for k, (sx, sy) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1))):
        d = np.asarray(ray_directions(frame, xy + 0.25 * jnp.asarray([sx, sy], jnp.float32))[0], np.float64)
        o = np.array(cam.position)
        np.testing.assert_allclose(c[k], o + (-o[1] / d[1]) * d, atol=1e-5)
    # a square above the horizon has no footprint
    _, ok = beam_footprints(
        camera_frame(Camera((0, 0.5, 3.0), (0, 0.5, 0.0), fov_deg=40.0), 64, 48), xy * 0 + 2, 0.25, plane
    )
    assert not bool(ok[0])


@pytest.mark.parametrize("kind", ["point", "sun"])
def test_a_shadowed_beam_is_flagged_where_its_occluder_passes_through_the_receiver(kind):
    """A wall sunk into the floor through the footprint: the footprint's half beyond it is lit, though no edge of
    the wall crosses the beam (its boundary lies far off): the occluder's crossing leaves the beam inside it."""
    wall = np.array([[0, -0.1, -1], [0, 1, -1], [0, 1, 1], [0, -0.1, 1]], np.float64)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    adj = edge_neighbours(wall, faces, np.zeros(2, np.int32))
    foot = np.array([[[-0.01, 0, -0.01], [0.01, 0, -0.01], [0.01, 0, 0.01], [-0.01, 0, 0.01]]])
    where = dict(light=np.array([5.0, 5.0, 0.0])) if kind == "point" else dict(to_light=np.array([1.0, 1.0, 0.0]))
    bt = build_beam_tiles(jnp.asarray(wall[faces], jnp.float32), jnp.asarray(adj), jnp.zeros(2, jnp.int32), **where)
    bits, _ = beam_bits(bt, jnp.asarray(foot, jnp.float32), jnp.full(1, -1), jnp.asarray([False]), jnp.ones(1, bool))
    assert int(bits[0]) == LIGHT_SILHOUETTE
    # moved off the wall (all of it in the wall's shadow), nothing to flag
    off = foot - np.array([0.05, 0.0, 0.0])
    bits, _ = beam_bits(bt, jnp.asarray(off, jnp.float32), jnp.full(1, -1), jnp.asarray([False]), jnp.ones(1, bool))
    assert int(bits[0]) == 0
