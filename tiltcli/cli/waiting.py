"""No silent wait on a terminal (issue 32): when a command has printed nothing for
:data:`SILENCE_S`, one status line on stderr says what it is doing and for how long.

What it is doing is read from the command's own stack, sampled by a daemon thread every
:data:`TICK_S` (nothing in the physics or the engines knows about it): a numba compile
names the function being compiled, a trim solve, the corridor, a linearisation, figures
and files say so, anything else names the tiltcli function it is in. The line is
redrawn in place with its seconds and erased before the command's next output, so
nothing of it is left in the scrollback. Only on a terminal: piped or captured output
(scripts, tests) gets no status lines.
"""

from __future__ import annotations

import shutil
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any, TextIO

SILENCE_S = 1.5
"""Seconds without output before the status line appears (with the sampling tick, a
terminal is never silent for 2 s)."""
TICK_S = 0.25
"""Seconds between samples of the command's stack (and redraws of the line)."""

PACKAGE = Path(__file__).resolve().parents[1]
NUMBA_DISPATCH = ("numba", "core", "dispatcher.py")

#: (file inside tiltcli, what a user is told it is doing), checked innermost frame first
PLACES = (
    ("physics/trim.py", "solving trim points (once; cached on disk after)"),
    ("physics/corridor.py", "computing the conversion corridor"),
    ("sim/linearise.py", "linearising the closed loop"),
    ("sim/linear_model.py", "linearising the closed loop"),
    ("_runtime/aot_build.py", "building the flight engine (once; cached after)"),
    ("outputs/", "drawing figures and writing files"),
    ("sim/aot.py", "flying (the compiled engine)"),
    ("sim/engine.py", "flying"),
    ("sim/estimator_engine.py", "flying with the estimator"),
    ("estimation/", "flying with the estimator"),
    ("optimal/", "solving the optimal control problem"),
)

#: CPU time of the compiles that take longest on a fresh cache [s], measured on this
#: project's 2-core machine (2026-12-25, quiet): ``tune-check``'s one-sample closed loop
#: (:func:`tiltcli.sim.step.sample_step`, about 90 s) and the plant's derivatives (10 s)
COMPILE_CPU_S = {"sample_step": 90.0, "derivatives": 10.0}


def _compiling(frame: FrameType) -> str | None:
    """The function numba is compiling in ``frame`` (a dispatcher's compile), if any."""
    if frame.f_code.co_name != "_compile_for_args":
        return None
    func = getattr(frame.f_locals.get("self"), "py_func", None)
    name = getattr(func, "__qualname__", "a function")
    module = str(getattr(func, "__module__", "")).removeprefix("tiltcli.")
    return f"{module}.{name}" if module else name


def duration(seconds: float) -> str:
    """``45 s``, or ``2 min`` from 90 s up (the compile notices' durations)."""
    return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.0f} min"


def describe(frame: FrameType | None) -> str | None:
    """What the stack ending in ``frame`` is doing, in words; None outside tiltcli."""
    fallback = None
    while frame is not None:
        path = Path(frame.f_code.co_filename)
        if path.parts[-3:] == NUMBA_DISPATCH and (name := _compiling(frame)):
            cpu_s = COMPILE_CPU_S.get(name.rsplit(".", 1)[-1])
            length = "" if cpu_s is None else f"about {duration(cpu_s)} of CPU, "
            return f"compiling {name} with numba ({length}once; cached after)"
        if path.is_relative_to(PACKAGE) and path.parent.name != "cli" and path.parent != PACKAGE:
            where = path.relative_to(PACKAGE).as_posix()
            for place, text in PLACES:
                if where.startswith(place):
                    return text
            if fallback is None:
                module = where.removesuffix(".py").replace("/", ".")
                fallback = f"working in {module}.{frame.f_code.co_name}"
        frame = frame.f_back
    return fallback


class Watchdog:
    """The status line's thread and the stream wrappers that time the command's output."""

    def __init__(self, stderr: TextIO, thread_id: int) -> None:
        self.stderr = stderr
        self.thread_id = thread_id
        self.last_output = time.monotonic()
        self.shown = False
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.width = shutil.get_terminal_size().columns

    def wrote(self) -> None:
        """Before any output: erase the status line, restart the silence clock."""
        with self.lock:
            if self.shown:
                self.stderr.write("\r\033[K")
                self.stderr.flush()
                self.shown = False
            self.last_output = time.monotonic()

    def run(self) -> None:
        frames = "|/-\\"
        tick = 0
        while not self.stop.wait(TICK_S):
            silent_s = time.monotonic() - self.last_output
            if silent_s < SILENCE_S:
                continue
            text = describe(sys._current_frames().get(self.thread_id))
            if text is None:
                continue
            tick += 1
            with self.lock:
                if time.monotonic() - self.last_output < SILENCE_S:
                    continue  # the command wrote meanwhile
                seconds = f": {silent_s:.0f} s"
                room = self.width - 3 - len(seconds)  # one terminal line: \r redraws it
                if len(text) > room:
                    text = text[: max(room - 3, 0)] + "..."
                line = f"{frames[tick % 4]} {text}{seconds}"
                self.stderr.write(f"\r\033[K{line}")
                self.stderr.flush()
                self.shown = True

    def close(self) -> None:
        self.stop.set()
        self.wrote()


class Timed:
    """A stream whose writes first call ``before`` (the watchdog's :meth:`Watchdog.wrote`,
    or what stops the compile spinner); everything else passes through."""

    def __init__(self, stream: Any, before: Callable[[], None]) -> None:
        self._stream = stream
        self._before = before

    def write(self, text: str) -> int:
        self._before()
        return int(self._stream.write(text))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


def start(argv: list[str]) -> Watchdog | None:
    """Start the status line for this process's command (stderr a terminal, not
    ``--quiet``/``--help``); returns the watchdog to :meth:`Watchdog.close` at exit."""
    if not sys.stderr.isatty() or {"--quiet", "-q", "--help", "-h"} & set(argv):
        return None
    watchdog = Watchdog(sys.stderr, threading.get_ident())
    sys.stdout, sys.stderr = Timed(sys.stdout, watchdog.wrote), Timed(sys.stderr, watchdog.wrote)
    threading.Thread(target=watchdog.run, name="tiltcli-status", daemon=True).start()
    return watchdog
