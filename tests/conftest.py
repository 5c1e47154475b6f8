"""Suite-wide settings.

* hypothesis without its per-example deadline (a property test's first example may pay
  for loading or compiling a numba function: 0.4 s was measured on a loaded machine, a
  flaky failure at the default 200 ms). Tests keep their own ``max_examples``.
* Subprocesses (``python -m tiltcli ...`` from a temporary directory) import the same
  tiltcli as this process: its folder goes first on ``PYTHONPATH``. Without it a stale
  non-editable copy in site-packages (left by an earlier ``pip install .``) silently
  shadowed an editable checkout, and the CLI tests flew old code.
"""

import os
from pathlib import Path

from hypothesis import settings

import tiltcli

settings.register_profile("tiltcli", deadline=None)
settings.load_profile("tiltcli")

_HERE = str(Path(tiltcli.__file__).resolve().parents[1])
os.environ["PYTHONPATH"] = os.pathsep.join(
    p for p in (_HERE, os.environ.get("PYTHONPATH", "")) if p
)
