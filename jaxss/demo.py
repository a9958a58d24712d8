"""The main job of the quick start: render the default scene and write images and a short report."""

from __future__ import annotations

from pathlib import Path

from jaxss import atomic, provenance
from jaxss.builtins import DEFAULT_SCENE, get_scene
from jaxss.color import to_uint8
from jaxss.render import prepare, render_grid


def run_demo(out: Path, scene_name: str = DEFAULT_SCENE, size: int = 256, repeats: int = 3) -> Path:
    out = Path(out)
    scene = get_scene(scene_name)
    prep = prepare(scene, size, size)
    rows = []
    for spp in (1, 16):
        res = render_grid(prep, spp, repeats=repeats)
        path = out / f"{scene_name}_grid{spp}.png"
        atomic.write_png(path, to_uint8(res.image))
        rows.append((f"grid {spp} spp", res, path.name))
    lines = [
        f"# jaxss demo: `{scene_name}` at {size}x{size}",
        "",
        f"{provenance.banner()}",
        "",
        f"Scene: {prep.host.n_triangles} triangles, BVH {prep.host.n_nodes} nodes (depth {prep.host.bvh_depth}), "
        f"effects: shadows {list(prep.effects.shadows)}, reflection {prep.effects.reflection}, "
        f"refraction {prep.effects.refraction}, depth {prep.effects.depth}.",
        "",
        "| method | rays/pixel | primary | shadow | reflection | refraction | compile s | run s (median) | image |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label, res, name in rows:
        r = res.rays
        lines.append(
            f"| {label} | {res.rays_per_pixel:.2f} | {r['primary']} | {r['shadow']} | {r['reflection']} | "
            f"{r['refraction']} | {res.compile_seconds:.2f} | {res.run_seconds:.3f} | ![]({name}) |"
        )
    report = out / "report.md"
    atomic.write_text(report, "\n".join(lines) + "\n")
    return report
