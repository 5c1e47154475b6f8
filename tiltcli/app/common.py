"""What every command shares below the CLI: where its run directory goes, the identity
block of ``run.json``, the settings tables of ``config.toml``."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tiltcli.app.errors import UsageError


@dataclass(frozen=True)
class RunOptions:
    """The options every run-directory command takes: ``--config``, ``--set``, ``--out``,
    ``--overwrite``."""

    config: Path | None
    sets: list[str]
    out: Path | None
    overwrite: bool


def check_out(run: RunOptions) -> None:
    """Refuse a bad ``--out`` before any work (the same check :class:`RunDir` repeats)."""
    if run.out is not None:
        from tiltcli.outputs.rundir import check_target

        check_target(run.out, run.overwrite)


def open_run_dir(run: RunOptions, command: str) -> Any:
    """The :class:`tiltcli.outputs.rundir.RunDir` of a command (use it in ``with``)."""
    from tiltcli.outputs.rundir import RunDir

    return RunDir(run.out, overwrite=run.overwrite, command=command)


def write_identity(rd: Any, identity: dict[str, Any], config_text: str) -> None:
    """``run.json`` and ``config.toml``, the two files every run directory holds."""
    rd.write_json("run.json", identity)
    rd.write_text("config.toml", config_text)


def command_line() -> str:
    """The command as typed (shell-quoted), for run.json and re-fly commands: from the
    ``tiltcli`` script or ``python -m tiltcli``; just ``tiltcli`` when called otherwise."""
    import shlex

    return (
        shlex.join(["tiltcli", *sys.argv[1:]])
        if sys.argv and "tiltcli" in str(Path(sys.argv[0]))
        else "tiltcli"
    )


def utc_now() -> str:
    """Creation time of a run directory (ISO 8601, UTC, seconds)."""
    from datetime import UTC, datetime

    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def run_identity(kind: str, config: Any, scenario: Any = None, **extra: Any) -> dict[str, Any]:
    """The identity block of a run.json: command, kind, mode (and direction) of the
    scenario, config hash, tiltcli version, creation time, aircraft name, then ``extra``."""
    from tiltcli._version import __version__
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


def settings_toml(table: str, settings: dict[str, Any]) -> str:
    """``[table]`` of a run directory's config.toml (TOML has no null: None left out)."""
    import tomli_w

    return tomli_w.dumps({table: {k: v for k, v in settings.items() if v is not None}})


def check_parquet(parquet: bool) -> None:
    """Refuse ``--parquet`` before any work when pyarrow is missing."""
    if parquet:
        from tiltcli.outputs.formats import FormatError, require_pyarrow

        try:
            require_pyarrow()
        except FormatError as exc:
            raise UsageError(f"--parquet: {exc}") from None


def parquet_beside(parquet: bool, rd: Any, labels: list[str] | tuple[str, ...] = ()) -> None:
    """With ``--parquet``, the Parquet forms of the CSV tables just written into the
    run directory's partial folder ``rd`` (a :class:`tiltcli.outputs.rundir.RunDir`)."""
    if parquet:
        from tiltcli.outputs.export import write_parquet_beside

        write_parquet_beside(rd.tmp, labels)
