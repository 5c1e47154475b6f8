"""Options and error handling shared by every command."""

from __future__ import annotations

import enum
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer

ConfigOpt = Annotated[
    Path | None,
    typer.Option(
        "--config",
        "-c",
        help="Aircraft TOML file (default: the shipped Kirst-Wang 12 t aircraft).",
        dir_okay=False,
    ),
]
SetOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        "-s",
        help="Override one value: dotted.key=value (TOML literal), repeatable. "
        "Keys starting 'scenario.' change the scenario.",
    ),
]
OutOpt = Annotated[
    Path | None,
    typer.Option(
        "--out",
        "-o",
        help="Run directory to write (default: reports/<command>-<time>).",
        file_okay=False,
    ),
]


class RerunMode(str, enum.Enum):
    """Where ``--rerun`` sends a run."""

    spawn = "spawn"
    save = "save"
    connect = "connect"
    serve = "serve"


class EstimatorChoice(str, enum.Enum):
    """State feedback: the truth, or a filterpy EKF / UKF estimate from noisy sensors."""

    none = "none"
    ekf = "ekf"
    ukf = "ukf"


class UsageError(Exception):
    """Bad input detected outside the config schema (exit code 2)."""


def fail(message: str, code: int = 2) -> None:
    """Print one clear line on stderr and exit."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


@contextmanager
def user_errors() -> Iterator[None]:
    """Turn configuration and usage errors into one line each on stderr, exit code 2."""
    from tiltcli.config.loader import ConfigError  # lazy: pydantic costs 0.25 s at start-up

    try:
        yield
    except ConfigError as exc:
        for line in exc.lines:
            typer.echo(f"error: {line}", err=True)
        raise typer.Exit(2) from None
    except UsageError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from None


def stream_to_rerun(
    tables: list[Any], labels: list[str], mode: str, url: str | None, save_path: Path, title: str
) -> bool:
    """Send runs to the rerun viewer (``save`` writes ``save_path``); a missing display or
    viewer is a one-line warning, never a failure of the command. Returns success."""
    from tiltcli.outputs import rerun_sink

    if mode not in ("spawn", "save", "connect", "serve"):
        raise UsageError(f"--rerun must be spawn, save, connect or serve (got {mode!r})")
    try:
        rerun_sink.log_tables(
            tables,
            labels,
            mode=mode,  # type: ignore[arg-type]
            url=url,
            save_path=save_path,
            title=title,
        )
    except rerun_sink.RerunUnavailable as exc:
        typer.echo(f"warning: {exc}; the run directory is complete without it", err=True)
        return False
    return True


def command_line() -> str:
    """The command as typed (shell-quoted), for run.json and re-fly commands: from the
    ``tiltcli`` script or ``python -m tiltcli``; just ``tiltcli`` when called otherwise."""
    import shlex

    return (
        shlex.join(["tiltcli", *sys.argv[1:]])
        if sys.argv and "tiltcli" in str(Path(sys.argv[0]))
        else "tiltcli"
    )


def run(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    with user_errors():
        return fn(*args, **kwargs)


def utc_now() -> str:
    """Creation time of a run directory (ISO 8601, UTC, seconds)."""
    from datetime import UTC, datetime

    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def run_identity(kind: str, config: Any, scenario: Any = None, **extra: Any) -> dict[str, Any]:
    """The identity block of a run.json: command, kind, mode (and direction) of the
    scenario, config hash, tiltcli version, creation time, aircraft name, then ``extra``."""
    from tiltcli import __version__
    from tiltcli.config import config_hash

    ident: dict[str, Any] = {
        "command": command_line(),
        "kind": kind,
        "mode": scenario.mode if scenario is not None else None,
    }
    if scenario is not None:
        ident["direction"] = scenario.direction
    ident.update(
        {
            "config_hash": config_hash(config, scenario),
            "tiltcli_version": __version__,
            "created_utc": utc_now(),
            "aircraft_name": config.aircraft.name,
        }
    )
    ident.update(extra)
    return ident
