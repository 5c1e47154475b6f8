"""How the per-sample hot path is compiled (one place, with the reason).

Every function the engine calls once or more per control sample (the equations of
motion, the aerodynamics, the control law, the allocation, the recorder) is decorated
with :func:`hot`. They never allocate, so they are compiled without numba's reference
counting (``_nrt=False``): with it on, numba increments and decrements an atomic counter
for each array argument of each call (about a hundred per control sample here), and with
two threads flying runs that share the parameter and gain tables, the counter's cache
line moves between the cores on every one of them. Measured on this project's 2-core
machine (``benchmarks/bench_engine.py``): 5.1 -> 3.9 ms per 60 s run on one core and
2.8 -> 2.0 ms per run on two. ``inline=True`` (numba IR inlining) is used only where a
function is called several times per sample from one place (``aero_forces``,
``derivatives_into``): it removes the call and lets LLVM share work, at the price of a
longer first compilation, so it is not used everywhere (inlining the whole law into the
engine took the first compile from 15 s to over 2 minutes for another 10 %).

numba's on-disk cache does not notice edits in the functions a cached function calls or
inlines: after editing physics or controllers, delete ``__pycache__/*.nbi`` and ``*.nbc``.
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
