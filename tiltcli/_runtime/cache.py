"""Where numba keeps tiltcli's compiled code: one directory per version of the sources.

numba's on-disk cache checks only the file that defines a function: a compiled engine
that calls (or inlines) the aerodynamics stays in use after ``aero.py`` is edited, and
silently flies the old physics. So the cache lives under a directory named by a hash of
the sources compiled code is made of (:data:`COMPILED`: every module with numba code or
constants that numba freezes into it): any edit there starts a fresh cache, and a fresh
clone compiles once (about 20 s) and reuses it afterwards; edits to the CLI, the outputs
or the config schema do not. The four most recently used directories are kept.
``NUMBA_CACHE_DIR`` set by the user wins. Nothing happens at import: the directory is
chosen (and older ones pruned) on first use, by :func:`cache_dir`, before numba is
imported or an ahead-of-time engine is looked for.

Other caches of derived results (the trims, :mod:`tiltcli.physics.trim`) live in a
sub-directory of the same directory (:func:`side_cache_dir`), so they are pruned with it;
their keys carry :func:`package_hash` too, for a user's ``NUMBA_CACHE_DIR``, which is
not per source version.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
from pathlib import Path

KEEP = 4
#: the largest batch flown by the (serial) ahead-of-time engine, :mod:`tiltcli.sim.aot`
AOT_MAX_RUNS = 8
COMPILED = ("config", "physics", "controllers", "sim", "estimation", "_runtime")
PACKAGE_DIR = Path(__file__).resolve().parents[1]

_hashes: dict[Path, str] = {}


def source_hash(package_dir: Path) -> str:
    """SHA-256 over the relative paths and contents of the :data:`COMPILED` ``*.py``
    files of the package."""
    h = hashlib.sha256()
    files = [
        p for p in package_dir.rglob("*.py") if p.relative_to(package_dir).parts[0] in COMPILED
    ]
    for path in sorted(files):
        h.update(path.relative_to(package_dir).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def package_hash(package_dir: Path = PACKAGE_DIR) -> str:
    """:func:`source_hash` of ``package_dir`` (tiltcli itself by default), computed once
    per process."""
    if package_dir not in _hashes:
        _hashes[package_dir] = source_hash(package_dir)
    return _hashes[package_dir]


_CONFIGURED: list[Path | None] = []


def cache_dir() -> Path | None:
    """tiltcli's compile cache directory of this source version, chosen on first use
    (:func:`configure`, once per process: importing tiltcli neither sets
    ``NUMBA_CACHE_DIR`` nor prunes anything); None when the user's ``NUMBA_CACHE_DIR``
    is in charge or no directory can be made."""
    if not _CONFIGURED:
        _CONFIGURED.append(configure(PACKAGE_DIR))
    return _CONFIGURED[0]


def side_cache_dir(kind: str) -> Path | None:
    """Directory ``<numba cache>/tiltcli-<kind>`` for another cache of derived results
    (created on demand by the writer), next to the compiled code: tiltcli's per-source
    directory, or the user's ``NUMBA_CACHE_DIR``; None when there is neither."""
    cache_dir()
    root = os.environ.get("NUMBA_CACHE_DIR")
    if not root:
        return None
    return Path(root) / f"tiltcli-{kind}"


def cache_base() -> Path:
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "tiltcli"


def cpu_key() -> str:
    """A short hash naming this CPU (model and instruction-set flags): compiled code built
    for "host" must not be loaded on another CPU sharing the cache directory."""
    import platform

    text = f"{platform.machine()} {platform.processor()}"
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as info:
            for line in info:
                if line.startswith(("model name", "flags", "Features", "cpu model")):
                    text += line
                if line.strip() == "":  # the first processor is enough
                    break
    except OSError:
        pass
    return hashlib.sha256(text.encode()).hexdigest()[:8]


def aot_path() -> Path | None:
    """The ahead-of-time compiled engine of this source version, CPU and numpy
    (:mod:`tiltcli.sim.aot`) in the compile cache; None when there is no cache directory."""
    import importlib.machinery

    import numpy

    directory = side_cache_dir("aot")
    if directory is None:
        return None
    numpy_tag = "".join(c if c.isalnum() else "_" for c in numpy.__version__)
    name = f"tiltcli_engine_{package_hash()}_{cpu_key()}_np{numpy_tag}"
    return directory / (name + importlib.machinery.EXTENSION_SUFFIXES[0])


def aot_failure_note(path: Path) -> Path:
    """Where the reason the ahead-of-time engine ``path`` could not be built is kept."""
    return path.with_name(path.name.split(".", 1)[0] + ".failed")


def engine_cached(
    cache_dir: Path | None, jit: bool = False, estimator: bool = False
) -> bool | None:
    """Whether the engine a command flies is already compiled in ``cache_dir``: the
    ahead-of-time engine of a single flight (:func:`aot_path`; when it cannot be built or
    is switched off, the JIT one instead), with ``jit`` numba's parallel engine, with
    ``estimator`` the compiled estimator's engine (their index files); None when tiltcli
    does not manage the cache (``NUMBA_CACHE_DIR`` set)."""
    if cache_dir is None:
        return None
    if estimator:
        return any(cache_dir.rglob("estimator_engine.run_estimated_batch-*.nbi"))
    if not jit and os.environ.get("TILTCLI_AOT", "1") != "0":
        aot = aot_path()
        if aot is not None and aot.exists():
            return True
        if aot is None or not aot_failure_note(aot).exists():
            return False
    return any(cache_dir.rglob("engine.run_batch-*.nbi"))


def configure(package_dir: Path) -> Path | None:
    """Point numba at this source version's cache directory (before anything compiles).
    Returns the directory, or None when the user chose one or none can be created."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    try:
        base = cache_base()
        digest = _hashes[package_dir] = source_hash(package_dir)
        target = base / f"numba-{digest}"
        target.mkdir(parents=True, exist_ok=True)
        os.utime(target)  # most recently used
        old = sorted(
            (d for d in base.glob("numba-*") if d.is_dir() and d != target),
            key=lambda d: d.stat().st_mtime,
            reverse=True,
        )
        for stale in old[KEEP - 1 :]:
            shutil.rmtree(stale, ignore_errors=True)
    except OSError:
        return None  # read-only home: numba's own default (next to the sources)
    os.environ["NUMBA_CACHE_DIR"] = str(target)
    config = sys.modules.get("numba.core.config")
    if config is not None:  # numba imported before tiltcli: its config is already read
        config.CACHE_DIR = str(target)  # type: ignore[attr-defined]
    return target
