"""Small I/O helpers: whole-or-nothing file writes (`atomic`), where a number came from (`provenance`), and the
base of the project's input errors (`InputError`), and fault injection for tests (`checkpoint`)."""

from jaxss.io import _atomic as atomic
from jaxss.io import _provenance as provenance
from jaxss.io._errors import InputError
from jaxss.io._faults import checkpoint

__all__ = ["InputError", "atomic", "checkpoint", "provenance"]
