"""numba's on-disk cache, asked whether a compiled function has to be compiled (the first
run after a checkout, or after its source changed) or loads in milliseconds. Used to start
compilations early, in parallel, only when there is something to compile."""

from __future__ import annotations


def cache_is_cold(dispatcher) -> bool:
    """No usable cache entry for this @njit(cache=True) function (numba's own index check:
    the entries of its source as it is now)."""
    try:
        return not dispatcher._cache._cache_file._load_index()
    except Exception:  # noqa: BLE001 - numba's internals moved: assume warm (compiled where needed, same code)
        return False
