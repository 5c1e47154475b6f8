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

(Measured before the engine shared its sines and density between the law and the RK4
stages, which took it from 4.0 to 3.0-3.1 ms a run on one core: ``bench_engine.py``.)

numba's on-disk cache does not notice edits in the functions a cached function calls or
inlines; :mod:`tiltcli._runtime.cache` keys the cache directory by a hash of all sources.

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

Deferred compilation (:class:`Deferred`): importing tiltcli does not import numba
(``import numba`` alone is 0.15-0.2 s of a 0.5 s run). :func:`hot` and :func:`njit` return
a :class:`Deferred` that keeps the Python function; the first call of any of them, or any
attribute read (``.py_func``, ``.signatures``), runs :func:`activate`: numba is imported,
every deferred function becomes its numba dispatcher, and every tiltcli module's global
that held a :class:`Deferred` (or :data:`prange`) is rebound to the dispatcher (numba
resolves a compiled function's callees from its module's globals when it compiles, so it
only ever sees dispatchers). A single flight that the ahead-of-time engine flies
(:mod:`tiltcli.sim.aot`) never activates numba at all.
"""

from __future__ import annotations

import functools
import os
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any, TypeVar

import numpy as np

from tiltcli._runtime import exports as _aot_exports

F = TypeVar("F", bound=Callable[..., Any])

_DEFERRED: list[Deferred] = []
_ACTIVE: list[Any] = []  # [numba] once activated

_UNRESOLVED = object()
_AOT_MODULE: list[ModuleType | None] = []
_AOT_LOCK = threading.RLock()


class Deferred:
    """A function to be compiled by numba with ``options``, compiled (and numba imported)
    on first use; until then only the Python function is held."""

    def __init__(self, fn: Callable[..., Any], options: dict[str, Any]) -> None:
        self.__dict__["_fn"] = fn
        self.__dict__["_options"] = options
        self.__dict__["_dispatcher"] = None
        self.__dict__["_route"] = _UNRESOLVED
        functools.update_wrapper(self, fn)

    @property
    def dispatcher(self) -> Any:
        """The numba dispatcher (numba imported and every deferred function made one)."""
        if self.__dict__["_dispatcher"] is None:
            activate()
        return self.__dict__["_dispatcher"]

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        dispatcher = self.__dict__["_dispatcher"]
        if dispatcher is None:  # numba not imported yet: the ahead-of-time export, if any
            route = self.__dict__["_route"]
            if route is _UNRESOLVED:
                route = self.__dict__["_route"] = _aot_route(self.__dict__["_fn"])
            if route is not None and not kwargs:
                flat = flatten(args, route[1])
                if flat is not None:
                    return route[0](*flat)
            dispatcher = self.dispatcher
        return dispatcher(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.dispatcher, name)

    def __repr__(self) -> str:
        return f"Deferred({self.__dict__['_fn'].__qualname__}, {self.__dict__['_options']})"


def _aot_route(fn: Callable[..., Any]) -> tuple[Callable[..., Any], Any] | None:
    """What answers a call of ``fn`` before numba is imported: its ahead-of-time export
    and argument kinds (:mod:`tiltcli._runtime.exports`), its own Python body for a function
    that only allocates, or nothing (None)."""
    key = (fn.__module__, fn.__name__)
    if key in _aot_exports.PYTHON_UNTIL_NUMBA:
        return fn, None
    export = _aot_exports.EXPORTS.get(key)
    if export is None:
        return None
    module = aot_module()
    compiled = getattr(module, fn.__name__, None) if module is not None else None
    return None if compiled is None else (compiled, export[0])


def flatten(args: tuple[Any, ...], kinds: Any) -> list[Any] | None:
    """``args`` with every named tuple flattened into its fields, if they are what the
    export was compiled for (numbers; arrays of the type, dimension and C layout); None
    otherwise. ``kinds`` None: any arguments (a Python body)."""
    if kinds is None:
        return list(args)
    if len(args) != len(kinds):
        return None
    flat: list[Any] = []
    for a, kind in zip(args, kinds, strict=True):
        if isinstance(kind, tuple):
            fields = flatten(tuple(a), kind[1:]) if isinstance(a, tuple) else None
            if fields is None:
                return None
            flat.extend(fields)
        elif _fits(a, kind):
            flat.append(a)
        else:
            return None
    return flat


_SCALARS: dict[str, tuple[type, ...]] = {
    "f8": (float, int, np.floating, np.integer),
    "i8": (int, np.integer),
    "b1": (bool, np.bool_),
}
_DTYPES = {"f8": np.dtype(np.float64), "i8": np.dtype(np.int64), "c16": np.dtype(np.complex128)}


def _fits(a: Any, kind: str) -> bool:
    """Whether ``a`` is what an argument of ``kind`` was compiled for."""
    if kind in _SCALARS:
        return isinstance(a, _SCALARS[kind])
    dtype = _DTYPES[kind.split("[", 1)[0]]
    return (
        isinstance(a, np.ndarray)
        and a.dtype == dtype
        and a.ndim == kind.count(",") + 1
        and bool(a.flags.c_contiguous)
    )


def aot_module(build: bool = True) -> ModuleType | None:
    """The ahead-of-time compiled extension of this source version and CPU, imported once
    per process; built first (:func:`tiltcli._runtime.aot_build.build_or_note`) when it is missing,
    has not failed before and ``build`` is true. None when switched off
    (``TILTCLI_AOT=0``), with no cache directory, or when it is not (or cannot be) built."""
    if os.environ.get("TILTCLI_AOT", "1") == "0":
        return None
    with _AOT_LOCK:
        if not _AOT_MODULE or (_AOT_MODULE[0] is None and build):
            _AOT_MODULE[:] = [_load_or_build(build)]
        return _AOT_MODULE[0]


def _load_or_build(build: bool) -> ModuleType | None:
    from tiltcli._runtime import cache as _numba_cache

    path = _numba_cache.aot_path()
    if path is None or os.environ.get("TILTCLI_AOT", "1") == "0":
        return None
    if build and not path.exists() and not _numba_cache.aot_failure_note(path).exists():
        from tiltcli._runtime import aot_build  # compiles what the export table names

        aot_build.build_or_note(path, activate)
    try:
        return import_extension(path) if path.exists() else None
    except ImportError:
        return None


def forget_aot() -> None:
    """Forget the imported ahead-of-time extension (it is looked for again on next use)."""
    _AOT_MODULE.clear()


def import_extension(path: Path) -> ModuleType:
    """Import the compiled extension module file ``path`` (its name: the file's stem)."""
    import importlib.machinery
    import importlib.util

    name = path.name.split(".", 1)[0]
    loader = importlib.machinery.ExtensionFileLoader(name, str(path))
    spec = importlib.util.spec_from_file_location(name, path, loader=loader)
    if spec is None:
        raise ImportError(f"cannot import {path}")
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


class _Prange:
    """Stands for ``numba.prange`` until :func:`activate` rebinds it (``range`` in Python)."""

    def __call__(self, *args: int) -> range:
        activate()
        return range(*args)


prange: Any = _Prange()


def active() -> bool:
    """Whether numba has been imported and the deferred functions made dispatchers."""
    return bool(_ACTIVE)


def activate() -> Any:
    """Import numba, make every deferred function its dispatcher and rebind the tiltcli
    modules' globals to them (idempotent). Returns the numba module."""
    if _ACTIVE:
        return _ACTIVE[0]
    from tiltcli._runtime import cache

    cache.cache_dir()  # numba's cache directory, chosen before numba reads it
    import numba

    light_cache_loads()
    for d in _DEFERRED:
        d.__dict__["_dispatcher"] = numba.njit(**d.__dict__["_options"])(d.__dict__["_fn"])
    _ACTIVE.append(numba)
    _rebind(numba)
    return numba


def _rebind(numba: Any) -> None:
    """Replace every :class:`Deferred` and :data:`prange` in tiltcli's loaded modules."""
    for name, module in list(sys.modules.items()):
        if module is None or not (name == "tiltcli" or name.startswith("tiltcli.")):
            continue
        namespace = vars(module)
        for key, value in list(namespace.items()):
            if isinstance(value, Deferred):
                namespace[key] = value.__dict__["_dispatcher"]
            elif isinstance(value, _Prange):
                namespace[key] = numba.prange


def _deferred(fn: Callable[..., Any], options: dict[str, Any]) -> Any:
    if _ACTIVE:  # numba already imported: a dispatcher at once
        return _ACTIVE[0].njit(**options)(fn)
    d = Deferred(fn, options)
    _DEFERRED.append(d)
    return d


def njit(fn: F | None = None, **options: Any) -> Any:
    """``numba.njit`` deferred (:class:`Deferred`): ``@njit`` or ``@njit(cache=True, ...)``."""
    if fn is None:
        return lambda f: _deferred(f, options)
    return _deferred(fn, options)


def hot(fn: F | None = None, *, inline: bool = False) -> Any:
    """``numba.njit(cache=True)`` for the allocation-free hot path (no runtime reference
    counting; optionally inlined at every call site), deferred (:class:`Deferred`)."""
    options: dict[str, Any] = {"cache": True, "_nrt": False}
    if inline:
        options["inline"] = "always"
    return njit(fn, **options) if fn is not None else njit(**options)


def _light_load_overload(self: Any, sig: Any, target_context: Any) -> Any:
    """``numba.core.caching.Cache.load_overload`` without the context refresh (the runtime
    initialised instead); numba's own on any error."""
    from numba.core.runtime import rtsys

    try:
        rtsys.initialize(target_context)
        with self._guard_against_spurious_io_errors():
            return self._load_overload(sig, target_context)
    except Exception:
        return _NUMBA_LOAD[0](self, sig, target_context)


_NUMBA_LOAD: list[Any] = []


def light_cache_loads() -> bool:
    """Install :func:`_light_load_overload` (once); False when this numba's cache does not
    have the methods it relies on (numba's own loading is then kept)."""
    from numba.core import caching

    cache = caching.Cache
    if cache.load_overload is _light_load_overload:
        return True
    needed = ("_load_overload", "_guard_against_spurious_io_errors")
    if not all(hasattr(cache, name) for name in needed):
        return False
    _NUMBA_LOAD.append(cache.load_overload)
    cache.load_overload = _light_load_overload  # type: ignore[method-assign]
    return True
