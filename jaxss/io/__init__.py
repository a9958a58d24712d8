"""Small I/O helpers: whole-or-nothing file writes (`atomic`), where a number came from (`provenance`), and the
base of the project's input errors (`InputError`), the one progress display (`Progress`), and fault injection
for tests (`checkpoint`)."""

from jaxss.io import _atomic as atomic
from jaxss.io import _provenance as provenance
from jaxss.io._errors import InputError
from jaxss.io._faults import checkpoint
from jaxss.io._progress import Progress, samples_progress

__all__ = ["InputError", "Progress", "atomic", "checkpoint", "provenance", "samples_progress"]
