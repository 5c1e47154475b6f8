"""``tiltcli export RUN_DIR --to parquet|csv-per-run|mat``: the run's tables in the forms
other tools read (pandas/Arrow, PlotJuggler, MATLAB), written into the run directory."""

from __future__ import annotations

import enum
from pathlib import Path
from typing import Annotated

import typer

from tiltcli.cli.common import UsageError, guarded, named

Target = enum.StrEnum("Target", {"parquet": "parquet", "csv_per_run": "csv-per-run", "mat": "mat"})
"""What ``--to`` writes."""


RunDirArg = Annotated[
    Path,
    typer.Argument(
        metavar="RUN_DIR",
        help="A run directory tiltcli wrote (it holds run.json).",
        show_default=False,
    ),
]
ToOpt = Annotated[
    Target,
    named(
        "--to",
        "parquet: timeseries.parquet / runs.parquet (typed columns, units in the "
        "schema); csv-per-run: timeseries-000.csv ... one per run, for PlotJuggler; mat: "
        "timeseries.mat (one struct per run), or runs.mat / sweep.mat, for MATLAB "
        "(scipy.io.savemat).",
    ),
]
QuietOpt = Annotated[bool, named("--quiet", "Print nothing on success.", "-q")]


@guarded
def export(run_dir: RunDirArg, to: ToOpt, quiet: QuietOpt = False) -> None:
    """Write the run's tables in another form, into the run directory, from the CSV files
    tiltcli wrote there (the same numbers to the bit). A file in the way that tiltcli did
    not write is never replaced: nothing is written then. Exit codes: 0 written, 2 bad
    input (not a run directory, nothing to export, pyarrow missing for parquet)."""
    from tiltcli.outputs.export import export_run_dir
    from tiltcli.outputs.formats import FormatError

    try:
        written = export_run_dir(run_dir, to.value)
    except FormatError as exc:
        raise UsageError(str(exc)) from None
    if not quiet:
        for path in written:
            typer.echo(str(path))
