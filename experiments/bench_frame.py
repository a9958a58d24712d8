"""Whole frames beside peers: the bunny at 512x512, 1 and 16 spp, point-light shadows, timed interleaved.

Usage:  python experiments/bench_frame.py [--size 512] [--repeats 5] [--spp 1 16] [--json out/bench_frame.json]
                                          [--out out/bench_frame.txt]

Each round times one frame of every renderer in turn (A B C A B C ...), so the machine's noise falls on all of
them alike; medians and the min-max spread over the rounds are printed, with ratios from the same run, and the
camera + shadow rays traced where the renderer counts them (Mitsuba does not: n/a).
  jaxss     `render_samples`' per-frame work: camera rays on the tile path, Lambert/Phong shading, shadow rays
            through the light's cube of cells; the camera binning is timed apart (it is per camera, not per frame)
  embreex   one thread: the same camera rays, closest hit, shadow rays from the shader's offset origins, Lambert
            shading with the light's falloff in NumPy (`pip install .[bench]`)
  mitsuba   Mitsuba 3's `direct` integrator (one emitter sample, no BSDF samples) with the same point light,
            camera and meshes: its LLVM variant where libLLVM loads (DRJIT_LIBLLVM_PATH, else Debian's
            libllvm19 is looked for), else its scalar variant (`pip install mitsuba`)
Performance claims are ratios from one run on one machine; the header names device, JAX version and commit.
"""

from __future__ import annotations

import argparse
import glob
import os
import sys
import tempfile
import time

import jax
import jax.numpy as jnp
import numpy as np
from _printed import printed_to

from jaxss.io import provenance
from jaxss.render import ShadeConfig, prepare, trace_blocks
from jaxss.sampling._patterns import grid_offsets
from jaxss.scene import get_scene
from jaxss.trace import camera_tiles, image_blocks, offset_magnitude, offset_origin, ray_directions


def jaxss_frame(prep, spp):
    """A callable that renders one frame (returns the linear image on the host) and the ray count it traces."""
    w, h = prep.width, prep.height
    chunk = min(spp, 4)
    groups = []
    offs = grid_offsets(spp)
    for i0 in range(0, spp, chunk):
        xy, bt, pix = image_blocks(w, h, offs[i0 : i0 + chunk])
        groups.append((jnp.asarray(xy), jnp.asarray(bt), jnp.asarray(pix)))
    kw = dict(effects=prep.effects, config=ShadeConfig(), n_pixels=w * h)

    def frame():
        outs = [trace_blocks(prep.dev, prep.tiles, prep.frame, xy, bt, pix, **kw) for xy, bt, pix in groups]
        sums = sum(o[0] for o in outs)
        cnt = sum(o[1] for o in outs)
        rays = sum(int(o[2].primary) + int(o[2].shadow) for o in outs)
        return np.asarray(sums / jnp.maximum(cnt, 1)[:, None]), rays

    return frame


def embree_frame(prep, spp):
    """One-thread embreex frame (camera rays, shadow rays, Lambert shading in NumPy), or None without embreex."""
    try:
        from embreex import rtcore_scene as rtcs
        from embreex.mesh_construction import TriangleMesh
    except ImportError:
        return None
    host, scene = prep.host, prep.scene
    sc = rtcs.EmbreeScene()
    TriangleMesh(sc, host.vertices[host.faces].astype(np.float32))
    w, h = prep.width, prep.height
    offs = grid_offsets(spp)
    ys, xs = np.mgrid[0:h, 0:w]
    xy = np.stack([xs[..., None] + offs[None, None, :, 0], ys[..., None] + offs[None, None, :, 1]], -1)
    dirs = np.asarray(ray_directions(prep.frame, jnp.asarray(xy.reshape(-1, 2), jnp.float32)))
    orig = np.broadcast_to(np.asarray(scene.camera.position, np.float32), dirs.shape).copy()
    tri_v = host.vertices[host.faces].astype(np.float32)
    e1, e2 = tri_v[:, 1] - tri_v[:, 0], tri_v[:, 2] - tri_v[:, 0]
    nrm = np.cross(e1, e2)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-30)
    mag = np.asarray(offset_magnitude(jnp.asarray(tri_v)))
    light = scene.lights[0]
    lp = np.asarray(light.position, np.float32)
    albedo = np.asarray([o.material.color for o in scene.objects], np.float32)
    tri_obj = np.concatenate([np.full(o.n_triangles, k) for k, o in enumerate(scene.objects)])

    def frame():
        res = sc.run(orig, dirs, output=1)
        prim = res["primID"]
        hit = prim >= 0
        p = orig[hit] + dirs[hit] * res["tfar"][hit, None]
        n = nrm[prim[hit]]
        n = np.where((np.sum(n * dirs[hit], 1) < 0)[:, None], n, -n)
        so = np.asarray(offset_origin(jnp.asarray(p), jnp.asarray(n), jnp.asarray(mag[prim[hit]])))
        to_l = lp - so
        dist = np.linalg.norm(to_l, axis=1)
        ld = to_l / dist[:, None]
        cos = np.sum(n * ld, 1)
        facing = cos > 0
        occ = sc.run(so[facing], ld[facing], dists=(dist[facing] * (1 - 1e-5)).astype(np.float32), query="OCCLUDED")
        vis = np.zeros(hit.sum(), bool)
        vis[np.nonzero(facing)[0]] = occ < 0
        lum = np.asarray(light.color, np.float32) * (np.where(vis, cos, 0) / dist**2)[:, None]
        c = albedo[tri_obj[prim[hit]]] * lum
        rgb = np.zeros((dirs.shape[0], 3), np.float32)
        rgb[hit] = c
        return rgb.reshape(h * w, spp, 3).mean(1), int(dirs.shape[0] + facing.sum())

    return frame


def mitsuba_frame(prep, spp, folder):
    """Mitsuba 3 `direct` frame, or (None, reason) when it does not load."""
    if "DRJIT_LIBLLVM_PATH" not in os.environ:
        found = sorted(glob.glob("/usr/lib/*/libLLVM-19.so*") + glob.glob("/usr/lib/llvm-19/lib/libLLVM*.so*"))
        if found:
            os.environ["DRJIT_LIBLLVM_PATH"] = found[0]
    try:
        import mitsuba as mi
    except ImportError:
        return None, "mitsuba not installed"
    variant = None
    for v in ("llvm_ad_rgb", "scalar_rgb"):
        try:
            mi.set_variant(v)
            variant = v
            break
        except Exception:  # noqa: BLE001 - a variant that cannot load (no libLLVM) is skipped
            continue
    if variant is None:
        return None, "no mitsuba variant loads"
    import trimesh

    scene = prep.scene
    cam = scene.camera
    d = {"type": "scene", "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0}}
    d["sensor"] = {
        "type": "perspective",
        "fov": cam.fov_deg,
        "fov_axis": "y",
        "to_world": mi.ScalarTransform4f().look_at(origin=cam.position, target=cam.look_at, up=cam.up),
        "film": {"type": "hdrfilm", "width": prep.width, "height": prep.height, "rfilter": {"type": "box"}},
        "sampler": {"type": "independent", "sample_count": spp},
    }
    for k, o in enumerate(scene.objects):
        path = os.path.join(folder, f"obj{k}.ply")
        trimesh.Trimesh(o.vertices, o.faces, process=False).export(path)
        d[f"obj{k}"] = {
            "type": "ply",
            "filename": path,
            "face_normals": o.normals is None,
            "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": list(o.material.color)}},
        }
    lt = scene.lights[0]
    d["light"] = {"type": "point", "position": list(lt.position), "intensity": {"type": "rgb", "value": list(lt.color)}}
    msc = mi.load_dict(d)

    def frame():
        img = mi.render(msc, spp=spp)
        return np.asarray(img), None  # Mitsuba does not report the rays it traced

    return (frame, variant), None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="bunny")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--spp", type=int, nargs="+", default=[1, 16])
    ap.add_argument("--json", default=None)
    ap.add_argument("--out", default=None, help="also write the printed lines to this file (atomically)")
    args = ap.parse_args(argv)
    with printed_to(args.out):
        return bench(args)


def bench(args) -> int:
    w = h = args.size
    print(f"# frame benchmark: {args.scene} at {w}x{h}, spp {args.spp}, {args.repeats} interleaved rounds")
    print(f"# {provenance.banner()}")
    prep = prepare(get_scene(args.scene), w, h)
    t_bin = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(camera_tiles(prep.dev.geom, prep.frame, w, h)[0])
        t_bin.append(time.perf_counter() - t0)
    print(f"# jaxss camera binning (per camera, device): median {np.median(t_bin) * 1e3:.1f} ms")
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for spp in args.spp:
            runners = {"jaxss": jaxss_frame(prep, spp)}
            emb = embree_frame(prep, spp)
            if emb is not None:
                runners["embreex (1 thread)"] = emb
            mit, why = mitsuba_frame(prep, spp, folder)
            if mit is not None:
                runners[f"mitsuba {mit[1]}"] = mit[0]
            else:
                print(f"# mitsuba: {why}")
            rays = {}
            for name, fn in runners.items():  # warm-up (compiles, JITs)
                t0 = time.perf_counter()
                rays[name] = fn()[1]
                print(f"# warm-up {name}: {time.perf_counter() - t0:.2f} s")
            times = {name: [] for name in runners}
            for _ in range(args.repeats):
                for name, fn in runners.items():
                    t0 = time.perf_counter()
                    fn()
                    times[name].append(time.perf_counter() - t0)
            base = np.median(times["jaxss"])
            for name, ts in times.items():
                med = float(np.median(ts))
                rows.append({"spp": spp, "renderer": name, "median_s": med, "min_s": min(ts), "max_s": max(ts),
                             "rays": rays[name]})  # fmt: skip
                mrays = "   n/a" if rays[name] is None else f"{rays[name] / 1e6:6.2f}"
                print(
                    f"spp {spp:3d} {name:22s} {med * 1e3:9.1f} ms (min {min(ts) * 1e3:.1f}, max {max(ts) * 1e3:.1f})"
                    f"  {mrays} Mrays  jaxss is {med / base:5.2f}x its speed"
                )
    if args.json:
        from jaxss.io import atomic

        atomic.write_json(args.json, {"rows": rows, **provenance.record(), "size": args.size, "scene": args.scene})
    return 0


if __name__ == "__main__":
    sys.exit(main())
