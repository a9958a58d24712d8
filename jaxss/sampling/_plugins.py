"""Methods of the researcher's own modules in a fresh process: the modules that ``JAXSS_METHODS`` names, imported.

The ``jaxss`` command and Ray workers import jaxss afresh, so a method registered from a notebook or a script
(`jaxss.sampling.register_method`) is unknown there; naming the module (or ``.py`` file) that registers it in
``JAXSS_METHODS`` gives them the method, as `load_methods` imports it.
"""

from __future__ import annotations

import hashlib

from jaxss.sampling._params import ParamError
from jaxss.sampling._registry import METHODS

_LOADED: dict[str, tuple[str, ...]] = {}  # module or file of JAXSS_METHODS -> the methods it registered


def load_methods(spec: str | None = None) -> tuple[str, ...]:
    """Import the modules that register methods of their own, so a fresh process (the ``jaxss`` command, a Ray
    worker) has them: those named in `spec`, by default the environment variable ``JAXSS_METHODS``.

    Each module (a dotted module name, or a ``.py`` file) is imported once per process; importing it is
    expected to call `register_method`.

    Args:
        spec: comma-separated module names or ``.py`` paths (None: ``$JAXSS_METHODS``; unset: none).

    Returns:
        The names of the methods those modules registered.

    Raises:
        ParamError: a module cannot be imported (named, with the reason; the key is ``JAXSS_METHODS``).
    """
    import importlib
    import importlib.util
    import os
    import sys

    spec = os.environ.get("JAXSS_METHODS", "") if spec is None else spec
    names: list[str] = []
    for item in (s.strip() for s in spec.split(",")):
        if not item:
            continue
        if item not in _LOADED:
            before = set(METHODS)
            try:
                if item.endswith(".py"):
                    name = "jaxss_methods_" + hashlib.sha256(item.encode()).hexdigest()[:8]
                    found = importlib.util.spec_from_file_location(name, item)
                    if found is None or found.loader is None:
                        raise ImportError(f"no Python file at {item}")
                    module = importlib.util.module_from_spec(found)
                    sys.modules[name] = module
                    found.loader.exec_module(module)
                else:
                    importlib.import_module(item)
            except Exception as exc:
                raise ParamError("JAXSS_METHODS", f"cannot import {item!r} ({type(exc).__name__}: {exc})") from None
            _LOADED[item] = tuple(n for n in METHODS if n not in before)
        names += _LOADED[item]
    return tuple(names)


def loaded_methods() -> tuple[str, ...]:
    """The methods registered by the modules `load_methods` imported in this process."""
    return tuple(n for names in _LOADED.values() for n in names)
