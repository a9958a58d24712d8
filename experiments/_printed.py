"""What a benchmark script prints, kept for a file too: the scripts' ``--out FILE`` (files the README includes)."""

from __future__ import annotations

import contextlib
import io
import sys

from jaxss.io import atomic


class _Tee(io.StringIO):
    """A text stream that passes everything on to `out` and keeps a copy."""

    def __init__(self, out):
        super().__init__()
        self._out = out

    def write(self, s: str) -> int:
        self._out.write(s)
        return super().write(s)

    def flush(self):
        self._out.flush()


@contextlib.contextmanager
def printed_to(path):
    """Within it, standard output is printed as before and kept; on leaving, it is written to `path` whole, to a
    temporary name then renamed (`jaxss.io.atomic`). Nothing is kept or written when `path` is None, and nothing is
    written when the body raises (a file from an earlier run stays as it was)."""
    if path is None:
        yield
        return
    tee = _Tee(sys.stdout)
    with contextlib.redirect_stdout(tee):
        yield
    atomic.write_text(path, tee.getvalue())
