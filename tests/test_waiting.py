"""The status line of a silent command (tiltcli/cli/waiting.py, issue 32): what it says a
stack is doing, and that on a terminal it appears after the silence, then is erased."""

from __future__ import annotations

import os
import pty
import select
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

from tiltcli.cli import waiting

ROOT = Path(__file__).resolve().parents[1]


def frame_in(path: Path, name: str, inner, **local):
    """Call ``inner()`` from a function ``name`` whose code claims to live at ``path``
    (what the watchdog reads from a stack), with ``local`` as its local variables."""
    args = ", ".join(["inner", *local])
    namespace: dict = {}
    exec(compile(f"def {name}({args}):\n    return inner()\n", str(path), "exec"), namespace)
    return namespace[name](inner, **local)


def here():
    return waiting.describe(sys._getframe(1))


def test_a_trim_solve_is_named():
    got = frame_in(waiting.PACKAGE / "physics" / "trim.py", "cached", here)
    assert got == "solving trim points (once; cached on disk after)"


def test_the_innermost_known_place_wins_and_unknown_tiltcli_code_is_named():
    def in_corridor():
        return frame_in(waiting.PACKAGE / "physics" / "trim.py", "cached", here)

    assert frame_in(waiting.PACKAGE / "physics" / "corridor.py", "f", in_corridor).startswith(
        "solving trim points"
    )
    got = frame_in(waiting.PACKAGE / "sim" / "tunecheck.py", "mode_states", here)
    assert got == "working in sim.tunecheck.mode_states"
    # the command layer and code outside tiltcli say nothing of their own
    assert frame_in(waiting.PACKAGE / "cli" / "gust.py", "gust", here) is None


def test_a_numba_compile_names_the_function_and_its_known_cost():
    def sample_step():
        pass

    sample_step.__module__, sample_step.__qualname__ = "tiltcli.sim.step", "sample_step"
    dispatcher = SimpleNamespace(py_func=sample_step)
    fake = Path("/site-packages/numba/core/dispatcher.py")
    got = frame_in(fake, "_compile_for_args", here, self=dispatcher)
    assert got.startswith("compiling sim.step.sample_step with numba (about 2 min of CPU")
    assert got.endswith("once; cached after)")


SLOW = f"""
import sys, time
sys.argv = ["tiltcli", "tune-check"]
from tiltcli.cli import waiting
dog = waiting.start(sys.argv[1:])
ns = {{}}
exec(compile("def cached():\\n    import time\\n    time.sleep(3.2)\\n",
             {str(waiting.PACKAGE / "physics" / "trim.py")!r}, "exec"), ns)
ns["cached"]()
print("done")
dog and dog.close()
"""


def test_on_a_terminal_the_line_appears_after_the_silence_and_is_erased():
    env = {**os.environ, "PYTHONPATH": str(ROOT), "COLUMNS": "80"}
    pid, fd = pty.fork()
    if pid == 0:  # the child: a command that is silent for 3.2 s in a trim solve
        os.execvpe(sys.executable, [sys.executable, "-c", SLOW], env)
    out, deadline = b"", time.monotonic() + 60
    while time.monotonic() < deadline:
        if select.select([fd], [], [], 0.1)[0]:
            try:
                chunk = os.read(fd, 4096)
            except OSError:
                break
            if not chunk:
                break
            out += chunk
    os.waitpid(pid, 0)
    text = out.decode(errors="replace")
    assert "solving trim points (once; cached on disk after): 2 s" in text, text
    # erased before the command's own output: nothing of it before "done" on its line
    assert "\r\x1b[Kdone" in text, text
    assert all(len(part) <= 80 for part in text.replace("\r\n", "\r").split("\r"))


def test_piped_output_gets_no_status_line():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    res = subprocess.run(
        [sys.executable, "-c", SLOW], env=env, capture_output=True, text=True, timeout=60
    )
    assert res.returncode == 0 and res.stdout == "done\n" and res.stderr == ""
