"""numba's on-disk cache, asked whether a compiled function has to be compiled (the first
run after a checkout, or after its source changed) or loads in milliseconds. Used to start
compilations early, in parallel, only when there is something to compile. And the one lazy
import of a compiled kernel module (``lazy_module``)."""

from __future__ import annotations

import importlib
import sys


def cache_is_cold(dispatcher) -> bool:
    """No usable cache entry for this @njit(cache=True) function (numba's own index check:
    the entries of its source as it is now)."""
    try:
        return not dispatcher._cache._cache_file._load_index()
    except Exception:  # noqa: BLE001 - numba's internals moved: assume warm (compiled where needed, same code)
        return False


def lazy_module(name: str):
    """A function returning the module ``name``, imported at its first call: a module that
    calls a numba kernel through it does not pull in numba when it is imported (loading a
    scenario or a config needs none). Looked up in sys.modules first: an import statement
    costs a microsecond, and the frames convert twice per control period."""

    def module():
        m = sys.modules.get(name)
        return importlib.import_module(name) if m is None else m

    module.__doc__ = f"{name}, imported at the first call."
    return module
