"""One frame over several devices: ray blocks sharded over a device mesh, scene data replicated.

A frame's camera rays come in blocks of 64 (one tile's pixels, one sample); blocks are independent, so a frame
spreads over devices by its block axis. `block_mesh` makes the one-axis mesh; `prepare(..., mesh=...)` places
the scene's device data on every device of it (`replicate`, a `NamedSharding`); each stage pads its blocks to
whole work units of equal shares and splits them over the devices (`pad_units`, `shard`: a `NamedSharding`
over the block axis). A work unit (`UNIT_BLOCKS` blocks, a static setting of `prepare`) is the shape the
per-block program is compiled for, on one device as on many, so every device runs the same program as one
device would on the same units (`units`, `over_units`). What follows the blocks (per-pixel sums, images,
blends) runs on the first device on the gathered results, in one device's order. So a frame on several devices
is the one-device frame, bit for bit, with the same ray counts; only the padding lanes differ.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

AXIS = "blocks"  # the mesh axis ray blocks are sharded over
UNIT_BLOCKS = 1024  # blocks of 64 rays per work unit: 65536 rays, a 256 x 256 pass of one sample per pixel


def block_mesh(devices=None) -> Mesh:
    """A one-axis mesh (``"blocks"``) over `devices` (default: every device JAX sees)."""
    devs = list(jax.devices() if devices is None else devices)
    if not devs:
        raise ValueError("block_mesh: no devices")
    return Mesh(np.array(devs), (AXIS,))


def shards(mesh: Mesh | None) -> int:
    """How many shares the blocks are split into: the devices of `mesh` (1 without one)."""
    return 1 if mesh is None else int(mesh.size)


def active(mesh: Mesh | None) -> Mesh | None:
    """`mesh` when it spans several devices, else None (one device runs the one-device programs)."""
    return mesh if shards(mesh) > 1 else None


def pad_rows(x: np.ndarray, n: int, fill) -> np.ndarray:
    """`x` padded along its first axis to `n` rows of `fill` (padding blocks: traced, never counted)."""
    x = np.asarray(x)
    if x.shape[0] >= n:
        return x
    return np.concatenate([x, np.full((n - x.shape[0],) + x.shape[1:], fill, x.dtype)])


def replicate(tree, mesh: Mesh | None):
    """`tree`'s arrays placed whole on every device of `mesh` (unchanged without an active mesh)."""
    mesh = active(mesh)
    return tree if mesh is None else jax.device_put(tree, NamedSharding(mesh, P()))


def shard(tree, mesh: Mesh | None):
    """`tree`'s arrays split along their first axis over `mesh`'s devices (unchanged without an active mesh)."""
    mesh = active(mesh)
    return tree if mesh is None else jax.device_put(tree, NamedSharding(mesh, P(AXIS)))


def local(tree, i: int, mesh: Mesh):
    """The single-device arrays of device `i` of `mesh` in `tree`: its shard of each sharded or replicated array."""
    dev = mesh.devices.flat[i]

    def pick(x):
        if isinstance(x, jax.Array) and len(x.sharding.device_set) > 1:
            return next(s.data for s in x.addressable_shards if s.device == dev)
        return jax.device_put(x, dev) if isinstance(x, jax.Array | np.ndarray) else x

    return jax.tree.map(pick, tree)


def first(tree, mesh: Mesh | None):
    """`tree` on the mesh's first device (where what follows the blocks runs); unchanged without an active mesh."""
    mesh = active(mesh)
    return tree if mesh is None else jax.device_put(tree, mesh.devices.flat[0])


def units(arrays: tuple, unit: int, mesh: Mesh | None, n_real: int | None = None) -> list[tuple[int, tuple | None]]:
    """Cut block arrays into work units of `unit` blocks, each on the device of the mesh share it lies in.

    Args:
        arrays: block arrays with the same first axis, its length a multiple of `unit` x the devices (`pad_units`);
            sharded over the mesh (`shard`) or, without a mesh, on one device.
        unit: blocks per unit.
        mesh: the device mesh, or None.
        n_real: blocks before the padding; units wholly past it are not computed (their arrays are None).

    Returns:
        ``[(device index, unit arrays or None), ...]`` in block order: device 0's units first (its share), then
        device 1's.
    """
    k = shards(mesh)
    n = arrays[0].shape[0]
    if n % (unit * k):
        raise ValueError(f"units: {n} blocks are not a whole number of {unit}-block units on each of {k} devices")
    out = []
    real = n if n_real is None else n_real
    for i in range(k):
        mine = arrays if active(mesh) is None else local(arrays, i, mesh)
        base = i * (n // k)
        out += [(i, tuple(a[j : j + unit] for a in mine) if base + j < real else None) for j in range(0, n // k, unit)]
    return out


def camera_units(xy, block_tile, pixel, unit: int, mesh: Mesh | None) -> tuple[list, jax.Array]:
    """Camera-ray blocks (`jaxss.trace.image_blocks`) as work units on the devices of `mesh` (or on one device).

    A unit is `unit` blocks, or all of them when there are fewer (a small pass is one unit, as one program always
    ran it); the blocks are padded to whole units in equal shares of the devices (padding lies in tile 0, pixel
    -1: traced, never counted; padding-only units are not run).

    Args:
        xy, block_tile, pixel: the blocks ([B, 64, 2], [B], [B, 64]), host or device arrays.
        unit: blocks per unit at most (`Prepared.unit_blocks`).
        mesh: the device mesh, or None.

    Returns:
        (the units, for `over_units`; every block's pixel id [B', 64] in block order, on the first device).
    """
    n = int(block_tile.shape[0])
    u = max(1, min(int(unit), n))
    nb = pad_units(n, u, mesh)
    blocks = (pad_rows(xy, nb, 0), pad_rows(block_tile, nb, 0), pad_rows(pixel, nb, -1))
    blocks = tuple(jnp.asarray(a) for a in blocks)
    return units(shard(blocks, mesh), u, mesh, n_real=n), first(blocks[2], mesh)


def computed_blocks(work: list) -> int:
    """Blocks the units of `work` compute (padding included, padding-only units not)."""
    return sum(a[0].shape[0] for _, a in work if a is not None)


def pad_units(n: int, unit: int, mesh: Mesh | None) -> int:
    """`n` blocks rounded up to whole units of `unit` blocks, in equal shares of `mesh`'s devices."""
    m = unit * shards(mesh)
    return -(-n // m) * m


def over_units(fn: Callable, mesh: Mesh | None, replicated: tuple, work: list, **static):
    """``fn(*replicated, *unit, **static)`` for every work unit of `work` (`units`), each on its device.

    Every unit has the same shape, so one compiled program serves all of them on any number of devices, and
    each ray's arithmetic is the same whichever device runs it: a frame over a mesh is the one-device frame,
    bit for bit. (Programs compiled for different shapes may fuse differently and round differently where the
    compiler contracts a multiply and an add, so shares of a size that depends on the device count would not.)
    Devices run their units at once (dispatch is asynchronous, one unit per device in turn).

    Args:
        fn: the per-unit program (jitted); every non-scalar output has the blocks' axis (or a multiple of it)
            first, and every scalar output is a sum over blocks (ray counts).
        mesh: the device mesh; None: one device.
        replicated: arguments every unit sees whole (scene data, camera, seeds): replicated on the mesh.
        work: the units, from `units`; a padding-only unit (None) is not computed: its outputs are zeros.
        **static: `fn`'s static arguments.

    Returns:
        `fn`'s outputs over all units in block order, on the first device: non-scalars concatenated, scalars
        summed in unit order (the same order on any number of devices).
    """
    mesh = active(mesh)
    reps = [replicated] if mesh is None else [local(replicated, i, mesh) for i in range(mesh.size)]
    queues: dict[int, list[int]] = {}
    for u, (dev, _) in enumerate(work):
        queues.setdefault(dev, []).append(u)
    outs: list = [None] * len(work)
    for k in range(max(map(len, queues.values()), default=0)):  # round-robin: every device has work queued
        for q in queues.values():
            if k < len(q) and work[q[k]][1] is not None:
                dev, arrays = work[q[k]]
                outs[q[k]] = fn(*reps[dev], *arrays, **static)
    outs = [first(o, mesh) if o is not None else None for o in outs]
    zeros = jax.tree.map(jnp.zeros_like, next(o for o in outs if o is not None))  # a padding-only unit's outputs
    outs = [zeros if o is None else o for o in outs]
    if len(outs) == 1:
        return outs[0]
    return jax.tree.map(lambda *xs: sum(xs[1:], xs[0]) if jnp.ndim(xs[0]) == 0 else jnp.concatenate(xs), *outs)
