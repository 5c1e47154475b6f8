"""Building the ahead-of-time compiled extension: the engine and the exports that the
export table :mod:`tiltcli._runtime.exports` declares, compiled by ``numba.pycc``.

The table names each compiled function by module and name (data), and this module
imports them by name when it builds: the runtime room holds no static import of the
layers it compiles (the layers import the room, never the other way), and the layer
test needs no exception for it. What it builds is the engine
(:func:`tiltcli.sim.aot.fly_batch`) and the functions commands call one value at a time
(see the table); :mod:`tiltcli._runtime.jit` loads the result.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import sys
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

from tiltcli._runtime import cache as _numba_cache
from tiltcli._runtime import exports as X


def flat_wrapper(target: Any, kinds: tuple[Any, ...]) -> Any:
    """A Python function of the flattened arguments of ``kinds`` that rebuilds the named
    tuples and calls ``target`` (what ``numba.pycc`` exports: numbers and arrays only)."""
    params: list[str] = []
    namespace: dict[str, Any] = {"_target": target}

    def rebuilt(kind: Any) -> str:
        if isinstance(kind, tuple):
            module_name, class_name = kind[0].split(":")
            alias = f"_{class_name}"
            namespace[alias] = getattr(importlib.import_module(module_name), class_name)
            return f"{alias}({', '.join(rebuilt(k) for k in kind[1:])})"
        params.append(f"a{len(params)}")
        return params[-1]

    call = ", ".join(rebuilt(k) for k in kinds)
    exec(f"def flat({', '.join(params)}):\n    return _target({call})\n", namespace)
    return namespace["flat"]


def build(path: Path, activate: Callable[[], Any]) -> None:
    """Compile the engine and the exports of :mod:`tiltcli._runtime.exports` with
    ``numba.pycc`` into the extension ``path``: written in a temporary directory beside
    it, then moved into place whole. Everything pycc makes goes into that directory (its
    build files, and the probe file its compiler check leaves behind in numba 0.68)."""
    activate()  # the engine's callees must be numba dispatchers, not Deferred
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # pycc's deprecation notice
        from numba.pycc import CC

    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=".build-") as tmp:
        saved, tempfile.tempdir = tempfile.tempdir, tmp
        try:
            output = _compile(CC(path.name.split(".", 1)[0]), tmp)
        finally:
            tempfile.tempdir = saved
        os.replace(output, path)


def _compile(cc: Any, out_dir: str) -> Path:
    """Export the engine and :data:`tiltcli._runtime.exports.EXPORTS` on ``cc`` and compile
    them into ``out_dir``; returns the extension file made."""
    cc.output_dir = out_dir
    cc.target_cpu = "host"  # as numba's JIT compiles: the same code, the same bits
    cc.verbose = False
    (engine_module, engine_name), engine_kinds = X.ENGINE
    engine = getattr(importlib.import_module(engine_module), engine_name)
    cc.export(engine_name, X.signature(engine_kinds, "void"))(engine)
    for (module_name, name), (kinds, result) in X.EXPORTS.items():
        fn = getattr(importlib.import_module(module_name), name)
        cc.export(name, X.signature(kinds, result))(flat_wrapper(fn, kinds))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cc.compile()
    return Path(out_dir) / cc.output_file


def build_or_note(path: Path, activate: Callable[[], Any]) -> None:
    """:func:`build` ``path``; on failure (no C compiler, no setuptools) keep the reason in
    its failure note instead (:func:`tiltcli._runtime.cache.aot_failure_note`), so that it
    is not tried again for this source version, and say so once on stderr."""
    try:
        build(path, activate)
    except Exception as exc:  # the JIT engine flies instead
        note = _numba_cache.aot_failure_note(path)
        reason = f"{type(exc).__name__}: {exc}".splitlines()[0][:200]
        with contextlib.suppress(OSError):
            note.write_text(f"{type(exc).__name__}: {exc}\n")
        sys.stderr.write(
            f"tiltcli: the ahead-of-time engine could not be built ({reason}); numba's JIT "
            f"engine flies instead, about 0.3 s slower to start (said once: {note})\n"
        )
