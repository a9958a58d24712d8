"""The command line's own input error."""

from __future__ import annotations

from jaxss.io import InputError


class UsageError(InputError):
    """A command-line option or argument is wrong; the message starts with the option or the file."""
