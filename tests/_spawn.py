"""Spawning ``python -m tiltcli`` (or ``python -c``) from a test, on this checkout's tiltcli.

One place for the subprocess details the CLI tests and ``hostile_probes.py`` share: the
checkout first on ``PYTHONPATH``, text output captured, a timeout.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "COLUMNS": "200"}


def command(args: Sequence[str], code: str | None = None) -> list[str]:
    """``python -m tiltcli ARGS``, or ``python -c CODE``."""
    return (
        [sys.executable, "-c", code]
        if code is not None
        else [sys.executable, "-m", "tiltcli", *args]
    )


def run(
    args: Sequence[str] = (),
    cwd: Path | None = None,
    timeout: float = 300,
    *,
    code: str | None = None,
    **kw: Any,
) -> subprocess.CompletedProcess[str]:
    """Run the CLI (or ``python -c code``) to its end, output captured as text."""
    kw.setdefault("env", ENV)
    return subprocess.run(
        command(args, code), cwd=cwd, capture_output=True, text=True, timeout=timeout, **kw
    )


def start(args: Sequence[str], cwd: Path | None = None, **kw: Any) -> subprocess.Popen[str]:
    """Start the CLI, its stdout and stderr piped as text unless ``kw`` says otherwise (to
    signal it, then communicate)."""
    kw = {"env": ENV, "stdout": subprocess.PIPE, "stderr": subprocess.PIPE, **kw}
    return subprocess.Popen(command(args), cwd=cwd, text=True, **kw)


def stop_after(monkeypatch: Any, chunks: int, error: BaseException | None = None) -> None:
    """``campaign.fly_chunk`` flies ``chunks`` chunks, then raises ``error`` (default
    KeyboardInterrupt: a Ctrl-C between two chunks)."""
    from tiltcli.sim import campaign as C

    real, calls = C.fly_chunk, []

    def fly(spec: Any, indices: Any) -> Any:
        calls.append(1)
        if len(calls) > chunks:
            raise error if error is not None else KeyboardInterrupt
        return real(spec, indices)

    monkeypatch.setattr(C, "fly_chunk", fly)
