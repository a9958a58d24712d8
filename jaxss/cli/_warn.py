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
        why = []
        if any(n != "stream_limit" for n in names):
            why.append("some rays were not answered exactly, so the image may be wrong")
        if "stream_limit" in names:
            why.append(
                "the ray tree dropped the lighter branch of some glass splits beyond its streams, so some light "
                "is missing (references trace the whole tree)"
            )
        print(
            f"jaxss: warning: {what}: status {', '.join(names)}: {'; '.join(why)} (see jaxss.trace.Status)",
            file=sys.stderr,
        )
    return bool(names)
