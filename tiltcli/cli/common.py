"""Options, error handling and run-directory steps shared by every command."""

from __future__ import annotations

import enum
import functools
import inspect
import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import Annotated, Any

import typer

from tiltcli.app.common import (  # noqa: F401  (the commands' shared names, re-exported)
    RunOptions,
    check_out,
    check_parquet,
    command_line,
    open_run_dir,
    parquet_beside,
    run_identity,
    settings_toml,
    utc_now,
    write_identity,
)
from tiltcli.app.errors import UsageError

# The choices of the shared options (typer shows their values in --help): where --rerun
# sends a run; which code runs the estimator (the compiled numba filters or filterpy's);
# what a command prints on stdout (its table, or the same numbers as JSON); the state fed
# back (the truth, or an EKF / UKF estimate from noisy sensors); Dryden turbulence
# severity (MIL-F-8785C); which way a conversion goes (hover to aeroplane, or back).
RerunMode = enum.StrEnum("RerunMode", ["spawn", "save", "connect", "serve"])
BackendChoice = enum.StrEnum("BackendChoice", ["compiled", "filterpy"])
TableFormat = enum.StrEnum("TableFormat", ["table", "json"])
EstimatorChoice = enum.StrEnum("EstimatorChoice", ["none", "ekf", "ukf"])
Severity = enum.StrEnum("Severity", ["light", "moderate", "severe"])
Direction = enum.StrEnum("Direction", ["forward", "back"])

# The one vocabulary of the command line: an option that appears in several commands is
# defined here once (name, short flag, value, meaning); its default is given where used,
# the same in every command but where the command needs its own (--runs, --scenario:
# tests/test_cli_vocabulary.py names them and why). scripts/options_table.py lists all.


def named(name: str, help: str, *more: str, **kw: Any) -> Any:
    """A ``typer.Option`` (a flag, or a choice that shows its values); ``more``: a short
    flag."""
    return typer.Option(name, *more, help=help, **kw)


def opt(name: str, metavar: str, help: str, *more: str, **kw: Any) -> Any:
    """A ``typer.Option`` of one value: ``metavar`` reads as its unit (M, M_S, S, DEG_S)
    or its kind (FILE, DIR, LIST, N); ``more``: a short flag."""
    return typer.Option(name, *more, metavar=metavar, help=help, **kw)


CONFIG_HELP = (
    "Aircraft TOML file, or a run directory's config.toml (simulate, gust and sweep fly "
    "that run again from it); default: the shipped Kirst-Wang 12 t aircraft."
)
SET_HELP = (
    "Override one value: dotted.key=value (TOML literal), repeatable. Keys starting "
    "'scenario.' change the scenario."
)
OUT_HELP = (
    "Run directory to write (default: reports/<command>-<time>-<hex>). An existing folder "
    "must be empty, or a tiltcli run directory with --overwrite."
)
ConfigOpt = Annotated[Path | None, opt("--config", "FILE", CONFIG_HELP, "-c", dir_okay=False)]
SetOpt = Annotated[list[str] | None, opt("--set", "KEY=VALUE", SET_HELP, "-s")]
OutOpt = Annotated[Path | None, opt("--out", "DIR", OUT_HELP, "-o")]

OverwriteOpt = Annotated[
    bool,
    named(
        "--overwrite",
        "Replace the files of an existing tiltcli run directory given as --out (a "
        "folder tiltcli did not write is never touched; other files in it are kept).",
    ),
]
QuietOpt = Annotated[
    bool, named("--quiet", "No table, no progress bar: print only the run directory.", "-q")
]
ReportOpt = Annotated[bool, named("--report", "Also build report.html in the run directory.")]
VerboseOpt = Annotated[
    bool, named("--verbose", "Also print the internals: what each analysis set aside.", "-v")
]
RerunUrlOpt = Annotated[str | None, opt("--rerun-url", "URL", "gRPC address for --rerun connect.")]
ScenarioOpt = Annotated[
    str | None,
    opt(
        "--scenario",
        "NAME|FILE",
        "A shipped scenario (transition, back-transition, helicopter, fixed-wing) or a "
        "scenario TOML file (default: the command's own shipped scenario).",
    ),
]
SeedOpt = Annotated[
    int,
    opt(
        "--seed",
        "SEED",
        "Campaign seed: run i's turbulence (and sensor noise) seed derives from it and i.",
    ),
]
RunsOpt = Annotated[
    int,
    opt(
        "--runs",
        "N",
        "How many runs to fly: a gust or fault --turbulence campaign flies one per seed, a "
        "sweep one per tilt rate.",
        "-n",
    ),
]
WorkersOpt = Annotated[
    int | None, opt("--workers", "N", "Threads flying runs at once (default: all cores).")
]
AltitudeOpt = Annotated[
    float, opt("--altitude-m", "M", "ISA altitude [m], 0-20000 (300 m: the shipped conversion's).")
]
ALTITUDE_M = 300.0
"""The default of ``--altitude-m`` in every command (the shipped conversion's altitude)."""
SensorSeedOpt = Annotated[
    int, opt("--sensor-seed", "SEED", "Seed of the sensor noise of an --estimator run.")
]

EXIT_CODES_HELP = (
    "Exit codes: 0 done and every claim holds, 1 done and a claim fails, 2 bad input, 3 diverged."
)
"""The exit-code rule of every command, as its --help states it."""


BackendOpt = Annotated[
    BackendChoice,
    named(
        "--estimator-backend",
        "compiled: the numba EKF/UKF inside the engine (default, fast); filterpy: the "
        "reference filterpy filters (same seeds and noise, about 15x slower).",
    ),
]


TableFormatOpt = Annotated[
    TableFormat,
    named(
        "--format",
        "table: the table (default); json: the same numbers as strict JSON on stdout (with "
        "run_directory when a run directory is written), nothing else there.",
        "-f",
    ),
]


LabelOpt = Annotated[
    str | None,
    opt(
        "--label",
        "NAME",
        "Name of this run in reports and overlays (run.json label; default: the --set "
        "values given, e.g. 'mass_kg=13000').",
    ),
]


ParquetOpt = Annotated[
    bool,
    named(
        "--parquet",
        "Also write the tables as Parquet (timeseries.parquet; runs.parquet for a "
        "campaign, sweep.parquet for a sweep): typed columns, units in the schema, the "
        "CSV's numbers to the bit.",
    ),
]
"""``--parquet`` of the commands that write run tables (simulate, gust, sweep)."""


def run_label(label: str | None, sets: list[str]) -> str | None:
    """The run's label: ``--label``, else the ``--set`` values as ``key=value`` (the last
    part of each dotted key), else None (reports then use the directory name)."""
    if label is not None:
        text = " ".join(label.split())
        if not text:
            raise UsageError("--label: give a non-empty name")
        if len(text) > 80:
            raise UsageError(f"--label: at most 80 characters (got {len(text)})")
        return text
    parts = []
    for item in sets:
        key, sep, value = item.partition("=")
        if sep:
            parts.append(f"{key.strip().rsplit('.', 1)[-1]}={shorten(value.strip(), 24)}")
    return ", ".join(parts) or None


def print_json(data: Any) -> None:
    """``data`` as strict JSON on stdout (:func:`tiltcli.outputs.formats.dumps_json`)."""
    from tiltcli.outputs.formats import dumps_json

    typer.echo(dumps_json(data), nl=False)


EstimatorOpt = Annotated[
    EstimatorChoice,
    named(
        "--estimator",
        "Feed the controller an EKF/UKF estimate from noisy sensors instead of the "
        "true state (--estimator-backend chooses the code).",
    ),
]
RerunOpt = Annotated[
    RerunMode | None,
    named(
        "--rerun",
        "Stream to the rerun viewer: spawn, save (run.rrd in the run directory; a "
        "campaign: its 5 worst runs against its median run, a sweep: its rates, side by "
        "side in one recording; a fault: the failure and its detection marked), connect, "
        "serve.",
    ),
]


DirectionOpt = Annotated[
    Direction,
    named(
        "--direction",
        "forward: the conversion, hover to aeroplane; back: the back-conversion, "
        "aeroplane to hover.",
    ),
]


TurbulenceOpt = Annotated[
    Severity | None,
    named(
        "--turbulence",
        "Dryden turbulence (MIL-F-8785C) of this severity (random: each run its own seed).",
    ),
]


@contextmanager
def user_errors() -> Iterator[None]:
    """Turn configuration, usage and run-directory errors into one line each on stderr,
    exit code 2."""
    from tiltcli.config.loader import ConfigError  # lazy: pydantic costs 0.25 s at start-up
    from tiltcli.outputs.rundir import RunDirError

    try:
        yield
    except ConfigError as exc:
        for line in exc.lines:
            typer.echo(f"error: {line}", err=True)
        raise typer.Exit(2) from None
    except (UsageError, RunDirError) as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None
    except (OverflowError, FloatingPointError) as exc:  # a value the checks let through
        typer.echo(f"error: a value of the configuration overflows the model ({exc})", err=True)
        raise typer.Exit(2) from None
    except MemoryError:
        typer.echo(
            "error: not enough memory for this run (shorten it or use fewer points)", err=True
        )
        raise typer.Exit(2) from None


INT64_MAX = 2**63 - 1


def fmt(value: Any, digits: int = 4) -> str:
    """A table cell: ``-`` for None, floats to ``digits`` significant digits (``inf`` for
    an infinite one), anything else as ``str``."""
    if value is None:
        return "-"
    if isinstance(value, float):
        return "inf" if math.isinf(value) else f"{value:.{digits}g}"
    return str(value)


def shorten(value: object, limit: int = 60) -> str:
    """``repr``-like text of a value, cut to ``limit`` characters (a 50 MB value is not
    echoed whole)."""
    text = value if isinstance(value, str) else repr(value)
    return text if len(text) <= limit else f"{text[: limit - 20]}... ({len(text)} characters)"


_CONTEXT: ContextVar[Any] = ContextVar("tiltcli_context", default=None)
"""The typer context of the running command (set by :func:`run_command` and
:func:`guarded`), for the flag names and the options given."""


def option_flag(name: str) -> str:
    """The flag a parameter is typed as (``rate_min`` -> ``--min``), from the running
    command; ``--name-with-dashes`` outside one."""
    ctx = _CONTEXT.get()
    if ctx is not None:
        for param in ctx.command.params:
            if param.name == name and param.opts:
                return str(max(param.opts, key=len))
    return "--" + name.rstrip("_").replace("_", "-")


def given_options() -> frozenset[str]:
    """Names of the parameters the user gave (on the command line or from the
    environment), not left at their defaults."""
    ctx = _CONTEXT.get()
    if ctx is None:
        return frozenset()
    names = [p.name for p in ctx.command.params if p.name]
    return frozenset(
        n
        for n in names
        if getattr(ctx.get_parameter_source(n), "name", "") in ("COMMANDLINE", "ENVIRONMENT")
    )


_CTX_PARAMETER = inspect.Parameter(
    "typer_ctx_", inspect.Parameter.KEYWORD_ONLY, annotation=typer.Context
)


def library_checked(*names: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Mark options whose values the library request checks itself (with its own message,
    the one the library raises), so :func:`check_numbers` leaves them alone."""

    def mark(command: Callable[..., Any]) -> Callable[..., Any]:
        command.library_checked = frozenset(names)  # type: ignore[attr-defined]
        return command

    return mark


def check_numbers(kwargs: dict[str, Any], skip: frozenset[str] = frozenset()) -> None:
    """Refuse NaN and infinite floats, integers past 64 bits and negative seeds in any
    option (but those in ``skip``): one line naming the option."""
    import math

    for name, value in kwargs.items():
        if name in skip:
            continue
        values = value if isinstance(value, list | tuple) else [value]
        for v in values:
            if isinstance(v, float) and not math.isfinite(v):
                raise UsageError(f"{option_flag(name)}: must be a finite number (got {v})")
            if isinstance(v, int) and not isinstance(v, bool) and abs(v) > INT64_MAX:
                raise UsageError(
                    f"{option_flag(name)}: must fit in a 64-bit integer (got {shorten(v)})"
                )
            if name.endswith("seed") and isinstance(v, int) and 0 > v >= -INT64_MAX:
                raise UsageError(f"{option_flag(name)}: a seed is at least 0 (got {v})")


def _estimator_in(config: Path | None) -> bool:
    """Whether a config file's ``[simulate]`` table (a run's config.toml) names an
    estimator."""
    if config is None:
        return False
    from tiltcli.config.loader import read_config_file

    table = read_config_file(config)[0].get("simulate")
    return isinstance(table, dict) and table.get("estimator", "none") != "none"


def check_unused(kwargs: dict[str, Any], config: Path | None = None) -> None:
    """Refuse an option given where it has no effect (one line naming it and what it
    needs): ``--rerun-url`` without a viewer to reach, ``--sensor-seed`` without an
    estimator (given, or in the ``[simulate]`` table of ``config``)."""
    given = given_options()
    rerun = getattr(kwargs.get("rerun"), "value", kwargs.get("rerun"))
    if "rerun_url" in given and rerun in (None, "save"):
        raise UsageError(
            "--rerun-url has no effect without --rerun spawn, connect or serve "
            f"(got --rerun {rerun or 'not given'})"
        )
    estimator = getattr(kwargs.get("estimator"), "value", kwargs.get("estimator"))
    if "sensor_seed" in given and estimator in (None, "none") and not _estimator_in(config):
        raise UsageError(
            "--sensor-seed has no effect without --estimator ekf or ukf (no sensor noise "
            "is drawn when the true state is fed back)"
        )


def _wrapped(command: Callable[..., Any], takes_run: bool) -> Callable[..., Any]:
    """``command`` inside :func:`user_errors`, its numbers checked by :func:`check_numbers`
    (but the options it checks itself, :func:`library_checked`), the running typer
    context kept for :func:`option_flag`; with ``takes_run`` typer sees ``--config``,
    ``--set``, ``--out`` and ``--overwrite`` first and the command gets them as ``run:
    RunOptions``, its options checked by :func:`check_unused` too."""
    signature = inspect.signature(command, eval_str=True)
    own = [p for p in signature.parameters.values() if p.name != "run"]
    skip: frozenset[str] = getattr(command, "library_checked", frozenset())

    @functools.wraps(command)
    def wrapper(**kwargs: Any) -> Any:
        token = _CONTEXT.set(kwargs.pop("typer_ctx_", None))
        try:
            with user_errors():
                if not takes_run:
                    check_numbers(kwargs, skip)
                    return command(**kwargs)
                run = RunOptions(
                    kwargs.pop("config"),
                    list(kwargs.pop("set_") or []),
                    kwargs.pop("out"),
                    kwargs.pop("overwrite"),
                )
                check_numbers(kwargs, skip)
                check_unused(kwargs, run.config)
                return command(run=run, **kwargs)
        finally:
            _CONTEXT.reset(token)

    params = [
        *(_RUN_PARAMETERS if takes_run else []),
        *(p.replace(kind=inspect.Parameter.KEYWORD_ONLY) for p in own),
        _CTX_PARAMETER,
    ]
    wrapper.__signature__ = signature.replace(parameters=params)  # type: ignore[attr-defined]
    wrapper.__annotations__ = {p.name: p.annotation for p in params}
    return wrapper


def guarded(command: Callable[..., Any]) -> Callable[..., Any]:
    """A command without a run directory's options (see :func:`_wrapped`)."""
    return _wrapped(command, takes_run=False)


def keyword_parameters(*specs: tuple[str, Any, Any]) -> list[inspect.Parameter]:
    """(name, typer annotation, default) -> keyword-only parameters of a command signature."""
    kind = inspect.Parameter.KEYWORD_ONLY
    return [inspect.Parameter(n, kind, default=d, annotation=a) for n, a, d in specs]


_RUN_PARAMETERS = keyword_parameters(
    ("config", ConfigOpt, None),
    ("set_", SetOpt, None),
    ("out", OutOpt, None),
    ("overwrite", OverwriteOpt, False),
)


def run_command(command: Callable[..., Any]) -> Callable[..., Any]:
    """A command that writes a run directory (see :func:`_wrapped`)."""
    return _wrapped(command, takes_run=True)


def finish(path: Path, report: bool, quiet: bool, as_json: Any = None) -> None:
    """After publishing: build the report if asked; then ``as_json`` (a dict: it and the
    run directory as JSON on stdout) or, with ``--quiet``, the path alone."""
    if report:
        from tiltcli.outputs.report import build_report

        build_report([path])
    if as_json:
        print_json({"run_directory": str(path), **as_json})
    elif quiet:
        typer.echo(str(path))


def stream_to_rerun(
    tables: list[Any],
    labels: list[str],
    mode: str,
    url: str | None,
    save_path: Path,
    config: Any,
    faults: Any = (),
) -> bool:
    """Send runs to the rerun viewer (``save`` writes ``save_path``), titled with the
    aircraft name and drawn with its geometry from ``config``, ``faults`` (failures) marked
    on the time axes; a missing display or viewer is a one-line warning, never a failure
    of the command. Returns success."""
    from tiltcli.outputs import rerun_sink
    from tiltcli.outputs.geometry import geometry_for_run
    from tiltcli.outputs.rerun_views import corridor_for_run, fault_events

    try:
        rerun_sink.log_tables(
            tables,
            labels,
            mode=mode,  # type: ignore[arg-type]
            url=url,
            save_path=save_path,
            title=config.aircraft.name,
            geometry=geometry_for_run(config.model_dump(mode="json"), tables[0]),
            corridor=corridor_for_run(config, tables[0]),
            config=config,
            events=fault_events(faults),
        )
    except rerun_sink.RerunUnavailable as exc:
        typer.echo(f"warning: {exc}; the run directory is complete without it", err=True)
        return False
    return True


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C inside :func:`interrupts_as_keyboard` (so the work
    flown so far can be written before the process ends; exit code 143)."""


@contextmanager
def interrupts_as_keyboard() -> Iterator[None]:
    """Within the block SIGTERM raises :class:`Terminated` (a ``KeyboardInterrupt``) in
    the main thread, as SIGINT raises ``KeyboardInterrupt``; the previous handler is put
    back after. Outside the main thread, nothing changes."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def raise_terminated(signum: int, frame: object) -> None:
        raise Terminated("SIGTERM")

    previous = signal.signal(signal.SIGTERM, raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def progress(total: int, quiet: bool, done: int = 0, what: str = "runs") -> Iterator[Any]:
    """A progress bar on stderr (never stdout; none with ``quiet`` or when stderr is not
    a terminal): runs done of ``total``, elapsed time and the time left, estimated from
    the runs flown in this process (``done`` runs flown before, as by a resumed campaign,
    count towards the bar but not the rate). Yields ``advance(n)``."""
    if quiet or total <= 0:
        yield lambda n: None
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    console = Console(stderr=True)
    if not console.is_terminal:
        yield lambda n: None
        return
    bar = Progress(
        what,
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=True,
    )
    with bar:
        task = bar.add_task(what, total=total, completed=done)  # no rate sample
        yield lambda n: bar.advance(task, n)


COMMAND_TABLES = {
    "gust": "tiltcli gust",
    "simulate": "tiltcli simulate SCENARIO",
    "sweep": "tiltcli sweep tilt-rate",
}
"""Table of a run directory's config.toml -> the command whose settings it holds (the
options that shaped the run besides the aircraft and the scenario)."""

Converter = Callable[[Any], Any]


def command_settings(
    path: Path | None,
    table: str,
    keys: dict[str, tuple[str, Converter]],
    values: dict[str, Any],
    given: set[str],
) -> set[str]:
    """Take the ``[table]`` of the config file (a run directory's config.toml) as the
    values of the options not given on the command line (``keys``: table key -> (option,
    conversion)); returns the options it set. A key it does not know, a value of the wrong
    type, or another command's table (its run would be flown without those settings):
    one line, exit 2."""
    if path is None:
        return set()
    data = refuse_other_settings(path, table, COMMAND_TABLES[table].removesuffix(" SCENARIO"))
    found = data.get(table)
    if found is None:
        return set()
    if not isinstance(found, dict):
        raise UsageError(f"{path}: {table} must be a table of {table} settings")
    taken: set[str] = set()
    for key, value in found.items():
        if key == "kind" and "kind" not in keys:
            continue  # follows from the other keys (gust: severity / w20_m_s is Dryden)
        if key not in keys:
            raise UsageError(f"{path}: {table}.{key}: unknown key")
        option, convert = keys[key]
        if option in given:
            continue
        if not _toml_type_fits(value, convert):  # 3.7 runs is refused, not flown as 3
            raise UsageError(f"{path}: {table}.{key}: wrong type (got {shorten(value)})")
        try:
            values[option] = convert(value)
        except (TypeError, ValueError, OverflowError):
            raise UsageError(f"{path}: {table}.{key}: bad value {shorten(value)}") from None
        taken.add(option)
    return taken


def _toml_type_fits(value: Any, convert: Converter) -> bool:
    """Whether a settings-table value has the TOML type its option takes: an integer for
    an ``int`` option (never a float or a string: they were truncated or parsed), a number
    for a ``float``, a boolean for a ``bool``, a string for a ``str`` or a choice, and for
    a list-valued option (a converter of its own) a list."""
    if isinstance(value, bool) or convert is bool:
        return isinstance(value, bool) and convert is bool
    if convert is int:
        return isinstance(value, int)
    if convert is float:
        return isinstance(value, int | float)
    if convert is str or isinstance(convert, type):  # str, or an Enum of choices
        return isinstance(value, str)
    return isinstance(value, list)


def refuse_other_settings(path: Path, table: str | None, command: str) -> dict[str, Any]:
    """The config file as data (its ``extends`` resolved), refused (one line, exit 2) when
    it holds the settings table of another command than ``table``'s: ``command`` would
    fly the run without them."""
    from tiltcli.config.loader import read_config_file

    data = read_config_file(path)[0]
    for other, how in COMMAND_TABLES.items():
        if other != table and other in data:
            raise UsageError(
                f"{path}: holds a [{other}] table (the settings of a {how} run), which "
                f"{command} would not fly: fly it with {how} --config {path}, or tiltcli "
                "replay on its run directory"
            )
    return data


def table_checked(from_table: set[str], path: Path | None, fn: Any, **kw: Any) -> Any:
    """``fn(**kw)``; a refusal that may involve the settings table's values says so."""
    try:
        return fn(**kw)
    except UsageError as exc:
        if from_table:
            raise UsageError(f"{exc} (with the settings of {path})") from None
        raise
