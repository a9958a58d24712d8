"""Warnings on stderr for status bits: a nonzero status is never only a word in a record."""

from __future__ import annotations

import sys

from jaxss.trace import status_names


def warn_status(what: str, status) -> bool:
    """Print a warning on stderr when a status word (or list of names) has bits set; returns whether it did.

    Args:
        what: what the status belongs to (a path, a run).
        status: a `jaxss.trace.Status` word or its names.
    """
    names = status_names(status) if isinstance(status, int) else list(status or [])
    if names:
        print(
            f"jaxss: warning: {what}: status {', '.join(names)}: some rays were not answered exactly, so the image "
            "may be wrong (see jaxss.trace.Status)",
            file=sys.stderr,
        )
    return bool(names)
