"""Triangle-mesh primitives, on the host in NumPy (float64); their transforms are in `jaxss.scene._transform`.

Every primitive returns ``(vertices [V, 3] float64, faces [F, 3] int32, uvs [V, 2] float64,
normals [V, 3] float64 or None)`` in local space. Faces wind counter-clockwise seen from outside, so the
geometric normal ``cross(v1 - v0, v2 - v0)`` points outwards and closed primitives have positive signed
volume. ``normals`` are unit per-vertex shading normals, or None where flat shading is meant.

Closed primitives (box, sphere, cylinder, wire) are watertight in position: where a vertex is duplicated
to carry a different UV or normal (UV seams, poles, hard edges), the copies have bitwise-identical
positions, so merging vertices by position yields a closed 2-manifold.

``PRIMITIVES`` maps the names used in scene files to these functions; a scene file's ``params`` table is
passed as keyword arguments. Invalid arguments raise ``ValueError`` naming the parameter.
"""

from __future__ import annotations

import numbers

import numpy as np

Mesh = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]


# ----------------------------------------------------------------------------------------------------------
# argument checks
# ----------------------------------------------------------------------------------------------------------


def _number(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name}: expected a number, got {value!r}")
    x = float(value)
    if not np.isfinite(x):
        raise ValueError(f"{name}: must be finite, got {value!r}")
    return x


def _positive(name: str, value) -> float:
    x = _number(name, value)
    if not x > 0.0:
        raise ValueError(f"{name}: must be > 0, got {value!r}")
    return x


def _count(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name}: expected an integer, got {value!r}")
    if int(value) < minimum:
        raise ValueError(f"{name}: must be >= {minimum}, got {value!r}")
    return int(value)


def _vector(name: str, value, n: int) -> np.ndarray:
    if isinstance(value, str | bytes) or not hasattr(value, "__len__") or len(value) != n:
        raise ValueError(f"{name}: expected {n} numbers, got {value!r}")
    return np.array([_number(f"{name}[{i}]", v) for i, v in enumerate(value)], dtype=np.float64)


def _positive_vector(name: str, value, n: int) -> np.ndarray:
    vec = _vector(name, value, n)
    if not np.all(vec > 0.0):
        raise ValueError(f"{name}: all components must be > 0, got {value!r}")
    return vec


def _pack(vertices, faces, uvs, normals) -> Mesh:
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int32)
    uv = np.ascontiguousarray(uvs, dtype=np.float64)
    n = None if normals is None else np.ascontiguousarray(normals, dtype=np.float64)
    return v, f, uv, n


def _grid_faces(rows: int, cols: int, start: int = 0) -> np.ndarray:
    """Two triangles per cell of a (rows + 1) x (cols + 1) vertex grid, row-major, CCW in (col, row)."""
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    a = start + r * (cols + 1) + c  # (r, c)
    b = a + 1  # (r, c + 1)
    d = a + (cols + 1)  # (r + 1, c)
    e = d + 1  # (r + 1, c + 1)
    tris = np.stack([np.stack([a, d, e], -1), np.stack([a, e, b], -1)], axis=2)
    return tris.reshape(-1, 3)


# ----------------------------------------------------------------------------------------------------------
# primitives
# ----------------------------------------------------------------------------------------------------------


def plane(size=(1.0, 1.0)) -> Mesh:
    """A ``size[0]`` x ``size[1]`` quad in the XZ plane at y = 0, centred, facing +Y (2 triangles).

    UVs run 0..1 across it: u grows with +x, v grows towards -z (so a camera on +z looking along -z sees
    the texture upright).

    Args:
        size: the extents along x and z, two positive numbers (local units).

    Returns:
        (vertices [4, 3] float64, faces [2, 3] int32, uvs [4, 2] float64, normals [4, 3] float64) in local
        space; the normals are all +Y.

    Raises:
        ValueError: `size` is not two finite positive numbers (the message starts with ``size``).
    """
    sx, sz = _positive_vector("size", size, 2)
    hx, hz = 0.5 * sx, 0.5 * sz
    vertices = [(-hx, 0.0, -hz), (hx, 0.0, -hz), (hx, 0.0, hz), (-hx, 0.0, hz)]
    uvs = [(0.0, 1.0), (1.0, 1.0), (1.0, 0.0), (0.0, 0.0)]
    faces = [(0, 2, 1), (0, 3, 2)]
    normals = np.tile([0.0, 1.0, 0.0], (4, 1))
    return _pack(vertices, faces, uvs, normals)


def box(size=(1.0, 1.0, 1.0)) -> Mesh:
    """An axis-aligned box centred at the origin: 24 vertices (4 per face), 12 triangles, outward winding.

    Args:
        size: the extents along x, y and z, three positive numbers (local units).

    Returns:
        (vertices [24, 3] float64, faces [12, 3] int32, uvs [24, 2] float64, None) in local space: each face
        carries its own UV square 0..1; normals are None (flat shading).

    Raises:
        ValueError: `size` is not three finite positive numbers (the message starts with ``size``).
    """
    half = 0.5 * _positive_vector("size", size, 3)
    vertices, uvs, faces = [], [], []
    # For each face: outward axis and sign; (u_axis, v_axis) chosen so that u x v = outward normal.
    for axis in range(3):
        for sign in (1.0, -1.0):
            normal = np.zeros(3)
            normal[axis] = sign
            u_dir = np.zeros(3)
            v_dir = np.zeros(3)
            u_dir[(axis + 1) % 3] = 1.0
            v_dir[(axis + 2) % 3] = 1.0
            if sign < 0:
                u_dir, v_dir = v_dir, u_dir
            base = len(vertices)
            for du, dv in ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)):
                p = normal + (2.0 * du - 1.0) * u_dir + (2.0 * dv - 1.0) * v_dir
                vertices.append(p * half)
                uvs.append((du, dv))
            faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return _pack(vertices, faces, uvs, None)


def sphere(radius=1.0, segments: int = 48, rings: int = 24) -> Mesh:
    """A UV sphere centred at the origin, poles on the Y axis, with smooth normals.

    The seam column and the pole vertices are duplicated for the UVs (u = longitude / 2 pi, v = 1 at the north
    pole, 0 at the south pole) with bitwise-identical positions.

    Args:
        radius: the radius (> 0, local units).
        segments: columns around Y (an integer >= 3).
        rings: bands from pole to pole (an integer >= 2).

    Returns:
        (vertices [V, 3] float64, faces [F, 3] int32, uvs [V, 2] float64, normals [V, 3] float64) in local
        space, V = (rings + 1) * (segments + 1), F = ``2 * segments * (rings - 1)``; the normals are the unit
        radial directions.

    Raises:
        ValueError: an invalid argument (the message starts with its name).
    """
    r = _positive("radius", radius)
    segments = _count("segments", segments, 3)
    rings = _count("rings", rings, 2)
    theta = np.pi * np.arange(rings + 1) / rings  # polar angle from +Y
    j = np.arange(segments + 1)
    phi = 2.0 * np.pi * (j % segments) / segments  # seam column reuses angle 0 exactly
    st, ct = np.sin(theta), np.cos(theta)
    st[0] = st[-1] = 0.0
    ct[0], ct[-1] = 1.0, -1.0
    # direction (x, y, z) = (sin t sin p, cos t, sin t cos p): phi grows counter-clockwise seen from +Y.
    dirs = np.stack(
        [
            st[:, None] * np.sin(phi)[None, :],
            np.broadcast_to(ct[:, None], (rings + 1, segments + 1)),
            st[:, None] * np.cos(phi)[None, :],
        ],
        axis=-1,
    )
    dirs[0] = (0.0, 1.0, 0.0)
    dirs[-1] = (0.0, -1.0, 0.0)
    normals = dirs.reshape(-1, 3)
    vertices = r * normals
    u = np.broadcast_to(j[None, :] / segments, (rings + 1, segments + 1)).astype(np.float64).copy()
    # pole vertices sit at the middle of their triangle's u range
    u[0, :] = np.minimum((j + 0.5) / segments, 1.0)
    u[-1, :] = np.minimum((j + 0.5) / segments, 1.0)
    v = np.broadcast_to(1.0 - np.arange(rings + 1)[:, None] / rings, (rings + 1, segments + 1))
    uvs = np.stack([u, v], axis=-1).reshape(-1, 2)
    # grid rows run top to bottom, columns with phi: (a, d, e) and (a, e, b) are CCW seen from outside.
    # In the first band a and b are the pole, in the last band d and e: drop those degenerate triangles.
    grid = _grid_faces(rings, segments).reshape(rings, segments, 2, 3)
    faces = np.concatenate([grid[0, :, 0], grid[1:-1].reshape(-1, 3), grid[-1, :, 1]])
    return _pack(vertices, faces, uvs, normals)


def cylinder(radius=1.0, height=1.0, segments: int = 32, caps: bool = True) -> Mesh:
    """A cylinder along Y, centred at the origin (y in [-height/2, height/2]).

    The side has smooth radial normals and UVs (u around, v up, seam column duplicated); with ``caps``
    each cap is a fan with its own vertices (bitwise-identical rim positions), flat normals +-Y and planar
    UVs.

    Args:
        radius: the radius (> 0, local units).
        height: the length along Y (> 0, local units).
        segments: columns around Y (an integer >= 3).
        caps: whether to close both ends (a bool).

    Returns:
        (vertices [V, 3] float64, faces [F, 3] int32, uvs [V, 2] float64, normals [V, 3] float64) in local
        space. Side: ``2 * segments`` triangles on 2 * (segments + 1) vertices; caps add ``segments``
        triangles and segments + 1 vertices each.

    Raises:
        ValueError: an invalid argument (the message starts with its name).
    """
    r = _positive("radius", radius)
    h = _positive("height", height)
    segments = _count("segments", segments, 3)
    if not isinstance(caps, bool):
        raise ValueError(f"caps: expected true or false, got {caps!r}")
    j = np.arange(segments + 1)
    phi = 2.0 * np.pi * (j % segments) / segments
    s, c = np.sin(phi), np.cos(phi)
    x, z = r * s, r * c
    y0, y1 = -0.5 * h, 0.5 * h
    # side: row 0 at the top, row 1 at the bottom, columns with phi (CCW seen from outside, as for sphere).
    side_v = np.concatenate([np.stack([x, np.full_like(x, y), z], -1) for y in (y1, y0)])
    side_n = np.concatenate([np.stack([s, np.zeros_like(s), c], -1)] * 2)
    side_uv = np.concatenate(
        [
            np.stack([j / segments, np.ones(segments + 1)], -1),
            np.stack([j / segments, np.zeros(segments + 1)], -1),
        ]
    )
    side_f = _grid_faces(1, segments)
    vertices, normals, uvs, faces = [side_v], [side_n], [side_uv], [side_f]
    if caps:
        n_base = side_v.shape[0]
        k = np.arange(segments)
        for y, sign in ((y1, 1.0), (y0, -1.0)):
            base = n_base
            rim = np.stack([x[:segments], np.full(segments, y), z[:segments]], -1)
            centre = np.array([[0.0, y, 0.0]])
            vertices.append(np.concatenate([centre, rim]))
            normals.append(np.tile([0.0, sign, 0.0], (segments + 1, 1)))
            cap_uv = np.stack([0.5 + 0.5 * s[:segments], 0.5 - 0.5 * sign * c[:segments]], -1)
            uvs.append(np.concatenate([[[0.5, 0.5]], cap_uv]))
            a = base + 1 + k
            b = base + 1 + (k + 1) % segments
            ctr = np.full(segments, base)
            # phi grows counter-clockwise seen from +Y, so (centre, a, b) faces +Y.
            faces.append(np.stack([ctr, a, b], -1) if sign > 0 else np.stack([ctr, b, a], -1))
            n_base += segments + 1
    return _pack(*(np.concatenate(parts) for parts in (vertices, faces, uvs, normals)))


def wire(p0=(0.0, 0.0, 0.0), p1=(0.0, 1.0, 0.0), radius=0.01, segments: int = 6) -> Mesh:
    """A thin closed prism of ``segments`` sides between points ``p0`` and ``p1`` (fences, wires, cables).

    Shares its rim vertices between side and end caps.

    Args:
        p0, p1: the centres of the two ends, three numbers each (local space).
        radius: the distance of the rim vertices from the axis (> 0, local units).
        segments: the number of sides (an integer >= 3).

    Returns:
        (vertices [2 * segments + 2, 3] float64, faces [4 * segments, 3] int32, uvs [2 * segments + 2, 2]
        float64, None) in local space: u runs around the rim (k / segments), v is 0 at ``p0`` and 1 at ``p1``;
        normals are None.

    Raises:
        ValueError: an invalid argument (the message starts with its name), or ``p1`` equal to ``p0``.
    """
    a = _vector("p0", p0, 3)
    b = _vector("p1", p1, 3)
    r = _positive("radius", radius)
    segments = _count("segments", segments, 3)
    axis = b - a
    length = float(np.linalg.norm(axis))
    if length == 0.0:
        raise ValueError(f"p1: equals p0 ({tuple(p0)}), so the wire has no length")
    w = axis / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(w, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(w, e1)  # (e1, e2, w) right-handed
    k = np.arange(segments)
    phi = 2.0 * np.pi * k / segments
    offs = r * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
    vertices = np.concatenate([a + offs, b + offs, a[None], b[None]])
    nxt = (k + 1) % segments
    lo, hi = k, segments + k
    lo1, hi1 = nxt, segments + nxt
    c0 = np.full(segments, 2 * segments)
    c1 = np.full(segments, 2 * segments + 1)
    # phi grows counter-clockwise around w.
    faces = np.concatenate(
        [
            np.stack([lo, lo1, hi1], -1),
            np.stack([lo, hi1, hi], -1),
            np.stack([c1, hi, hi1], -1),
            np.stack([c0, lo1, lo], -1),
        ]
    )
    uvs = np.concatenate(
        [
            np.stack([k / segments, np.zeros(segments)], -1),
            np.stack([k / segments, np.ones(segments)], -1),
            [[0.0, 0.0], [0.0, 1.0]],
        ]
    )
    return _pack(vertices, faces, uvs, None)


PRIMITIVES = {
    "plane": plane,
    "box": box,
    "sphere": sphere,
    "cylinder": cylinder,
    "wire": wire,
}
