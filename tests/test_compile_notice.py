"""Words while it works (issue 13.4): the first run with an empty compile cache says, on
stderr and within a second or two of start, that the flight engine is being compiled; a
run with a warm cache, --help and --quiet say nothing of it."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

NOTICE = "compiling the flight engine once"


def _stderr_within(env: dict[str, str], seconds: float, *args: str) -> str:
    """What the command wrote to stderr in its first ``seconds`` (then it is stopped)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "tiltcli", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        _, err = proc.communicate(timeout=seconds)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    return err


def test_fresh_cache_shows_the_compile_notice_at_once(tmp_path: Path):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")  # an empty compile cache
    # the notice comes before numba's 20-60 s of compiling, after the interpreter, typer
    # and the config load (about 0.3 s here; 5 s leaves room for a busy CI machine)
    err = _stderr_within(env, 5.0, "simulate", "transition", "--out", str(tmp_path / "run"))
    assert NOTICE in err.splitlines()[0]
    assert not (tmp_path / "run").exists()  # stopped while compiling: nothing half-written


def test_the_compile_notice_comes_within_a_second(tmp_path: Path):
    """Issue 13.4's figure: the first line on stderr of a run with an empty compile cache
    (a fresh XDG_CACHE_HOME) is the notice, and it comes within 1 s of the process
    start (interpreter, typer and the cache check; about 0.3 s on a quiet machine)."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "fresh")
    start = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-m", "tiltcli", "simulate", "transition", "--out", str(tmp_path / "r")],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert proc.stderr is not None
        first = proc.stderr.readline()
        elapsed = time.perf_counter() - start
    finally:
        proc.kill()
        proc.communicate()
    assert NOTICE in first, first
    assert elapsed < 1.0, f"the notice came {elapsed:.2f} s after start"


def test_no_notice_with_quiet_or_help(tmp_path: Path):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    for args in (("simulate", "transition", "--help"), ("simulate", "transition", "--quiet")):
        assert NOTICE not in _stderr_within(env, 3.0, *args, "--out", str(tmp_path / "q"))
