"""``tiltcli replay RUN_DIR``: fly a run directory again from its own ``config.toml`` and
say whether the results match (issue 13.2).

The run is flown by the command that made it (from ``run.json``: ``simulate`` for a
conversion or a step run, its estimator and sensor seed in the ``[simulate]`` table of
``config.toml``; ``gust`` for a gust, a turbulence run or a whole campaign, whose settings
are the ``[gust]`` table; ``sweep tilt-rate``, its rates in ``[sweep]``) with ``--config
RUN_DIR/config.toml`` and nothing else, into a folder of its own. Then every result file
of the original is compared with the new one: CSV and TOML byte for byte, JSON value for
value (the ``refly`` command lines of a campaign's worst runs name the command typed, so
they are left out). Exit 0: every file matches; 1: a file differs; 2: not a run directory
or not one that can be flown again.
"""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Annotated, Any

import typer

from tiltcli.cli import common
from tiltcli.cli.common import UsageError, named

RESULT_FILES = (
    "config.toml",
    "metrics.json",
    "timeseries.csv",
    "runs.csv",
    "summary.json",
    "max_gust.json",
    "sweep.csv",
    "sweep.json",
)
"""Files compared (those of them the original holds)."""
IGNORED_KEYS = frozenset({"refly"})
"""JSON keys that name the command typed, not a result."""

RunDirArg = Annotated[
    Path,
    typer.Argument(
        metavar="RUN_DIR",
        help="The run directory to fly again.",
        file_okay=False,
        show_default=False,
    ),
]
KeepOpt = Annotated[
    Path | None,
    typer.Option(
        "--out",
        "-o",
        metavar="DIR",
        help="Keep the re-flown run directory here (default: a temporary folder, removed).",
    ),
]
ReplayQuietOpt = Annotated[bool, named("--quiet", "Print only the verdict line.", "-q")]


def flying_command(meta: dict[str, Any], config_text: str) -> list[str]:
    """The command line (after ``tiltcli``) that flies the run of ``run.json`` ``meta``
    from its config.toml alone.

    Raises
    ------
    UsageError
        The run was made by a command whose settings are not all in config.toml.
    """
    kind, command = meta.get("kind"), str(meta.get("command") or "")
    if kind == "gust" or "disturbance" in meta:  # a gust command's (single runs: "step"...)
        return ["gust"]
    if kind == "transition":
        back = meta.get("direction") == "back"
        return ["simulate", "transition", *(["--direction", "back"] if back else [])]
    if kind == "step":
        return ["simulate", "helicopter" if meta.get("mode") == "helicopter" else "fixed-wing"]
    if kind == "sweep":
        if "[sweep]" not in config_text:
            raise UsageError(
                "this sweep's config.toml has no [sweep] table (written before sweeps kept "
                "their rates there): it cannot be flown again from it"
            )
        return ["sweep", "tilt-rate"]
    what = kind or command.split(" ")[1:2] or "?"
    raise UsageError(
        f"replay flies simulate, gust and sweep run directories; this one is {what!r} "
        "(its options are not all in its config.toml)"
    )


def compare_file(name: str, a: Path, b: Path) -> str | None:
    """None when ``a`` and ``b`` (the file ``name`` of two run directories) hold the same
    results, else the first difference in words."""
    if not b.is_file():
        return "missing from the re-flown run"
    if name.endswith(".json"):
        from tiltcli.cli.tables import flat_rows

        fa, fb = (
            dict(
                flat_rows(json.loads(p.read_text(encoding="utf-8")), skip=IGNORED_KEYS, lists=True)
            )
            for p in (a, b)
        )
        keys = [k for k in dict.fromkeys([*fa, *fb]) if fa.get(k, ...) != fb.get(k, ...)]
        if not keys:
            return None
        k = keys[0]
        more = f" (and {len(keys) - 1} more)" if len(keys) > 1 else ""
        return f"{k}: {fa.get(k, 'absent')!r} then, {fb.get(k, 'absent')!r} now{more}"
    ta, tb = a.read_bytes(), b.read_bytes()
    if ta == tb:
        return None
    la, lb = ta.split(b"\n"), tb.split(b"\n")
    line = next((i for i, (x, y) in enumerate(zip(la, lb, strict=False)) if x != y), None)
    if line is None:
        return f"{len(la)} lines then, {len(lb)} now"
    return f"line {line + 1} differs"


def _fly(args: list[str]) -> tuple[int, str]:
    """Run ``tiltcli ARGS`` in this process; (exit code, what it wrote on stderr)."""
    from tiltcli.cli.main import app

    err = io.StringIO()
    argv, sys.argv = sys.argv, ["tiltcli", *args]  # run.json records the command flown
    try:
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            code = typer.main.get_command(app).main(args, "tiltcli", standalone_mode=False)
    except SystemExit as exc:  # pragma: no cover - commands raise typer.Exit
        code = exc.code
    finally:
        sys.argv = argv
    return (code if isinstance(code, int) else 0), err.getvalue()


@common.guarded
def replay(
    run_dir: RunDirArg,
    out: KeepOpt = None,
    quiet: ReplayQuietOpt = False,
    format_: common.TableFormatOpt = common.TableFormat.table,
) -> None:
    """Fly RUN_DIR again from its own config.toml (the command that made it, nothing but
    --config RUN_DIR/config.toml) and compare every result file: config.toml,
    metrics.json, timeseries.csv, runs.csv, summary.json, max_gust.json, sweep.csv,
    sweep.json (JSON value by value, the rest byte by byte). -f json: {"command",
    "match", "files": {name: null when it matches, else the first difference}}.

    Exit codes: 0 every file matches, 1 a file differs, 2 bad input (not a run directory,
    or not one that can be flown again: corridor, tune-check, fault, linearise)."""
    from tiltcli.outputs.rundir import check_target, read_run_dir

    original = read_run_dir(run_dir)
    args = flying_command(original.meta, original.config_text)
    summary = run_dir / "summary.json"
    if summary.is_file() and '"complete": false' in summary.read_text(encoding="utf-8"):
        raise UsageError(
            f"{run_dir} holds an interrupted campaign: finish it with tiltcli gust --resume "
            "first, then replay it"
        )
    estimated = any(c.startswith("est_") for c in original.timeseries or {})
    if args[0] == "simulate" and estimated and "[simulate]" not in original.config_text:
        raise UsageError(
            f"{run_dir} was flown with an estimator (est_* columns) but its config.toml has "
            "no [simulate] table (written before simulate kept --estimator and "
            "--sensor-seed there): it cannot be flown again from it"
        )
    if not (run_dir / "config.toml").is_file():
        raise UsageError(f"{run_dir} has no config.toml: it cannot be flown again")
    if out is not None:
        check_target(out)
    tmp = Path(tempfile.mkdtemp(prefix="tiltcli-replay-"))
    target = out if out is not None else tmp / "run"
    try:
        argv = [*args, "--config", str(run_dir / "config.toml"), "--out", str(target), "-q"]
        code, err = _fly(argv)
        if code == 2 or not (target / "run.json").is_file():
            first = next((ln for ln in err.splitlines() if ln.startswith("error:")), err.strip())
            raise UsageError(f"{run_dir} could not be flown again: {first.removeprefix('error: ')}")
        names = [n for n in RESULT_FILES if (run_dir / n).is_file()]
        diffs = {n: compare_file(n, run_dir / n, target / n) for n in names}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    how = " ".join(["tiltcli", *args])
    if format_ is common.TableFormat.json:
        bad = sum(d is not None for d in diffs.values())
        common.print_json({"command": how, "match": not bad, "files": diffs})
        if bad:
            raise typer.Exit(1)
        return
    _report(diffs, how, quiet, out)


def _report(diffs: dict[str, str | None], how: str, quiet: bool, kept: Path | None) -> None:
    bad = {n: d for n, d in diffs.items() if d is not None}
    if not quiet:
        for name, diff in diffs.items():
            typer.echo(f"  {name}: {'same' if diff is None else 'DIFFERS, ' + diff}")
        if kept is not None:
            typer.echo(f"re-flown run directory: {kept}")
    if bad:
        typer.echo(f"replay ({how}): {len(bad)} of {len(diffs)} files differ")
        raise typer.Exit(1)
    typer.echo(f"replay ({how}): all {len(diffs)} files match")
