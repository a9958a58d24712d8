"""Scenes for Mitsuba 3: the two integrands both renderers compute exactly, for an independent check of images.

jaxss and Mitsuba agree on a scene's image only where they compute the same thing. `cross_check_scene` makes the
jaxss side of two such integrands:
  - ``coverage``: every object a constant colour, unlit, on black: each pixel is the box-filtered coverage of the
    objects (Mitsuba: the ``albedo`` output of its ``aov`` integrator over ``twosided`` diffuse surfaces);
  - ``direct``: Lambertian surfaces (the material's colour; no specular, mirror, glass, texture or ambient term)
    lit by the scene's point and directional lights, every one casting shadows, on black (Mitsuba: its
    ``direct`` integrator, which always traces shadow rays).
    Mitsuba's diffuse BSDF carries the 1/pi that jaxss's Lambert term leaves out, so its point light's intensity
    and its directional light's irradiance are pi times jaxss's light colour for the same image.
`mitsuba_dict` writes the meshes (PLY) and returns the scene as a dict for ``mitsuba.load_dict``; `export_mitsuba`
writes it as a Mitsuba 3 XML file with its meshes. Both use the camera's conventions: a pinhole with vertical
field of view looking from `position` to `look_at`, pixel (x, y) covering [x, x+1) x [y, y+1) with y down, and a
box filter of one pixel.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from jaxss.scene._types import Material, Scene, SceneError

INTEGRANDS = ("coverage", "direct")


def cross_check_scene(scene: Scene, integrand: str) -> Scene:
    """`scene` reduced to what `integrand` (one of `INTEGRANDS`) computes in both renderers.

    Args:
        scene: a host scene.
        integrand: ``coverage`` (unlit constant colours, no lights) or ``direct`` (Lambertian, lights kept).

    Returns:
        A new `Scene` on a black background, without ambient light, of depth 0.

    Raises:
        SceneError: an unknown integrand, or ``direct`` for a scene without lights.
    """
    if integrand not in INTEGRANDS:
        raise SceneError(f"integrand: unknown {integrand!r} (expected one of {INTEGRANDS})")
    if integrand == "direct" and not scene.lights:
        raise SceneError(f"{scene.source or scene.name}: direct lighting needs a light; the scene has none")
    kind = "unlit" if integrand == "coverage" else "phong"
    objects = tuple(dataclasses.replace(o, material=Material(kind=kind, color=o.material.color)) for o in scene.objects)
    # Mitsuba's direct integrator always traces shadow rays: every light casts shadows here
    lights = () if integrand == "coverage" else tuple(dataclasses.replace(lt, shadows=True) for lt in scene.lights)
    return dataclasses.replace(
        scene, objects=objects, lights=lights, ambient=(0.0, 0.0, 0.0), background=(0.0, 0.0, 0.0), max_depth=0
    )


def _ply(obj, path: Path):
    import trimesh

    mesh = trimesh.Trimesh(np.asarray(obj.vertices), np.asarray(obj.faces), process=False)
    if obj.normals is not None:
        mesh.vertex_normals = np.asarray(obj.normals)
    mesh.export(path)


def _parts(scene: Scene, width: int, height: int, integrand: str, spp: int, mesh_dir: Path) -> dict:
    """The scene's parts, plain data: sensor, integrator, meshes (PLY files written), emitters."""
    if integrand not in INTEGRANDS:
        raise SceneError(f"integrand: unknown {integrand!r} (expected one of {INTEGRANDS})")
    if int(math.isqrt(spp)) ** 2 != spp:
        raise SceneError(f"spp: the stratified sampler needs a perfect square, got {spp}")
    mesh_dir.mkdir(parents=True, exist_ok=True)
    meshes = []
    for k, o in enumerate(scene.objects):
        path = mesh_dir / f"object{k:03d}.ply"
        _ply(o, path)
        meshes.append((path, o.normals is None, tuple(float(c) for c in o.material.color)))
    emitters = []
    if integrand == "direct":
        for lt in scene.lights:
            power = tuple(math.pi * float(c) for c in lt.color)  # Mitsuba's diffuse BSDF has the 1/pi
            if lt.position is not None:
                emitters.append(("point", tuple(map(float, lt.position)), power))
            else:
                emitters.append(("directional", tuple(map(float, lt.direction)), power))
    return {
        "spp": spp,
        "width": width,
        "height": height,
        "integrand": integrand,
        "meshes": meshes,
        "emitters": emitters,
    }


def mitsuba_dict(scene: Scene, width: int, height: int, integrand: str, spp: int, mesh_dir) -> dict:
    """The scene as a dict for ``mitsuba.load_dict`` (a Mitsuba variant must be set); writes its meshes.

    Args:
        scene: the scene, usually `cross_check_scene(scene, integrand)`.
        width, height: the image size in pixels.
        integrand: one of `INTEGRANDS`.
        spp: samples per pixel of the stratified sampler (a perfect square).
        mesh_dir: where the PLY meshes are written.

    Returns:
        The dict; ``mitsuba.render`` of the loaded scene gives [H, W, 3] linear RGB.
    """
    import mitsuba as mi

    p = _parts(scene, width, height, integrand, spp, Path(mesh_dir))
    cam = scene.camera
    d = {"type": "scene"}
    if integrand == "coverage":
        d["integrator"] = {"type": "aov", "aovs": "albedo:albedo"}
    else:
        d["integrator"] = {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0}
    d["sensor"] = {
        "type": "perspective",
        "fov": float(cam.fov_deg),
        "fov_axis": "y",
        "to_world": mi.ScalarTransform4f().look_at(origin=cam.position, target=cam.look_at, up=cam.up),
        "film": {"type": "hdrfilm", "width": width, "height": height, "rfilter": {"type": "box"}},
        "sampler": {"type": "stratified", "sample_count": spp},
    }
    for k, (path, flat, color) in enumerate(p["meshes"]):
        bsdf = {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": color}}}
        d[f"object{k:03d}"] = {"type": "ply", "filename": str(path), "face_normals": flat, "bsdf": bsdf}
    for k, (kind, where, power) in enumerate(p["emitters"]):
        if kind == "point":
            d[f"light{k}"] = {"type": "point", "position": where, "intensity": {"type": "rgb", "value": power}}
        else:
            d[f"light{k}"] = {"type": "directional", "direction": where, "irradiance": {"type": "rgb", "value": power}}
    return d


def export_mitsuba(scene: Scene, out: Path, width: int, height: int, integrand: str = "direct", spp: int = 64) -> Path:
    """Write `cross_check_scene(scene, integrand)` as a Mitsuba 3 scene: ``<out>/scene.xml`` and its meshes.

    Args:
        scene: the host scene.
        out: the output folder (created; its ``meshes/`` holds one PLY per object).
        width, height: the image size in pixels.
        integrand: one of `INTEGRANDS`.
        spp: samples per pixel of the stratified sampler (a perfect square).

    Returns:
        The path of ``scene.xml`` (render it with ``mitsuba scene.xml``).

    Raises:
        SceneError: an unknown integrand, a scene without lights for ``direct``, or an spp that is no square.
    """
    from jaxss.io import atomic

    out = Path(out)
    s = cross_check_scene(scene, integrand)
    p = _parts(s, width, height, integrand, spp, out / "meshes")
    cam = s.camera

    def vec(v):
        return quoteattr(", ".join(f"{x:.9g}" for x in v))

    lines = ['<scene version="3.0.0">']
    if integrand == "coverage":
        lines.append('  <integrator type="aov"><string name="aovs" value="albedo:albedo"/></integrator>')
    else:
        lines.append(
            '  <integrator type="direct"><integer name="emitter_samples" value="1"/>'
            '<integer name="bsdf_samples" value="0"/></integrator>'
        )
    lines += [
        '  <sensor type="perspective">',
        f'    <float name="fov" value="{cam.fov_deg:.9g}"/>',
        '    <string name="fov_axis" value="y"/>',
        f'    <transform name="to_world"><lookat origin={vec(cam.position)} target={vec(cam.look_at)} '
        f"up={vec(cam.up)}/></transform>",
        f'    <sampler type="stratified"><integer name="sample_count" value="{spp}"/></sampler>',
        f'    <film type="hdrfilm"><integer name="width" value="{width}"/><integer name="height" value="{height}"/>'
        '<rfilter type="box"/></film>',
        "  </sensor>",
    ]
    for path, flat, color in p["meshes"]:
        lines += [
            f'  <shape type="ply"><string name="filename" value={quoteattr(str(path.relative_to(out)))}/>',
            f'    <boolean name="face_normals" value="{str(flat).lower()}"/>',
            f'    <bsdf type="twosided"><bsdf type="diffuse"><rgb name="reflectance" value={vec(color)}/>'
            "</bsdf></bsdf>",
            "  </shape>",
        ]
    for kind, where, power in p["emitters"]:
        if kind == "point":
            lines.append(
                f'  <emitter type="point"><point name="position" value={vec(where)}/>'
                f'<rgb name="intensity" value={vec(power)}/></emitter>'
            )
        else:
            lines.append(
                f'  <emitter type="directional"><vector name="direction" value={vec(where)}/>'
                f'<rgb name="irradiance" value={vec(power)}/></emitter>'
            )
    lines.append("</scene>")
    xml = out / "scene.xml"
    atomic.write_text(xml, "\n".join(lines) + "\n")
    return xml
