"""Small unlit test scenes of flat colours shared by test modules: what no pixel centre sees."""

from __future__ import annotations

from jaxss import scene as primitives
from jaxss.scene import Camera, Material, Object, Scene

W, H = 40, 30


def wire_scene():
    """A grey wall, a red box and a thin red wire in front of it, unlit. The wire covers x in [28.06, 28.22] px:
    no pixel centre sees it, the level-1 rays at x + 1/8 and the level-2 rays at x + 1/16 and x + 3/16 do."""
    v, f, _, _ = primitives.plane((20.0, 20.0))
    wall = Object(
        "wall",
        primitives.apply_transform(primitives.transform_matrix(rotate_deg=(90, 0, 0)), v)[0],
        f,
        Material("unlit", color=(0.5, 0.5, 0.5)),
    )
    bv, bf, _, _ = primitives.box((1.0, 0.8, 0.5))
    box = Object("box", bv + [-0.6, 0.1, 1.0], bf, Material("unlit", color=(0.9, 0.1, 0.1)))
    wv, wf, _, _ = primitives.box((0.012, 2.5, 0.012))
    wire = Object("wire", wv + [0.698, -0.2, 1.2], wf, Material("unlit", color=(0.9, 0.1, 0.1)))
    cam = Camera(position=(0, 0, 6), look_at=(0, 0, 0), fov_deg=30)
    return Scene("wire", cam, (wall, box, wire), (), background=(0.5, 0.5, 0.5))


def confetti_scene(n_objects: int = 40, per_object: int = 8, seed: int = 5):
    """Tiny triangles, 0.05 to 2 px across at 32 x 32, of `n_objects` flat-coloured unlit objects in front of a
    grey wall (one pixel is about 0.1 world units at the wall, 6 units from the camera)."""
    import numpy as np

    rng = np.random.default_rng(seed)
    v, f, _, _ = primitives.plane((20.0, 20.0))
    wall = Object(
        "wall",
        primitives.apply_transform(primitives.transform_matrix(rotate_deg=(90, 0, 0)), v)[0],
        f,
        Material("unlit", color=(0.5, 0.5, 0.5)),
    )
    objects = [wall]
    for i in range(n_objects):
        z = rng.uniform(0.5, 3.0, per_object)
        px = 0.1 * (6.0 - z) / 6.0  # world size of a pixel at that depth
        centre = np.stack([rng.uniform(-1.5, 1.5, per_object), rng.uniform(-1.5, 1.5, per_object), z], 1)
        size = np.exp(rng.uniform(np.log(0.05), np.log(2.0), per_object)) * px
        tri = centre[:, None, :] + rng.normal(size=(per_object, 3, 3)) * size[:, None, None] * [1.0, 1.0, 0.2]
        colour = tuple(float(c) for c in rng.uniform(0.1, 0.9, 3))
        faces = np.arange(3 * per_object).reshape(-1, 3)
        objects.append(Object(f"bit{i}", tri.reshape(-1, 3), faces, Material("unlit", color=colour)))
    cam = Camera(position=(0, 0, 6), look_at=(0, 0, 0), fov_deg=30)
    return Scene("confetti", cam, tuple(objects), (), background=(0.5, 0.5, 0.5))


def sun_floor_scene(point: bool = False):
    """A Lambert floor (no specular: N . L is constant, so the floor is two-valued) under a directional light
    (or, with `point`, a point light far above), and unlit casters above it: two thin wires whose shadows are
    about 0.15 px wide, and a plate cut by a slit 0.015 wide whose shadow holds a sliver of light as thin."""
    from jaxss.scene import Light

    v, f, _, _ = primitives.plane((20.0, 20.0))  # y = 0, facing +y
    floor = Object("floor", v, f, Material("phong", color=(0.7, 0.7, 0.7)))
    grey = Material("unlit", color=(0.3, 0.3, 0.8))
    objects = [floor]
    for i, (x, z) in enumerate(((-0.9, 0.0), (-0.45, 0.3))):
        wv, wf, _, _ = primitives.box((0.012, 0.012, 2.5))
        objects.append(Object(f"wire{i}", wv + [x, 0.6, z], wf, grey))
    for i, x0 in enumerate((0.2, 0.2 + 0.6 + 0.015)):
        pv, pf, _, _ = primitives.box((0.6, 0.02, 1.2))
        objects.append(Object(f"plate{i}", pv + [x0 + 0.3, 0.7, 0.0], pf, grey))
    if point:
        light = Light("point", color=(40.0, 40.0, 40.0), position=(0.5, 6.0, 1.0))
    else:
        light = Light("directional", color=(1.0, 1.0, 1.0), direction=(-0.3, -1.0, -0.2))
    cam = Camera(position=(0.0, 4.0, 3.5), look_at=(0.0, 0.0, 0.0), fov_deg=35)
    return Scene("sun_floor", cam, tuple(objects), (light,), ambient=(0.1, 0.1, 0.1), background=(0.2, 0.2, 0.2))
