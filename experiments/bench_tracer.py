"""Tracer throughput on the bunny scene: camera, shadow and incoherent rays, beside embreex when installed.

Usage:  python experiments/bench_tracer.py [--size 512] [--repeats 5] [--rays N] [--json out/bench_tracer.json]
                                           [--out out/bench_tracer.txt]

Prints Mrays/s (median of `repeats` runs after a warm-up, compile time apart) for:
  camera     closest hit of one ray per pixel centre: the tile fast path end to end (device binning and
             trace; with the host reference binning beside it), through the public `trace_camera` (binning,
             layout, trace, pixel order) and the trace alone; the BVH on the same rays
  shadow     any hit from the camera hits towards the point light, built as the shader builds them (same
             offset origins and bounds): the light-tile path and the BVH; and towards a directional light
             (from the point light to the scene's centre: the same hits lit from that side): the sun-tile
             path and the BVH
  incoherent closest hit of random rays (origins uniform in the scene bounds, directions uniform) (BVH)
and embreex (one thread, `pip install .[bench]`) on the same rays, with the agreement of the hits: any agreement
below 99.9% fails the benchmark (exit status 1).
Performance claims are ratios from one run on one machine; the header names device, JAX version and commit.
"""

from __future__ import annotations

import argparse
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from _printed import printed_to

from jaxss.io import provenance
from jaxss.render import compile_scene, shadow_rays, time_runs
from jaxss.scene import get_scene
from jaxss.trace import (
    TraceConfig,
    any_hit,
    build_camera_tiles,
    build_sun_tiles,
    camera_closest_hit,
    camera_frame,
    camera_tiles,
    closest_hit,
    image_blocks,
    light_occluded,
    mask_hits,
    ray_directions,
    sun_occluded,
    trace_camera,
)

MIN_AGREEMENT = 0.999  # any agreement below this fails the benchmark (its rays or its paths are wrong)


def median_time(fn, repeats):
    out, ts = time_runs(fn, repeats)
    return out, float(np.median(ts)), ts


def compile_time(jitted, *args, **kw):
    t0 = time.perf_counter()
    jitted.lower(*args, **kw).compile()
    return time.perf_counter() - t0


def embree_scene(vertices, faces):
    try:
        from embreex import rtcore_scene as rtcs
        from embreex.mesh_construction import TriangleMesh
    except ImportError:
        return None
    sc = rtcs.EmbreeScene()
    TriangleMesh(sc, vertices[faces].astype(np.float32))
    return sc


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="bunny")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rays", type=int, default=None, help="incoherent rays (default size * size)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--out", default=None, help="also write the printed lines to this file (atomically)")
    args = ap.parse_args(argv)
    with printed_to(args.out):
        return bench(args)


def bench(args) -> int:
    w = h = args.size
    print(f"# tracer benchmark: {args.scene} at {w}x{h}, median of {args.repeats}")
    print(f"# {provenance.banner()}")
    scene = get_scene(args.scene)
    t0 = time.perf_counter()
    dev, effects, host = compile_scene(scene)
    print(
        f"# {host.n_triangles} triangles, BVH {host.n_nodes} nodes depth {host.bvh_depth}, "
        f"build {host.bvh_seconds:.2f} s (scene compile {time.perf_counter() - t0:.2f} s)"
    )
    geom = dev.geom
    emb = embree_scene(host.vertices, host.faces)
    rows = []

    failures = []

    def agree(what, fraction):
        ok = fraction >= MIN_AGREEMENT
        print(f"#   agreement {what}: {fraction * 100:.3f}%{'' if ok else '  BELOW ' + str(MIN_AGREEMENT * 100) + '%'}")
        if not ok:
            failures.append((what, float(fraction)))

    def row(kind, impl, n, secs, extra=""):
        rows.append({"kind": kind, "impl": impl, "rays": n, "seconds": secs, "mrays_s": n / secs / 1e6})
        print(f"{kind:11s} {impl:34s} {n:9d} rays {secs * 1e3:9.2f} ms {n / secs / 1e6:8.3f} Mrays/s {extra}")

    # --- camera rays -------------------------------------------------------------------------------------
    frame = camera_frame(scene.camera, w, h)
    offsets = np.array([[0.5, 0.5]])
    xy_np, bt_np, pix_np = image_blocks(w, h, offsets)
    tiles, stats = camera_tiles(geom, frame, w, h)
    xy, bt = jnp.asarray(xy_np), jnp.asarray(bt_np)
    c_s = compile_time(camera_closest_hit, geom, tiles, frame, xy, bt)
    print(
        f"# camera tiles: {stats.n_items} items, {stats.n_pairs_listed} (tile, triangle) entries, compile {c_s:.2f} s"
    )
    valid = pix_np.ravel() >= 0
    n_cam = int(valid.sum())

    def camera_end_to_end():  # what a new camera costs: device binning (one count read back), then the trace
        tl, _ = camera_tiles(geom, frame, w, h)
        return camera_closest_hit(geom, tl, frame, xy, bt)

    def camera_host_binning():  # the host reference binning, for comparison
        tl, _ = build_camera_tiles(host.vertices, host.faces, scene.camera, w, h)
        return camera_closest_hit(geom, tl, frame, xy, bt)

    cam_hit, s_e2e, _ = median_time(camera_end_to_end, args.repeats)
    row("camera", "jaxss tiles, end to end", n_cam, s_e2e)
    # the public call, as a user makes it: binning, layout (kept per size and offsets), trace, pixel order
    pub_hit, s_pub, _ = median_time(lambda: trace_camera(geom, frame, w, h, offsets), args.repeats)
    row("camera", "jaxss trace_camera (public call)", n_cam, s_pub)
    _, s_h2e, _ = median_time(camera_host_binning, args.repeats)
    row("camera", "jaxss tiles, host binning + trace", n_cam, s_h2e)
    _, s_tr, _ = median_time(lambda: camera_closest_hit(geom, tiles, frame, xy, bt), args.repeats)
    row("camera", "jaxss tiles, trace only", n_cam, s_tr)
    dirs = ray_directions(frame, xy).reshape(-1, 3)
    orig = jnp.broadcast_to(frame.origin, dirs.shape)
    c_b = compile_time(closest_hit, geom, orig, dirs)
    bvh_cam, s_bvh, _ = median_time(lambda: closest_hit(geom, orig, dirs), args.repeats)
    row("camera", "jaxss BVH closest_hit", n_cam, s_bvh, f"(compile {c_b:.1f} s)")
    tri_tiles = np.asarray(cam_hit.tri).ravel()[valid]
    o_np, d_np = np.asarray(orig)[valid], np.asarray(dirs)[valid]
    if emb is not None:
        res, s_emb, _ = median_time(lambda: emb.run(o_np, d_np, output=1), args.repeats)
        row("camera", "embreex (1 thread)", n_cam, s_emb)
        prim = res["primID"]
        agree("camera: tiles vs embreex, hit/miss", np.mean((prim >= 0) == (tri_tiles >= 0)))
        agree("camera: tiles vs embreex, triangle", np.mean(prim == tri_tiles))
    agree("camera: tiles vs BVH, triangle", np.mean(np.asarray(bvh_cam.tri)[valid] == tri_tiles))
    pix_order = np.asarray(pix_np).ravel()[valid]
    agree("camera: trace_camera vs tiles, triangle", np.mean(np.asarray(pub_hit.tri).ravel()[pix_order] == tri_tiles))

    # --- shadow rays from the camera hits towards the first point light, built exactly as the shader does ----
    # (a point light that casts shadows: the scene's effects give it light tiles)
    lights = [i for i, lt in enumerate(scene.lights) if lt.kind == "point" and dev.light_tiles[i] is not None]
    if not lights:
        print("# shadow rays: no shadow-casting point light in this scene; skipped", flush=True)
    if lights:
        li = lights[0]
        hit = jax.tree.map(lambda a: a.reshape((-1,) + a.shape[2:]), cam_hit)
        hit = mask_hits(hit, jnp.asarray(valid))
        sr = shadow_rays(dev, effects, orig, dirs, hit, li)
        n_sh = int(sr.active.sum())
        lt = dev.light_tiles[li]
        tc = TraceConfig()

        def tiles_shadow():
            return light_occluded(
                lt, sr.origin, sr.own_tri, sr.active, rays_per_block=tc.light_block, chunk=tc.pair_chunk
            )

        c_l = compile_time(
            light_occluded, lt, sr.origin, sr.own_tri, sr.active, rays_per_block=tc.light_block, chunk=tc.pair_chunk
        )
        (occ_t, cnt), s_lt, _ = median_time(tiles_shadow, args.repeats)
        row("shadow", "jaxss light tiles", n_sh, s_lt, f"(compile {c_l:.1f} s)")
        print(
            f"#   light cells: {lt.grid}^2 per face, {int(lt.bins.n_entries)} (cell, triangle) entries; "
            f"{int(cnt['pairs'])} pairs, {int(cnt['lanes']) / max(n_sh, 1):.0f} ray-triangle lanes per ray"
        )
        c_a = compile_time(any_hit, geom, sr.origin, sr.direction, sr.t_max, sr.active)
        (occ_b, _), s_sh, _ = median_time(
            lambda: any_hit(geom, sr.origin, sr.direction, sr.t_max, sr.active), args.repeats
        )
        row("shadow", "jaxss BVH any_hit", n_sh, s_sh, f"(compile {c_a:.1f} s)")
        act = np.asarray(sr.active)
        occ_t, occ_b = np.asarray(occ_t)[act], np.asarray(occ_b)[act]
        agree("shadow: light tiles vs BVH", np.mean(occ_t == occ_b))
        print(f"#   occluded: {occ_b.mean() * 100:.2f}% of {n_sh} rays")
        if emb is not None:
            so_np, sd_np = np.asarray(sr.origin)[act], np.asarray(sr.direction)[act]
            tm_np = np.asarray(sr.t_max)[act]
            occ_e, s_e, _ = median_time(
                lambda: emb.run(so_np, sd_np, dists=tm_np.copy(), query="OCCLUDED"), args.repeats
            )
            row("shadow", "embreex (1 thread)", n_sh, s_e)
            agree("shadow: BVH vs embreex", np.mean((occ_e >= 0) == occ_b))

        # A directional light from the point light's side, on the same camera hits: the shader's own shadow rays
        # (same offset origins; direction towards the light, t_max = inf, facing it).
        lo_b, hi_b = scene.bounds()
        to_sun = np.asarray(scene.lights[li].position) - 0.5 * (np.asarray(lo_b) + np.asarray(hi_b))
        to_sun = jnp.asarray(to_sun / np.linalg.norm(to_sun), jnp.float32)
        sun_dev = dev._replace(
            light_is_point=dev.light_is_point.at[li].set(False), light_dir=dev.light_dir.at[li].set(-to_sun)
        )
        su = shadow_rays(sun_dev, effects, orig, dirs, hit, li)
        s_org, s_dir, s_act = su.origin, su.direction, su.active
        n_sun = int(s_act.sum())
        t0 = time.perf_counter()
        st = jax.block_until_ready(build_sun_tiles(geom.tri_verts, to_sun))
        b_sun = time.perf_counter() - t0

        def sun_shadow():
            return sun_occluded(st, s_org, hit.tri, s_act, rays_per_block=tc.light_block, chunk=tc.pair_chunk)

        c_u = compile_time(sun_occluded, st, s_org, hit.tri, s_act, rays_per_block=tc.light_block, chunk=tc.pair_chunk)
        (occ_u, cnt_u), s_u, _ = median_time(sun_shadow, args.repeats)
        row("sun", "jaxss sun tiles", n_sun, s_u, f"(compile {c_u:.1f} s)")
        print(
            f"#   sun cells: {st.grid}^2, {int(st.bins.n_entries)} (cell, triangle) entries, binned in {b_sun:.2f} s "
            f"(with compile); {int(cnt_u['pairs'])} pairs, {int(cnt_u['lanes']) / max(n_sun, 1):.0f} lanes per ray"
        )
        (occ_ub, _), s_ub, _ = median_time(lambda: any_hit(geom, s_org, s_dir, su.t_max, s_act), args.repeats)
        row("sun", "jaxss BVH any_hit", n_sun, s_ub)
        sa = np.asarray(s_act)
        occ_u, occ_ub = np.asarray(occ_u)[sa], np.asarray(occ_ub)[sa]
        agree("sun: sun tiles vs BVH", np.mean(occ_u == occ_ub))
        print(f"#   occluded: {occ_ub.mean() * 100:.2f}% of {n_sun} rays")
        if emb is not None:
            uo_np, ud_np = np.asarray(s_org)[sa], np.asarray(s_dir)[sa]
            occ_ue, s_ue, _ = median_time(lambda: emb.run(uo_np, ud_np, query="OCCLUDED"), args.repeats)
            row("sun", "embreex (1 thread)", n_sun, s_ue)
            agree("sun: BVH vs embreex", np.mean((occ_ue >= 0) == occ_ub))

    # --- incoherent rays ---------------------------------------------------------------------------------
    n_inc = args.rays or w * h
    lo, hi = scene.bounds()
    rng = np.random.default_rng(0)
    io = rng.uniform(lo, hi, (n_inc, 3)).astype(np.float32)
    idr = rng.normal(size=(n_inc, 3))
    idr = (idr / np.linalg.norm(idr, axis=1, keepdims=True)).astype(np.float32)
    io_j, id_j = jnp.asarray(io), jnp.asarray(idr)
    c_i = compile_time(closest_hit, geom, io_j, id_j)
    inc, s_inc, _ = median_time(lambda: closest_hit(geom, io_j, id_j), args.repeats)
    row("incoherent", "jaxss BVH closest_hit", n_inc, s_inc, f"(compile {c_i:.1f} s)")
    print(f"#   mean traversal steps {float(inc.steps.mean()):.1f}, max {int(inc.steps.max())}")
    if emb is not None:
        res, s_e, _ = median_time(lambda: emb.run(io, idr, output=1), args.repeats)
        row("incoherent", "embreex (1 thread)", n_inc, s_e)
        agree("incoherent: BVH vs embreex, triangle", np.mean(res["primID"] == np.asarray(inc.tri)))

    # A harder incoherent set: origins inside the largest object's bounds (the mesh, not the floor).
    big = max(scene.objects, key=lambda o: o.n_triangles)
    blo, bhi = big.vertices.min(0), big.vertices.max(0)
    io2 = rng.uniform(blo, bhi, (n_inc, 3)).astype(np.float32)
    io2_j = jnp.asarray(io2)
    inc2, s_inc2, _ = median_time(lambda: closest_hit(geom, io2_j, id_j), args.repeats)
    row("incoherent", f"jaxss BVH, origins in {big.name} box", n_inc, s_inc2)
    print(f"#   mean traversal steps {float(inc2.steps.mean()):.1f}, max {int(inc2.steps.max())}")
    if emb is not None:
        res, s_e, _ = median_time(lambda: emb.run(io2, idr, output=1), args.repeats)
        row("incoherent", f"embreex, origins in {big.name} box", n_inc, s_e)
        agree("incoherent (box): BVH vs embreex, triangle", np.mean(res["primID"] == np.asarray(inc2.tri)))

    by = {(r["kind"], r["impl"]): r for r in rows}
    if emb is not None:
        print("# ratios to embreex (same rays, this run):")
        for kind, impl in [
            ("camera", "jaxss tiles, end to end"),
            ("camera", "jaxss trace_camera (public call)"),
            ("camera", "jaxss tiles, trace only"),
            ("shadow", "jaxss light tiles"),
            ("shadow", "jaxss BVH any_hit"),
            ("sun", "jaxss sun tiles"),
            ("sun", "jaxss BVH any_hit"),
            ("incoherent", "jaxss BVH closest_hit"),
            ("incoherent", f"jaxss BVH, origins in {big.name} box"),
        ]:
            ref = f"embreex, origins in {big.name} box" if "origins" in impl else "embreex (1 thread)"
            if (kind, impl) in by and (kind, ref) in by:
                ratio = by[(kind, impl)]["mrays_s"] / by[(kind, ref)]["mrays_s"]
                print(f"#   {kind:11s} {impl:30s} {ratio:6.2f}x embreex")
    if args.json:
        from jaxss.io import atomic

        atomic.write_json(
            args.json,
            {"rows": rows, "failures": failures, **provenance.record(), "size": args.size, "scene": args.scene},
        )
    if failures:
        print(f"# FAILED: agreement below {MIN_AGREEMENT * 100}%: " + ", ".join(w for w, _ in failures))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
