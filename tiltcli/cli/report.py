"""``tiltcli report RUN_DIR...``: rebuild the HTML report from run directories alone.

Registered in :mod:`tiltcli.cli.main` with ``app.command("report")(report)``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from tiltcli.cli.common import UsageError, guarded

RunDirsArg = Annotated[
    list[Path],
    typer.Argument(
        metavar="RUN_DIR",
        help="Run directories written by a simulation (each holds run.json). Several: one "
        "comparison report with the series overlaid and the metrics side by side.",
        show_default=False,
    ),
]
ReportOutOpt = Annotated[
    Path | None,
    typer.Option(
        "--html",
        metavar="FILE",
        help="HTML file to write (default: RUN_DIR/report.html for one run, "
        "comparison-report.html next to the first run directory for several). "
        "A file of a run directory it reads is never replaced.",
        dir_okay=False,
    ),
]
CorridorOpt = Annotated[
    Path | None,
    typer.Option(
        "--corridor",
        metavar="FILE",
        help="corridor.json to draw the flown path over (default: the one in the run "
        "directory, if any).",
        dir_okay=False,
    ),
]


LabelsOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--label",
        metavar="NAME",
        help="Name of a run in the report, repeatable: the first --label names the first "
        "RUN_DIR, and so on (default: each run's own label, else its directory name).",
    ),
]


@guarded
def report(
    run_dirs: RunDirsArg,
    html: ReportOutOpt = None,
    corridor: CorridorOpt = None,
    label: LabelsOpt = None,
) -> None:
    """Build a self-contained HTML report (plots, metrics, paper claims, configuration)
    and print its path.

    Exit codes: 0 written, 2 bad input (not a run directory, a damaged one, or a --html
    file that belongs to a run directory read)."""
    from tiltcli.outputs.report import build_report

    try:
        path = build_report(list(run_dirs), html, corridor=corridor, labels=label)
    except OSError as exc:
        raise UsageError(f"cannot write the report: {exc.strerror or exc}") from None
    typer.echo(str(path))
