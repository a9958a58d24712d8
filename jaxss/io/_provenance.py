"""Where a number came from: device, JAX version and commit, for every record and benchmark line."""

from __future__ import annotations

import functools
import platform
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


def device() -> str:
    """The first JAX device, as ``platform:kind`` (and the processor on the CPU)."""
    d = jax.devices()[0]
    kind = getattr(d, "device_kind", d.platform)
    cpu = platform.processor() or platform.machine()
    return f"{d.platform}:{kind}" + (f" ({cpu})" if d.platform == "cpu" else "")


def record() -> dict:
    """``{"device", "jax", "commit"}``: what every record and benchmark line carries."""
    return {"device": device(), "jax": jax.__version__, "commit": commit()}


def banner() -> str:
    """`record` as one line: ``device ... | jax ... | commit ...``."""
    r = record()
    return f"device {r['device']} | jax {r['jax']} | commit {r['commit']}"
