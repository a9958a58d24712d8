"""The rays without a shared origin: a `whitted` frame's rays by kind, and its mirror and glass rays beside embreex.

Usage:  python experiments/bench_whitted.py [--size 256] [--spp 1 9] [--repeats 5] [--baseline COMMIT]
                                            [--json experiments/results/bench_whitted.json]
                                            [--out experiments/results/bench_whitted.txt]

1. Frames: the `whitted` scene's n x n grid (`jaxss.sampling.render_grid`, the tracer's whole frame: camera rays on
   the tile path, shadow rays, reflection and refraction rays through the BVH to depth 5) at each `--spp`, the
   median of `--repeats` frames after a warm-up with its range, the rays it traced by kind and all rays per
   second of frame.
2. The frame's incoherent rays, saved once: the camera rays through the pixel centres (`trace_camera`), and at
   each hit on the mirror sphere its reflected ray, on the glass sphere its reflected ray and its refracted ray
   (Snell's law with the sphere's index; none where the reflection is total), each starting at the hit point
   moved off the surface (`jaxss.trace.offset_origin`). Each kind is traced by the jaxss BVH (`closest_hit`) and
   by embreex on one thread, timed interleaved (jaxss, embreex, jaxss, ...), median and range, with their
   Mrays/s, the ratio, and the fraction of rays on which the two agree on the triangle hit.
3. With `--baseline COMMIT`: that commit's `jaxss` imported beside this one (`_baseline.py`), its grid frames at
   each `--spp` and its BVH on part 2's rays timed interleaved with this code's, the speed-up per round (median
   and range) and how far the two images differ.
Performance claims are ratios from one run on one machine; the header names device, JAX version and commit.
"""

from __future__ import annotations

import argparse
import sys

import jax
import jax.numpy as jnp
import numpy as np
from _baseline import baseline as import_baseline
from _printed import printed_to

from jaxss.io import atomic, provenance
from jaxss.render import prepare
from jaxss.sampling import method_frames, render_grid
from jaxss.scene import get_scene
from jaxss.study import interleaved
from jaxss.trace import closest_hit, offset_magnitude, offset_origin, ray_directions, trace_camera


def frames(prep, spp_list, repeats):
    """Part 1: the grid frames, with the rays they traced by kind."""
    rows = []
    print("| spp | frame s (median, min-max) | camera | shadow | reflection | refraction | all rays/s |")
    print("|---|---|---|---|---|---|---|")
    for spp in spp_list:
        r = render_grid(prep, spp, repeats=repeats)
        ts = r.run_seconds_all
        rays = r.rays
        rows.append({"spp": spp, "median_s": r.run_seconds, "min_s": min(ts), "max_s": max(ts), "rays": rays})
        print(
            f"| {spp} | {r.run_seconds:.3f} ({min(ts):.3f}-{max(ts):.3f}) | {rays['primary']} | {rays['shadow']} "
            f"| {rays['reflection']} | {rays['refraction']} | {rays['total'] / r.run_seconds / 1e6:.2f} M |"
        )
    return rows


def secondary_rays(prep):
    """Part 2's rays: (kind -> (origins [N, 3], directions [N, 3]) float32) from the pixel-centre camera hits."""
    scene, w, h = prep.scene, prep.width, prep.height
    hit = trace_camera(prep.dev.geom, prep.frame, w, h, np.array([[0.5, 0.5]], np.float32))
    ys, xs = np.mgrid[0:h, 0:w]
    xy = np.stack([xs + 0.5, ys + 0.5], -1).reshape(-1, 2).astype(np.float32)
    d = np.asarray(ray_directions(prep.frame, jnp.asarray(xy)), np.float64)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t = np.asarray(hit.t).reshape(-1).astype(np.float64)
    obj = np.asarray(hit.obj).reshape(-1)
    tri = np.asarray(hit.tri).reshape(-1)
    n = np.asarray(hit.normal).reshape(-1, 3).astype(np.float64)
    cam = np.asarray(scene.camera.position, np.float64)
    ior = np.array([o.material.ior for o in scene.objects])
    of = {kind: [k for k, o in enumerate(scene.objects) if o.material.kind == kind] for kind in ("mirror", "glass")}
    tri_v = jnp.asarray(prep.host.vertices[prep.host.faces].astype(np.float32))
    out = {}

    def start(p, nn, sel):
        mag = offset_magnitude(tri_v[jnp.asarray(tri[sel])])
        return np.asarray(offset_origin(jnp.asarray(p, jnp.float32), jnp.asarray(nn, jnp.float32), mag))

    def reflect(sel):
        dd, nn = d[sel], n[sel]
        nn = np.where((np.sum(nn * dd, 1) < 0)[:, None], nn, -nn)  # towards the viewer
        p = cam + dd * t[sel, None]
        r = dd - 2 * np.sum(dd * nn, 1)[:, None] * nn
        return start(p, nn, sel), r

    for kind in ("mirror", "glass"):
        sel = np.flatnonzero(np.isin(obj, of[kind]))
        if len(sel):
            out.setdefault("reflection", []).append(reflect(sel))
    sel = np.flatnonzero(np.isin(obj, of["glass"]))
    if len(sel):
        dd, nn = d[sel], n[sel]
        outside = np.sum(nn * dd, 1) < 0
        nn = np.where(outside[:, None], nn, -nn)
        eta = np.where(outside, 1.0 / ior[obj[sel]], ior[obj[sel]])
        cos_i = -np.sum(dd * nn, 1)
        sin2 = eta**2 * (1 - cos_i**2)
        ok = sin2 <= 1  # none where the reflection is total
        tdir = eta[:, None] * dd + (eta * cos_i - np.sqrt(np.maximum(0.0, 1 - sin2)))[:, None] * nn
        p = cam + dd * t[sel, None]
        o = start(p[ok], -nn[ok], sel[ok])  # into the glass: off the surface on the far side
        out["refraction"] = [(o, tdir[ok])]
    return {
        k: (np.concatenate([a for a, _ in v]).astype(np.float32), np.concatenate([b for _, b in v]).astype(np.float32))
        for k, v in out.items()
    }


def incoherent(prep, repeats):
    """Part 2: each kind of incoherent ray through the jaxss BVH and through embreex, interleaved."""
    try:
        from embreex import rtcore_scene as rtcs
        from embreex.mesh_construction import TriangleMesh
    except ImportError:
        print("# embreex: not installed (`pip install .[bench]`); jaxss alone")
        rtcs = None
    rays = secondary_rays(prep)
    emb = None
    if rtcs is not None:
        emb = rtcs.EmbreeScene()
        TriangleMesh(emb, prep.host.vertices[prep.host.faces].astype(np.float32))
    rows = []
    print("| kind | rays | jaxss BVH ms (median, min-max) | embreex ms | jaxss Mrays/s | embreex Mrays/s "
          "| jaxss vs embreex | triangle agreement |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for kind, (o, d) in rays.items():
        oj, dj = jnp.asarray(o), jnp.asarray(d)
        fns = {"jaxss": lambda oj=oj, dj=dj: jax.block_until_ready(closest_hit(prep.dev.geom, oj, dj).tri)}
        if emb is not None:
            fns["embreex"] = lambda o=o, d=d: emb.run(o, d, output=1)
        got = {name: fn() for name, fn in fns.items()}  # warm-up (compile)
        t = interleaved(fns, repeats)
        n = len(o)
        row = {"kind": kind, "rays": n, "jaxss": t["jaxss"].record()}
        tj = t["jaxss"]
        line = f"| {kind} | {n} | {tj.median * 1e3:.1f} ({tj.low * 1e3:.1f}-{tj.high * 1e3:.1f})"
        if emb is not None:
            same = float(np.mean(np.asarray(got["jaxss"]) == got["embreex"]["primID"]))
            ratio = t["embreex"].median / t["jaxss"].median
            row.update(embreex=t["embreex"].record(), jaxss_vs_embreex=ratio, agreement=same)
            line += (
                f" | {t['embreex'].median * 1e3:.1f} | {n / t['jaxss'].median / 1e6:.2f} "
                f"| {n / t['embreex'].median / 1e6:.2f} | {ratio:.2f}x | {same:.4f} |"
            )
        else:
            line += f" | - | {n / t['jaxss'].median / 1e6:.2f} | - | - | - |"
        print(line)
        rows.append(row)
    return rows


def against_baseline(prep, base, commit, spp_list, repeats, rays):
    """Part 3: this code's grid frames and BVH beside `base` (an earlier `jaxss`), interleaved per round."""
    bprep = base.render.prepare(base.scene.get_scene("whitted"), prep.width, prep.height)
    rows = []
    print(
        f"| what | this commit (median, min-max) | {commit[:12]} | speed-up per round (median, min-max) | agreement |"
    )
    print("|---|---|---|---|---|")

    def line(what, t, unit, scale, agree):
        a, b = t["this"], t["base"]
        per = np.asarray(b.seconds) / np.asarray(a.seconds)
        rows.append({"what": what, "this": a.record(), "base": b.record(), "speedup": float(np.median(per)),
                     "speedup_min": float(per.min()), "speedup_max": float(per.max()), "agreement": agree})  # fmt: skip
        print(
            f"| {what} | {a.median * scale:.3g} ({a.low * scale:.3g}-{a.high * scale:.3g}) {unit} "
            f"| {b.median * scale:.3g} ({b.low * scale:.3g}-{b.high * scale:.3g}) {unit} "
            f"| {np.median(per):.2f}x ({per.min():.2f}-{per.max():.2f}) | {agree} |"
        )

    for spp in spp_list:
        fns = {
            "this": method_frames(prep, "grid", spp=spp),
            "base": base.sampling.method_frames(bprep, "grid", spp=spp),
        }
        img = np.asarray(render_grid(prep, spp).image)
        bimg = np.asarray(base.sampling.render_grid(bprep, spp).image)
        diff = np.abs(img - bimg)
        line(f"grid {spp} spp frame", interleaved(fns, repeats), "s", 1.0,
             f"max |difference| {diff.max():.2g}, {np.mean(diff > 1e-3) * 100:.3f}% of values above 1e-3")  # fmt: skip
    for kind, (o, d) in rays.items():
        oj, dj = jnp.asarray(o), jnp.asarray(d)
        fns = {
            "this": lambda oj=oj, dj=dj: jax.block_until_ready(closest_hit(prep.dev.geom, oj, dj).tri),
            "base": lambda oj=oj, dj=dj: jax.block_until_ready(base.trace.closest_hit(bprep.dev.geom, oj, dj).tri),
        }
        got = {k: np.asarray(f()) for k, f in fns.items()}
        line(f"{kind} rays ({len(o)}), BVH", interleaved(fns, repeats), "ms", 1e3,
             f"same triangle {np.mean(got['this'] == got['base']):.4f}")  # fmt: skip
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--spp", type=int, nargs="+", default=[1, 9])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--baseline", default=None, help="also time this commit's jaxss beside the current one")
    ap.add_argument("--json", default=None)
    ap.add_argument("--out", default=None, help="also write the printed lines to this file (atomically)")
    args = ap.parse_args(argv)
    with printed_to(args.out):
        print(f"# whitted benchmark at {args.size}x{args.size}, {args.repeats} frames or interleaved rounds")
        print(f"# {provenance.banner()}")
        prep = prepare(get_scene("whitted"), args.size, args.size)
        print("\nFrames (the n x n grid, every effect of the scene):\n")
        fr = frames(prep, args.spp, args.repeats)
        print("\nThe pixel-centre frame's first-bounce mirror and glass rays, traced alone:\n")
        inc = incoherent(prep, args.repeats)
        extra = {}
        if args.baseline:
            base, full = import_baseline(args.baseline)
            print(f"\nAgainst commit {full[:12]} (its jaxss imported beside this one), interleaved:\n")
            extra = {"baseline": full, "against_baseline": against_baseline(
                prep, base, full, args.spp, args.repeats, secondary_rays(prep))}  # fmt: skip
    if args.json:
        record = {"frames": fr, "incoherent": inc, **extra, **provenance.record(), "size": args.size}
        atomic.write_json(args.json, record)
    return 0


if __name__ == "__main__":
    sys.exit(main())
