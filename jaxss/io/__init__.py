"""Small I/O helpers: whole-or-nothing file writes (`atomic`) and where a number came from (`provenance`)."""

from jaxss.io import _atomic as atomic
from jaxss.io import _provenance as provenance

__all__ = ["atomic", "provenance"]
