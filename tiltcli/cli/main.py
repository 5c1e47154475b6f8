"""``tiltcli``: the top-level typer application."""

from __future__ import annotations

from typing import Annotated, Any

import typer

from tiltcli._version import __version__

app = typer.Typer(
    name="tiltcli",
    help="Tiltrotor mode-transition control analysis after Kirst & Wang: the conversion corridor, "
    "Routh-Hurwitz checks of the gain schedule, step and conversion simulations, gusts and "
    "reports.",
    no_args_is_help=True,
    add_completion=True,
    rich_markup_mode=None,  # plain help: the texts hold units in brackets ([m/s]), not markup
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"tiltcli {__version__}")
        raise typer.Exit()


#: commands that fly the compiled sample step (and so compile it on a fresh install)
FLYING = frozenset(
    {"simulate", "gust", "sweep", "tune-check", "linearise", "fault", "replay", "corridor"}
)
#: commands that fly many runs: numba's JIT engine, not the ahead-of-time compiled one
#: the others use (:mod:`tiltcli.sim.aot`; corridor, tune-check and linearise call its
#: exports, and build it when it is missing)
JIT_FIRST = frozenset({"sweep"})


def _flies_jit(command: str | None, argv: list[str]) -> bool:
    """Whether ``command argv`` most likely flies numba's JIT engine (many runs)."""
    import itertools

    from tiltcli._runtime.cache import AOT_MAX_RUNS

    if command in JIT_FIRST or "--map" in argv:
        return True
    for flag, value in itertools.pairwise(argv):
        if flag in ("--runs", "-n") and value.isdigit():
            return int(value) > AOT_MAX_RUNS
    return False


@app.callback()
def _root(
    ctx: typer.Context,
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version, is_eager=True, help="Print the version and exit."
        ),
    ] = False,
) -> None:
    """Tiltrotor mode-transition control analysis."""
    check_environment()
    announce_compile(ctx.invoked_subcommand)


def announce_compile(command: str | None) -> None:
    """One line on stderr before a command compiles the flight engine for the first time
    (a fresh install or an edited engine: minutes of numba, silent otherwise); never
    with --help or --quiet."""
    import sys

    from tiltcli._runtime.cache import cache_dir, engine_cached

    argv = sys.argv[1:]
    if command not in FLYING or {"--help", "-h", "--quiet", "-q"} & set(argv):
        return
    jit = _flies_jit(command, argv)
    estimator = _flies_estimator(argv)
    cache = cache_dir()
    if engine_cached(cache, jit) is False:
        what, cpu_s = "flight engine", COMPILE_CPU_S["jit" if jit else "flight"]
    elif estimator and engine_cached(cache, estimator=True) is False:
        what, cpu_s = "estimator engine", COMPILE_CPU_S["estimator"]
    else:
        return
    typer.echo(
        f"compiling the {what} once: {compile_estimate(cpu_s)}; later runs start in a "
        "second or two ...",
        err=True,
    )
    if sys.stderr.isatty() and not {"--format", "-f"} & set(argv):
        spin_while_compiling(cache, jit, estimator)


#: CPU time of each first-run compile [s], measured on this project's 2-core machine
#: (2026-12-25, fresh venv, empty cache): flight engine 123 s (528 s wall at load 5),
#: estimator engine 237 s (841 s wall at load 5); the JIT engine of sweep about 30 s
COMPILE_CPU_S = {"flight": 125.0, "estimator": 240.0, "jit": 30.0}


def compile_estimate(cpu_s: float) -> str:
    """``about 2 min (2 cores, load 5.0: 7 min or more)``: the compile's CPU time, and
    what the machine's load makes of it (a compile takes one core; with ``load`` other
    runnable processes on ``cores`` it gets about cores / (load + 1) of one)."""
    import os

    from tiltcli.cli.waiting import duration as minutes

    cores = os.cpu_count() or 1
    try:
        load = os.getloadavg()[0]
    except OSError:  # not on this platform
        return f"about {minutes(cpu_s)} of CPU"
    share = min(1.0, cores / (load + 1.0))
    text = f"about {minutes(cpu_s)} of CPU"
    if share < 0.75:
        text += f" ({cores} cores at load {load:.1f}: {minutes(cpu_s / share)} or more)"
    return text


def _flies_estimator(argv: list[str]) -> bool:
    """Whether ``argv`` flies the compiled estimator (``--estimator ekf|ukf``, not the
    filterpy backend)."""
    import itertools

    pairs = dict(itertools.pairwise(argv))
    given = pairs.get("--estimator", "none") != "none" or any(
        a.startswith("--estimator=") and not a.endswith("=none") for a in argv
    )
    return given and pairs.get("--estimator-backend", "compiled") != "filterpy"


def spin_while_compiling(cache: Any, jit: bool = False, estimator: bool = False) -> None:
    """A spinner with the seconds spent under the compile notice (a terminal only), until
    the engine is in the cache or the command first writes anything: stdout and stderr are
    wrapped so that the first write stops the spinner and clears its line."""
    import sys
    import threading
    import time

    from tiltcli._runtime.cache import engine_cached
    from tiltcli.cli.waiting import Timed

    frames = "|/-\\"
    err, start, stop = sys.stderr, time.monotonic(), threading.Event()

    def compiled() -> bool:
        return bool(engine_cached(cache, jit)) and (
            not estimator or bool(engine_cached(cache, estimator=True))
        )

    def spin() -> None:
        for i in range(100_000):
            if stop.wait(0.25) or (i % 4 == 3 and compiled()):
                break
            err.write(f"\r{frames[i % 4]} {time.monotonic() - start:4.0f} s")
            err.flush()
        err.write("\r\033[K")
        err.flush()

    thread = threading.Thread(target=spin, name="tiltcli-compile-spinner", daemon=True)

    def stop_spinner() -> None:  # before the command's first write
        stop.set()
        thread.join()

    sys.stdout, sys.stderr = Timed(sys.stdout, stop_spinner), Timed(sys.stderr, stop_spinner)
    thread.start()


def check_environment() -> None:
    """Refuse an environment the flight engine cannot start in (one line, exit 2), before
    numba reads it and raises."""
    import os

    raw = os.environ.get("NUMBA_NUM_THREADS")
    if raw is None or raw.strip() == "":
        return
    try:
        value = int(raw)
    except ValueError:
        value = 0
    if value < 1:
        shown = raw if len(raw) <= 40 else raw[:20] + "..."
        typer.echo(
            f"error: environment variable NUMBA_NUM_THREADS must be a positive integer "
            f"(got {shown!r}); unset it to use every core",
            err=True,
        )
        raise typer.Exit(2)


SHORT_HELP = {
    "simulate": "Fly the step responses (6.1) or the conversion (7.3).",
    "corridor": "The conversion corridor (section 4) and the tilt schedule.",
    "tune-check": "Routh-Hurwitz and Jury stability of every gain set (5.10).",
    "gust": "Discrete gusts, Dryden turbulence, Monte Carlo campaigns (7.9).",
    "fault": "One engine, tilt or sensor failure, or the fault map.",
    "sweep": "Parameter studies flown as one batched engine call (8.3).",
    "linearise": "The trimmed linear plant and the margins of each loop.",
    "report": "An HTML report of one run, or a comparison of several.",
    "replay": "Fly a run directory again from its config.toml; compare files.",
    "export": "A run's tables as Parquet, one CSV per run, or MATLAB .mat.",
    "config": "Show, create and check the configuration a run flies.",
    "optimize": "The minimum-time conversion of this aircraft (CasADi + IPOPT).",
}
"""The one-line summaries ``tiltcli --help`` lists (whole at 80 columns; each command's
own ``--help`` says the rest)."""


def _register() -> None:
    from tiltcli.cli import config_cmd, report, simulate, sweep
    from tiltcli.cli.corridor import corridor
    from tiltcli.cli.gust import gust
    from tiltcli.cli.tune import tune_check

    short = SHORT_HELP
    app.add_typer(simulate.app, name="simulate", short_help=short["simulate"])
    app.add_typer(sweep.app, name="sweep", short_help=short["sweep"])
    app.add_typer(config_cmd.app, name="config", short_help=short["config"])
    app.command("report", short_help=short["report"])(report.report)
    app.command("corridor", short_help=short["corridor"])(corridor)
    app.command("tune-check", short_help=short["tune-check"])(tune_check)
    app.command("gust", short_help=short["gust"])(gust)
    for name, module in (
        ("fault", "fault"),
        ("replay", "replay"),
        ("linearise", "linearise"),
        ("export", "export"),
        ("optimize", "optimize"),
    ):
        command = getattr(__import__(f"tiltcli.cli.{module}", fromlist=["_"]), module)
        app.command(name, short_help=short[name])(command)


_register()


def main() -> None:
    """The console script: typer's parser errors as one ``error:`` line (exit 2), like
    every other refusal, instead of a usage block."""
    import sys

    from tiltcli.outputs import mpl

    mpl.lean_imports()  # a CLI process never shows matplotlib's property docstrings
    for stream in (sys.stdout, sys.stderr):  # an ASCII terminal gets escapes, not a crash
        if hasattr(stream, "reconfigure"):
            stream.reconfigure(errors="backslashreplace")
    import signal

    from tiltcli.cli import waiting
    from tiltcli.cli.common import Terminated

    caught: list[int] = []  # the signals that arrived

    def on_sigterm(signum: int, frame: object) -> None:
        caught.append(signum)
        raise Terminated("SIGTERM")

    def on_sigint(signum: int, frame: object) -> None:
        caught.append(signum)
        raise KeyboardInterrupt

    # SIGTERM unwinds like Ctrl-C (typer answers both with 130; SIGTERM is then 143): a
    # run directory being written is removed whole, as on Ctrl-C
    previous = signal.signal(signal.SIGTERM, on_sigterm)
    previous_int = signal.signal(signal.SIGINT, on_sigint)
    watchdog = waiting.start(sys.argv[1:])  # no silent wait on a terminal
    try:
        code = app(prog_name="tiltcli", standalone_mode=False)
        if signal.SIGTERM in caught and code == 130:
            typer.echo("interrupted (SIGTERM): nothing half-written was left", err=True)
            code = 143
        elif caught and code not in (130, 143):
            # raised inside a library that swallowed it (a C extension's import under a
            # broad ``except``, as matplotlib's Axes3D import): say so, exit as signalled
            name = signal.Signals(caught[0]).name
            typer.echo(
                f"interrupted ({name}) where a library swallowed the interrupt: the "
                "command carried on and finished, its output is complete",
                err=True,
            )
            code = 143 if caught[0] == signal.SIGTERM else 130
    except Exception as exc:  # typer's own click copy is private: duck-typed
        name = type(exc).__name__
        if name == "NoArgsIsHelpError":
            exc.show()  # type: ignore[attr-defined]
            sys.exit(exc.exit_code)  # type: ignore[attr-defined]
        if hasattr(exc, "format_message") and isinstance(getattr(exc, "exit_code", None), int):
            ctx = getattr(exc, "ctx", None)
            hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
            message = " ".join(str(exc.format_message()).split())
            typer.echo(f"error: {message}{hint}", err=True)
            sys.exit(exc.exit_code)  # type: ignore[attr-defined]
        if name == "Abort":
            typer.echo("Aborted!", err=True)
            sys.exit(1)
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)
        signal.signal(signal.SIGINT, previous_int)
        if watchdog is not None:
            watchdog.close()
    _exit(code if isinstance(code, int) else 0)


def _exit(code: int) -> None:
    """``sys.exit``, or ``os._exit`` after flushing when a rerun viewer stalled: rerun's
    clean-up at interpreter exit would wait on its stream for ever (the run directory is
    complete and closed by then). The objects alive at this point are frozen out of the
    garbage collector first (``gc.freeze``): the interpreter's collections at exit would
    otherwise walk all of them (numba, scipy, rerun: 0.1 to 0.25 s) for memory the OS
    takes back anyway; exit handlers still run and every file was closed by the command."""
    import gc
    import os
    import sys

    gc.freeze()

    rerun_sink = sys.modules.get("tiltcli.outputs.rerun_sink")
    from tiltcli._runtime.state import FLAGS

    if rerun_sink is not None and FLAGS.rerun_stalled:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)
