"""Scene -> device: flattened triangles, BVH, material and light tables (`DeviceScene`), and the `Effects`.

This module owns the boundary between the host scene (`jaxss.scene`) and what jitted code sees. Everything
geometric or numeric becomes a traced array (`DeviceScene`); what changes the *program* (which effects run,
how many lights, the ray depth) is the static `Effects` of `jaxss.render._effects`. Two scenes with equal
`Effects` and equal padded sizes share one compilation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from jaxss.render._effects import Effects, derive_effects
from jaxss.render._mip import MipTables, build_mips
from jaxss.scene import LightKind, Scene, SceneError, TextureKind
from jaxss.trace import (
    Geometry,
    TraceConfig,
    bucket,
    build_beam_tiles,
    build_geometry,
    build_light_tiles,
    build_sun_tiles,
    edge_neighbours,
    real_dtype,
)


class DeviceScene(NamedTuple):
    """All traced scene data. T = padded triangles, O = objects (padded), L = lights, K = image textures."""

    geom: Geometry
    # per triangle (triangle order), for shading
    uv: Float[Array, "T 3 2"]
    vnormal: Float[Array, "T 3 3"]  # per-corner shading normals (the geometric normal when flat)
    # per object
    obj_material: Int[Array, " O"]
    # per material
    mat_kind: Int[Array, " M"]
    mat_color: Float[Array, "M 3"]
    mat_specular: Float[Array, "M 3"]
    mat_shininess: Float[Array, " M"]
    mat_reflectance: Float[Array, " M"]
    mat_ior: Float[Array, " M"]
    tex_kind: Int[Array, " M"]
    tex_scale: Float[Array, " M"]
    tex_a: Float[Array, "M 3"]
    tex_b: Float[Array, "M 3"]
    tex_index: Int[Array, " M"]
    images: Float[Array, "K h w 3"]
    image_size: Int[Array, "K 2"]  # (w, h) of each image inside the padded array
    mips: MipTables  # every image's mip pyramid and per-level contrast, flattened (filtered lookups, footprints)
    # lights
    light_pos: Float[Array, "L 3"]  # point lights: position; directional: unused
    light_dir: Float[Array, "L 3"]  # directional: unit direction the light travels; point: unused
    light_color: Float[Array, "L 3"]
    light_is_point: Array  # bool [L]
    ambient: Float[Array, " 3"]
    background: Float[Array, " 3"]
    scene_scale: Float[Array, ""]  # bounding-box diagonal, for scale-aware epsilons
    tri_adj: Int[Array, "T 3"]  # the neighbour across each edge (`jaxss.trace.edge_neighbours`), -1 where none
    light_tiles: tuple = ()  # per light: its `LightTiles` or `SunTiles` as `Effects.shadow_paths` says, else None
    beam_tiles: tuple = ()  # per shadow-casting light: its `BeamTiles` (the thin-shadow tests' cells), else None


@dataclass(frozen=True)
class HostScene:
    """What the host keeps next to the device arrays: flat triangles (for camera binning) and sizes."""

    vertices: np.ndarray  # [V, 3] float64
    faces: np.ndarray  # [T, 3]
    n_triangles: int
    n_nodes: int
    bvh_depth: int
    bvh_seconds: float
    trace: TraceConfig = TraceConfig()  # the traversal settings the BVH was built for


def _pad(x: np.ndarray, size: int, fill=0) -> np.ndarray:
    out = np.full((size,) + x.shape[1:], fill, dtype=x.dtype)
    out[: x.shape[0]] = x
    return out


def compile_scene(scene: Scene, config: TraceConfig = TraceConfig()) -> tuple[DeviceScene, Effects, HostScene]:
    """Flatten the scene, build its BVH and upload everything (host side, once per scene).

    Lights that cast shadows also get their cells, binned on the device: point lights a cube of cells around
    them (`jaxss.trace.build_light_tiles`), directional lights a grid across them (`build_sun_tiles`).

    Args:
        scene: the host scene.
        config: the traversal settings the BVH must fit (leaf size, stack depth) and the light-cell grid.

    Returns:
        (`DeviceScene` of traced arrays, the scene's static `Effects`, the `HostScene` kept on the host).

    Raises:
        ValueError: the BVH is deeper than `config.stack_size`, or the scene has 2**24 triangles or more.
        SceneError: triangles a light's float32 shadow test cannot use (the message says how many).
    """
    import time

    verts, faces, obj_ids, face_ids, uvs, vnorms = [], [], [], [], [], []
    base = 0
    for oid, o in enumerate(scene.objects):
        f = o.faces.astype(np.int64)
        verts.append(o.vertices)
        faces.append(f + base)
        obj_ids.append(np.full(f.shape[0], oid, np.int32))
        face_ids.append(np.arange(f.shape[0], dtype=np.int32))
        uvs.append(o.uvs[f] if o.uvs is not None else np.zeros((f.shape[0], 3, 2)))
        v = o.vertices
        if o.normals is not None:
            vn = o.normals[f]
        else:
            gn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
            ln = np.linalg.norm(gn, axis=1, keepdims=True)
            gn = np.where(ln > 0, gn / np.where(ln > 0, ln, 1.0), 0.0)
            vn = np.repeat(gn[:, None, :], 3, axis=1)
        vnorms.append(vn)
        base += v.shape[0]
    if scene.objects:
        vertices = np.concatenate(verts)
        faces_a = np.concatenate(faces)
        obj_a = np.concatenate(obj_ids)
        face_a = np.concatenate(face_ids)
        uv_a = np.concatenate(uvs)
        vn_a = np.concatenate(vnorms)
    else:
        vertices = np.zeros((0, 3))
        faces_a = np.zeros((0, 3), np.int64)
        obj_a = face_a = np.zeros(0, np.int32)
        uv_a = np.zeros((0, 3, 2))
        vn_a = np.zeros((0, 3, 3))
    t0 = time.perf_counter()
    geom, bvh = build_geometry(vertices, faces_a, obj_a, face_a, config=config)
    bvh_seconds = time.perf_counter() - t0
    tp = geom.tri_obj.shape[0]

    mats = [o.material for o in scene.objects]
    n_obj = bucket(max(len(mats), 1), minimum=8)
    images = [m.texture.image for m in mats if m.texture is not None and m.texture.code is TextureKind.IMAGE]
    if images:
        hmax = max(i.shape[0] for i in images)
        wmax = max(i.shape[1] for i in images)
        img = np.zeros((len(images), hmax, wmax, 3), real_dtype())
        size = np.zeros((len(images), 2), np.int32)
        for k, i in enumerate(images):
            img[k, : i.shape[0], : i.shape[1]] = i
            size[k] = (i.shape[1], i.shape[0])
    else:
        img = np.zeros((1, 1, 1, 3), real_dtype())
        size = np.ones((1, 2), np.int32)
    kind, color, spec, shin, refl, ior = [], [], [], [], [], []
    tkind, tscale, ta, tb, tidx = [], [], [], [], []
    k_img = 0
    for m in mats:
        kind.append(int(m.code))
        color.append(m.color)
        spec.append(m.specular)
        shin.append(m.shininess)
        refl.append(m.reflectance)
        ior.append(m.ior)
        t = m.texture
        tkind.append(int(TextureKind.NONE if t is None else t.code))
        tscale.append(1.0 if t is None else t.scale)
        ta.append((0, 0, 0) if t is None else t.color_a)
        tb.append((0, 0, 0) if t is None else t.color_b)
        if t is not None and t.code is TextureKind.IMAGE:
            tidx.append(k_img)
            k_img += 1
        else:
            tidx.append(0)

    def f32(x, shape=None):
        a = np.asarray(x, real_dtype())
        if shape is not None and a.size == 0:
            a = a.reshape(shape)
        return a

    lights = scene.lights
    n_l = len(lights)
    lpos = f32([lt.position if lt.position is not None else (0, 0, 0) for lt in lights], (0, 3))
    ldir = []
    for lt in lights:
        if lt.direction is None:
            ldir.append((0.0, 0.0, 0.0))
        else:
            dd = np.asarray(lt.direction, np.float64)
            ldir.append(tuple(dd / np.linalg.norm(dd)))
    lo, hi = scene.bounds()
    dev = DeviceScene(
        geom=geom,
        uv=jnp.asarray(_pad(uv_a.astype(real_dtype()), tp)),
        vnormal=jnp.asarray(_pad(vn_a.astype(real_dtype()), tp)),
        obj_material=jnp.asarray(_pad(np.arange(len(mats), dtype=np.int32), n_obj)),
        mat_kind=jnp.asarray(_pad(np.asarray(kind, np.int32), n_obj)),
        mat_color=jnp.asarray(_pad(f32(color, (0, 3)), n_obj)),
        mat_specular=jnp.asarray(_pad(f32(spec, (0, 3)), n_obj)),
        mat_shininess=jnp.asarray(_pad(f32(shin), n_obj)),
        mat_reflectance=jnp.asarray(_pad(f32(refl), n_obj)),
        mat_ior=jnp.asarray(_pad(f32(ior), n_obj, 1.0)),
        tex_kind=jnp.asarray(_pad(np.asarray(tkind, np.int32), n_obj)),
        tex_scale=jnp.asarray(_pad(f32(tscale), n_obj, 1.0)),
        tex_a=jnp.asarray(_pad(f32(ta, (0, 3)), n_obj)),
        tex_b=jnp.asarray(_pad(f32(tb, (0, 3)), n_obj)),
        tex_index=jnp.asarray(_pad(np.asarray(tidx, np.int32), n_obj)),
        images=jnp.asarray(img),
        image_size=jnp.asarray(size),
        mips=build_mips(img, size),
        light_pos=jnp.asarray(lpos.reshape(n_l, 3)),
        light_dir=jnp.asarray(f32(ldir, (0, 3)).reshape(n_l, 3)),
        light_color=jnp.asarray(f32([lt.color for lt in lights], (0, 3)).reshape(n_l, 3)),
        light_is_point=jnp.asarray(np.asarray([lt.code is LightKind.POINT for lt in lights], bool).reshape(n_l)),
        ambient=jnp.asarray(f32(scene.ambient)),
        background=jnp.asarray(f32(scene.background)),
        scene_scale=jnp.asarray(real_dtype()(np.linalg.norm(hi - lo))),
        tri_adj=jnp.asarray(_pad(edge_neighbours(vertices, faces_a, obj_a), tp, -1)),
    )
    effects = derive_effects(scene)
    tiles = tuple(
        build_light_tiles(geom.tri_verts, lt.position, config.light_grid)
        if path == "light_tiles"
        else build_sun_tiles(geom.tri_verts, -dev.light_dir[i], config.light_grid)
        if path == "sun_tiles"
        else None
        for i, (lt, path) in enumerate(zip(lights, effects.shadow_paths, strict=True))
    )
    for i, lt_tiles in enumerate(tiles):
        lost = 0 if lt_tiles is None else int(lt_tiles.n_lost)
        if lost:  # such a triangle would never cast its shadow: stop rather than render light through it
            raise SceneError(
                f"{scene.source or scene.name}: {lost} of {scene.n_triangles} triangles cannot be tested for the "
                f"shadows of light {i} ({effects.shadow_paths[i]}) in float32: their records over- or underflow "
                "(the scene is far too large or too small around the light); rescale the scene"
            )
    # the same lights' cells for the thin-shadow tests of adaptive samplers: lists grown for footprint beams
    beams = tuple(
        None
        if path == "none"
        else build_beam_tiles(geom.tri_verts, dev.tri_adj, geom.tri_obj, light=lt.position, grid=config.light_grid)
        if path == "light_tiles"
        else build_beam_tiles(
            geom.tri_verts, dev.tri_adj, geom.tri_obj, to_light=-dev.light_dir[i], grid=config.light_grid
        )
        for i, (lt, path) in enumerate(zip(lights, effects.shadow_paths, strict=True))
    )
    dev = dev._replace(light_tiles=tiles, beam_tiles=beams)
    host = HostScene(vertices, faces_a, int(faces_a.shape[0]), bvh.n_nodes, bvh.depth, bvh_seconds, config)
    return dev, effects, host
