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
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from numba import njit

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
