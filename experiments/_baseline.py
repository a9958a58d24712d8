"""An earlier commit's `jaxss`, importable beside the current one, so a benchmark can time both in one process.

`baseline(commit)` extracts the `jaxss/` tree of `commit` (`git archive`) into a temporary folder as the package
`jaxss_base` (or `name`; every `import jaxss...` / `from jaxss...` in it rewritten to that name), puts that folder
on `sys.path` and imports it; several commits can be imported side by side under different names. The packages
share nothing but JAX itself: their compiled programs, caches and registries are separate, so their frames can be
timed interleaved (`jaxss.study.interleaved`).
"""

from __future__ import annotations

import importlib
import io
import re
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

NAME = "jaxss_base"
ROOT = Path(__file__).resolve().parents[1]
_IMPORT = re.compile(r"(?m)^(\s*)(from|import)\s+jaxss(?=[\s.])")
_DOTTED = re.compile(r"(?<![\w.])jaxss\.(?=[a-z_])")  # jaxss.trace.x in code (not JAXSS_ or jaxss-named files)


def resolve(commit: str) -> str:
    """The full hash of `commit` in this repository.

    Raises:
        ValueError: `commit` names no commit here.
    """
    r = subprocess.run(
        ["git", "rev-parse", "--verify", f"{commit}^{{commit}}"], cwd=ROOT, capture_output=True, text=True
    )
    if r.returncode:
        raise ValueError(f"--baseline {commit!r}: not a commit of {ROOT} ({r.stderr.strip()})")
    return r.stdout.strip()


def baseline(commit: str, name: str = NAME):
    """Import `commit`'s `jaxss` as the module `name` (see the module doc); returns (module, full hash)."""
    full = resolve(commit)
    if name in sys.modules:
        raise RuntimeError(f"{name} is already imported in this process")
    data = subprocess.run(["git", "archive", full, "jaxss"], cwd=ROOT, capture_output=True, check=True).stdout
    dest = Path(tempfile.mkdtemp(prefix="jaxss-base-"))
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(dest, filter="data")
    (dest / "jaxss").rename(dest / name)
    for py in (dest / name).rglob("*.py"):
        src = py.read_text()
        src = _IMPORT.sub(lambda m: f"{m.group(1)}{m.group(2)} {name}", src)
        py.write_text(_DOTTED.sub(f"{name}.", src))
    sys.path.insert(0, str(dest))
    return importlib.import_module(name), full
