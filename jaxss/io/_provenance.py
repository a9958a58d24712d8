"""Where a number came from: device, JAX version and commit, for every record and benchmark line."""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import os
import platform
import socket
import subprocess
from pathlib import Path

import jax


@functools.cache
def commit() -> str:
    """The git commit of the jaxss source tree (with '+dirty' when it has local changes), or 'unknown'.

    The committed result files (`experiments/results/`) do not count as changes: a benchmark that writes them
    would otherwise mark its own later steps dirty.
    """
    root = Path(__file__).resolve().parents[2]
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "--short=12", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10
        )
        if sha.returncode != 0:
            return "unknown"
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)experiments/results"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=10,
        )
        return sha.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


# The packages whose code decides an image (scene loading, tracing, shading, sampling); study, report and command
# line code does not, so changing it leaves references and rows valid.
IMAGE_PACKAGES = ("scene", "trace", "render", "sampling")


def source_digest(packages: tuple[str, ...] = IMAGE_PACKAGES, root: Path | None = None) -> str:
    """16 hex digits of the SHA-256 of the Python sources of `packages` (paths and contents, in path order).

    Cache keys of references and the run hashes of sweeps include it, so a changed tracer or shader never reuses
    images made by the old one (whether or not the tree is a git checkout). This jaxss's digests are computed
    once per process.

    Args:
        packages: subpackages of jaxss, or its modules by path (``"metrics.py"``, ``"study/_execute.py"``).
        root: the package folder (default: this jaxss's).
    """
    if root is None:
        return _own_digest(tuple(packages))
    return _digest(tuple(packages), Path(root))


@functools.cache
def _own_digest(packages: tuple[str, ...]) -> str:
    return _digest(packages, Path(__file__).resolve().parents[1])


def _digest(packages: tuple[str, ...], root: Path) -> str:
    h = hashlib.sha256()
    for pkg in packages:
        for p in [root / pkg] if pkg.endswith(".py") else sorted((root / pkg).rglob("*.py")):
            h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()[:16]


# Everything in jaxss that decides a study row: the image-making packages, the metrics, and the code that runs and
# scores a run. A row's hash holds their digest, so editing any of them redoes the rows.
RUN_SOURCES = IMAGE_PACKAGES + ("metrics.py", "study/_execute.py")
# The packages that decode a scene's inputs (meshes, images): another version may read the same file differently.
DECODERS = ("trimesh", "pillow")


def decoder_versions() -> dict[str, str]:
    """``{package: version}`` of `DECODERS` (``"missing"`` for one that is not installed)."""
    out = {}
    for name in DECODERS:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


@functools.cache
def run_digest() -> str:
    """16 hex digits over the sources of `RUN_SOURCES` and the `decoder_versions`: the code that makes a row."""
    h = hashlib.sha256(source_digest(RUN_SOURCES).encode())
    h.update(repr(sorted(decoder_versions().items())).encode())
    return h.hexdigest()[:16]


# What a notebook's outputs depend on: every package but the command line.
NOTEBOOK_SOURCES = IMAGE_PACKAGES + ("study", "io", "metrics.py")


def notebook_digest(code_cells: list[str], inputs: tuple[Path, ...] = ()) -> str:
    """16 hex digits over a notebook's code, the jaxss sources it runs and the files it reads.

    An executed notebook carries it (``metadata.jaxss.digest``), so a test can tell that its outputs were made by
    the code and the inputs as they are now.

    Args:
        code_cells: the sources of its code cells, in order.
        inputs: the data files it reads (a study's rows).
    """
    h = hashlib.sha256(source_digest(NOTEBOOK_SOURCES).encode())
    h.update(repr(sorted(decoder_versions().items())).encode())
    for src in code_cells:
        h.update(src.encode() + b"\0")
    for path in inputs:
        h.update(Path(path).name.encode() + b"\0" + Path(path).read_bytes() + b"\0")
    return h.hexdigest()[:16]


def device() -> str:
    """The first JAX device, as ``platform:kind`` (and the processor on the CPU)."""
    d = jax.devices()[0]
    kind = getattr(d, "device_kind", d.platform)
    cpu = platform.processor() or platform.machine()
    return f"{d.platform}:{kind}" + (f" ({cpu})" if d.platform == "cpu" else "")


def record() -> dict:
    """``{"device", "jax", "commit", "source_digest"}``: what every record and benchmark line carries."""
    return {"device": device(), "jax": jax.__version__, "commit": commit(), "source_digest": source_digest()}


def where() -> dict:
    """``{"host", "pid", "device"}``: the machine and process that measured a number (rows record who timed them)."""
    return {"host": socket.gethostname(), "pid": os.getpid(), "device": device()}


def banner() -> str:
    """`record` as one line: ``device ... | jax ... | commit ...``."""
    r = record()
    return f"device {r['device']} | jax {r['jax']} | commit {r['commit']}"
