"""How the per-sample hot path is compiled (one place, with the reason).

Every function the engine calls once or more per control sample (the equations of
motion, the aerodynamics, the control law, the allocation, the recorder) is decorated
with :func:`hot`. They never allocate, so they are compiled without numba's reference
counting (``_nrt=False``): with it on, numba increments and decrements an atomic counter
for each array argument of each call (about a hundred per control sample here), and with
two threads flying runs that share the parameter and gain tables, the counter's cache
line moves between the cores on every one of them. ``inline=True`` (numba IR inlining)
is used only where a function is called several times per sample (``aero_forces``,
``derivatives_into``): it removes the calls' argument passing, at the price of a longer
first compilation, so it is not used everywhere. Measured on this project's 2-core
machine, one 60 s conversion per run, compile excluded:

    compiled as                           1 core     2 cores    first compile
                                          [ms/run]   [ms/run]   [s]
    njit with reference counting (before) 5.1-5.6    2.6-2.8    15
    no reference counting                 3.9        2.0-2.1    16
    + aero_forces, derivatives inlined    3.5-3.7    1.8-1.9    16-20  (shipped)
    everything inlined into the engine    3.1-3.2    1.6        140

numba's on-disk cache does not notice edits in the functions a cached function calls or
inlines; :mod:`tiltcli._numba_cache` keys the cache directory by a hash of all sources.

Loading from that cache (:func:`light_cache_loads`): before it reads a cached function,
numba "refreshes" its compiler context, importing and registering every lowering and
typing implementation it has (about 60 modules, numpy's, linalg's, the typed containers',
the random generators'), which a compiled function read from disk does not use: it only
needs the runtime (reference counting, allocation) linked. That refresh was the largest
single cost of a cached ``tiltcli simulate transition`` (measured on this project's
2-core machine: 0.32 s of 2.1 s profiled at load average 2-3, 1.5 s at load 5; the
process's CPU time went from 1.45 to 1.1 s without it, at load 7, the same bytes
written). So a cached load here initialises only the runtime; a
load that fails for any reason falls back to numba's own (full refresh, then load), and
any compilation still refreshes first (numba's compiler does so itself).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from numba import njit
from numba.core import caching

F = TypeVar("F", bound=Callable[..., Any])


def hot(fn: F | None = None, *, inline: bool = False) -> Any:
    """``numba.njit(cache=True)`` for the allocation-free hot path (no runtime reference
    counting; optionally inlined at every call site)."""
    options: dict[str, Any] = {"cache": True, "_nrt": False}
    if inline:
        options["inline"] = "always"
    if fn is None:
        return njit(**options)
    return njit(**options)(fn)


def _light_load_overload(self: Any, sig: Any, target_context: Any) -> Any:
    """``numba.core.caching.Cache.load_overload`` without the context refresh (the runtime
    initialised instead); numba's own on any error."""
    from numba.core.runtime import rtsys

    try:
        rtsys.initialize(target_context)
        with self._guard_against_spurious_io_errors():
            return self._load_overload(sig, target_context)
    except Exception:
        return _numba_load_overload(self, sig, target_context)


_numba_load_overload = caching.Cache.load_overload


def light_cache_loads() -> bool:
    """Install :func:`_light_load_overload` (once); False when this numba's cache does not
    have the methods it relies on (numba's own loading is then kept)."""
    cache = caching.Cache
    if cache.load_overload is _light_load_overload:
        return True
    needed = ("_load_overload", "_guard_against_spurious_io_errors")
    if not all(hasattr(cache, name) for name in needed):
        return False
    cache.load_overload = _light_load_overload  # type: ignore[method-assign]
    return True


light_cache_loads()
