"""Words while it works (issue 13.4): the first run with an empty compile cache says, on
stderr, as its first line, that the flight engine is being compiled; a run with a warm
cache, --help and --quiet say nothing of it. How soon the notice comes (issue 13.4: within
1 s) is a figure of ``benchmarks/bench_startup.py``, not a timed test."""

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
    # the notice comes before numba's minutes of compiling, after the interpreter, typer
    # and the config load (about 0.3 s here; 5 s leaves room for a busy CI machine)
    err = _stderr_within(env, 5.0, "simulate", "transition", "--out", str(tmp_path / "run"))
    assert NOTICE in err.splitlines()[0]
    assert not (tmp_path / "run").exists()  # stopped while compiling: nothing half-written


def test_no_notice_with_quiet_or_help(tmp_path: Path):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    for args in (("simulate", "transition", "--help"), ("simulate", "transition", "--quiet")):
        assert NOTICE not in _stderr_within(env, 3.0, *args, "--out", str(tmp_path / "q"))


def _on_a_terminal(env: dict[str, str], seconds: float, *args: str) -> str:
    """What the command wrote to its terminal (a pty: stdout and stderr) in its first
    ``seconds``, or until it ended."""
    import pty
    import select

    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-m", "tiltcli", *args], stdout=slave, stderr=slave, env=env
    )
    os.close(slave)
    chunks: list[bytes] = []
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            ready, _, _ = select.select([master], [], [], 0.1)
            if ready:
                try:
                    data = os.read(master, 4096)
                except OSError:  # the command ended: its side of the pty is closed
                    break
                if not data:
                    break
                chunks.append(data)
            elif proc.poll() is not None:
                break
    finally:
        proc.kill()
        proc.wait()
        os.close(master)
    return b"".join(chunks).decode("utf-8", "replace")


def test_on_a_terminal_a_spinner_counts_the_seconds(tmp_path: Path):
    """On a terminal the notice is followed by a spinner with the seconds so far."""
    import re

    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "fresh")
    text = _on_a_terminal(env, 4.0, "simulate", "transition", "--out", str(tmp_path / "r"))
    assert NOTICE in text
    assert re.search(r"\r[|/\\-] +\d+ s", text), repr(text[-300:])


def test_the_first_output_stops_the_spinner_and_clears_its_line(tmp_path: Path):
    """A refusal right after the notice: the spinner's line is cleared before the error
    line, and nothing of the spinner comes after it."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "fresh")
    args = ("simulate", "transition", "--set", "aircraft.mass_kg=-1", "--out", str(tmp_path / "r"))
    text = _on_a_terminal(env, 20.0, *args)
    assert NOTICE in text and "error: aircraft.mass_kg" in text, repr(text)
    after = text[text.index("error: aircraft.mass_kg") :]
    assert "\r|" not in after and "\r/" not in after and " s\r" not in after
    assert text[: text.index("error: aircraft.mass_kg")].endswith("\r\x1b[K")


def test_the_estimate_follows_the_machines_load(monkeypatch):
    """A compile gets about cores / (load + 1) of a core: on an idle machine the notice
    gives the CPU time alone, on a busy one what it becomes (528 s wall were measured for
    the flight engine's 123 s of CPU at load 5 on two cores: the estimate says 6 min or
    more, never less than the CPU time)."""
    import os

    from tiltcli.cli.main import compile_estimate

    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    monkeypatch.setattr(os, "getloadavg", lambda: (0.2, 0.2, 0.2))
    assert compile_estimate(125.0) == "about 2 min of CPU"
    monkeypatch.setattr(os, "getloadavg", lambda: (5.0, 5.0, 5.0))
    assert compile_estimate(125.0) == "about 2 min of CPU (2 cores at load 5.0: 6 min or more)"
    assert compile_estimate(30.0) == "about 30 s of CPU (2 cores at load 5.0: 2 min or more)"
