"""tiltcli: tiltrotor mode-transition control analysis (Kirst & Wang)."""

from pathlib import Path as _Path

from tiltcli._numba_cache import configure as _configure_numba_cache

__version__ = "0.1.0"

NUMBA_CACHE = _configure_numba_cache(_Path(__file__).parent)
