"""Fault injection: a process that kills itself at a named point, for tests that a killed sweep loses nothing.

``JAXSS_KILL_AT="point:n"`` makes the n-th pass of this process through `checkpoint("point")` send itself
SIGKILL (no handler runs, no file is closed: what a crash or an out-of-memory kill does). Unset, a checkpoint
costs one dictionary lookup. The points: ``run`` (a sweep's run rendered, nothing of it written), ``write`` (an
atomic write's temporary file written, not yet renamed), ``row`` (a run's image written, its row not yet) and
``retime`` (a retiming's frames measured, ``timings.json`` not yet written).
"""

from __future__ import annotations

import os
import signal

VARIABLE = "JAXSS_KILL_AT"
_passes: dict[str, int] = {}


def checkpoint(point: str) -> None:
    """Kill this process with SIGKILL if ``JAXSS_KILL_AT`` names `point` and this is its n-th pass."""
    spec = os.environ.get(VARIABLE)
    if not spec:
        return
    name, _, n = spec.partition(":")
    if name != point:
        return
    _passes[point] = _passes.get(point, 0) + 1
    if _passes[point] == int(n or 1):
        os.kill(os.getpid(), signal.SIGKILL)
