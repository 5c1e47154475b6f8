"""Other forms of a run directory's tables, written into the run directory itself:
Parquet (``timeseries.parquet``, ``runs.parquet``, ``sweep.parquet``), one CSV per run for
PlotJuggler (``timeseries-000.csv`` ...), MATLAB (``timeseries.mat``, or ``runs.mat`` /
``sweep.mat`` for a campaign's or a sweep's row table; scipy.io.savemat).

Every form is made from the CSV file tiltcli wrote, so its numbers are the CSV's to the
bit (the CSV holds 10 significant digits, ``%.10g``) and exporting twice gives the same
values. Writing rules: the folder must be a tiltcli run directory (its ``run.json``
carries the marker); a target file that exists is replaced only when tiltcli wrote it
(a Parquet file with tiltcli's schema metadata, a ``.mat`` file with its ``tiltcli``
variable, a CSV whose header is the one tiltcli writes), else nothing is written; files
go to a partial name first and are renamed into place once all are complete.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tiltcli.outputs.formats import (
    PARQUET_META_KEY,
    FormatError,
    require_pyarrow,
    rows_arrow,
    timeseries_arrow,
    typed_column,
    unit_for,
    write_parquet,
)
from tiltcli.outputs.rundir import RunDirError, is_run_dir, read_rows, read_timeseries

TARGETS = ("parquet", "csv-per-run", "mat")
ROW_TABLES = ("runs", "sweep")
"""Row tables (one row per run) a run directory may hold as ``<name>.csv``."""
"""What ``tiltcli export --to`` writes."""

MAT_MARKER = "tiltcli"
"""Variable of a ``.mat`` file tiltcli wrote (units, labels, source file)."""


def _labels(run_dir: Path) -> dict[int, str]:
    from tiltcli.outputs.rundir import read_run_dir

    return read_run_dir(run_dir).batch_labels() if (run_dir / "run.json").is_file() else {}


# --------------------------------------------------------------------------------------
# The forms
# --------------------------------------------------------------------------------------


def parquet_files(folder: Path, labels: Sequence[str] = ()) -> dict[str, Any]:
    """The Parquet tables of the CSV files in ``folder``: ``timeseries.parquet`` from
    ``timeseries.csv``, ``runs.parquet`` from ``runs.csv``, ``sweep.parquet`` from
    ``sweep.csv`` (name -> pyarrow Table)."""
    require_pyarrow()
    out: dict[str, Any] = {}
    if (folder / "timeseries.csv").is_file():
        cols = read_timeseries(folder / "timeseries.csv")
        out["timeseries.parquet"] = timeseries_arrow(cols, labels)
    for table in ROW_TABLES:
        if (folder / f"{table}.csv").is_file():
            header, body = read_rows(folder / f"{table}.csv", None)
            out[f"{table}.parquet"] = rows_arrow(header, body, f"{table}.csv")
    return out


def write_parquet_beside(folder: Path, labels: Sequence[str] = ()) -> list[str]:
    """Write the Parquet forms of ``folder``'s CSV tables into ``folder`` (a run
    directory's partial folder: used by ``--parquet``). Returns the names written."""
    tables = parquet_files(folder, labels)
    for name, table in tables.items():
        write_parquet(table, folder / name)
    return list(tables)


def per_run_csv(text: str) -> list[tuple[int, str]]:
    """``timeseries.csv`` text split into one CSV per run (PlotJuggler reads one time
    axis per file): the same lines, byte for byte, without the ``run`` field."""
    lines = text.split("\n")
    header = lines[0]
    if not header.startswith("run,"):
        return [(0, text)]
    head = header[len("run,") :]
    runs: dict[int, list[str]] = {}
    for line in lines[1:]:
        if not line:
            continue
        run, _, rest = line.partition(",")
        runs.setdefault(int(run), []).append(rest)
    return [(k, "\n".join([head, *body]) + "\n") for k, body in runs.items()]


def _mat_name(name: str) -> str:
    """A MATLAB identifier for a column (letters first, at most 63 characters)."""
    clean = "".join(c if c.isalnum() or c == "_" else "_" for c in name)
    if not clean or not clean[0].isalpha():
        clean = "c_" + clean
    return clean[:63]


def mat_dict(folder: Path, labels: dict[int, str]) -> tuple[str, dict[str, Any]]:
    """The ``.mat`` content of a run directory: one struct per run (``run_0``, ``run_1``
    ...; one field per column, ``mode`` a cell array of strings) from timeseries.csv, or
    one struct ``runs`` (``sweep``) of columns from runs.csv (sweep.csv); and a
    ``tiltcli`` struct with the units, labels and source file. Returns (file name,
    variables)."""
    from tiltcli.outputs.split import split_runs

    if (folder / "timeseries.csv").is_file():
        cols = read_timeseries(folder / "timeseries.csv")
        out: dict[str, Any] = {}
        for run, part in split_runs(cols):
            out[f"run_{run}"] = {_mat_name(k): _mat_value(v) for k, v in part.items()}
        names = [k for k in cols if k != "run"]
        source, target = "timeseries.csv", "timeseries.mat"
        run_labels = [labels.get(r, f"run {r}") for r, _ in split_runs(cols)]
    elif rows := [t for t in ROW_TABLES if (folder / f"{t}.csv").is_file()]:
        table = runs_columns(folder, rows[0])
        out = {rows[0]: {_mat_name(k): _mat_value(v) for k, v in table.items()}}
        names, source, target = list(table), f"{rows[0]}.csv", f"{rows[0]}.mat"
        run_labels = []
    else:
        raise RunDirError(f"{folder} has no table to export")
    out[MAT_MARKER] = {
        "source": source,
        "units": {_mat_name(n): unit_for(n) for n in names},
        "columns": np.array(names, dtype=object),
        "labels": np.array(run_labels, dtype=object),
    }
    return target, out


def runs_columns(folder: Path, table: str = "runs") -> dict[str, np.ndarray]:
    """A row table (runs.csv, sweep.csv) as typed numpy columns (bool, int64, float64
    with NaN for an empty cell, uint64 seeds, text as object arrays)."""
    header, body = read_rows(folder / f"{table}.csv", None)
    cols = list(zip(*body, strict=True)) if body else [() for _ in header]
    out: dict[str, np.ndarray] = {}
    for name, values in zip(header, cols, strict=True):
        typed = typed_column(list(values))
        if any(v is None for v in typed) and all(
            v is None or (isinstance(v, float | int) and not isinstance(v, bool)) for v in typed
        ):
            out[name] = np.array([np.nan if v is None else v for v in typed], float)
        elif all(isinstance(v, bool) for v in typed):
            out[name] = np.array(typed, bool)
        elif isinstance(typed, np.ndarray):
            out[name] = typed  # uint64 seeds
        elif all(isinstance(v, int) and not isinstance(v, bool) for v in typed):
            out[name] = np.array(typed, np.int64)
        elif all(isinstance(v, float) for v in typed):
            out[name] = np.array(typed, float)
        else:
            out[name] = np.array(["" if v is None else str(v) for v in typed], dtype=object)
    return out


def _mat_value(v: np.ndarray) -> np.ndarray:
    return v.astype(object) if v.dtype.kind in "UO" else v


# --------------------------------------------------------------------------------------
# Exporting into a run directory
# --------------------------------------------------------------------------------------


def _written_by_tiltcli(path: Path) -> bool:
    """Whether an existing export target holds what tiltcli writes there."""
    if path.is_symlink() or not path.is_file():
        return False
    try:
        if path.suffix == ".parquet":
            import pyarrow.parquet as pq

            meta = pq.read_schema(str(path)).metadata or {}
            return PARQUET_META_KEY in meta
        if path.suffix == ".mat":
            import scipy.io

            return any(name == MAT_MARKER for name, _, _ in scipy.io.whosmat(str(path)))
        if path.suffix == ".csv":
            with path.open(encoding="utf-8") as fh:
                first = fh.readline().rstrip("\n").split(",")
            return first[:1] == ["time_s"] and first[-1:] == ["mode"]
    except Exception:  # an unreadable file is not one tiltcli wrote
        return False
    return False


def _check_source(run_dir: Path, to: str) -> None:
    if to not in TARGETS:
        raise FormatError(f"--to must be one of {', '.join(TARGETS)} (got {to!r})")
    if not run_dir.is_dir():
        raise RunDirError(f"{run_dir} is not a directory (expected a tiltcli run directory)")
    if not is_run_dir(run_dir):
        raise RunDirError(
            f"{run_dir} is not a tiltcli run directory (no run.json with the tiltcli "
            "marker): nothing was written"
        )
    has_ts = (run_dir / "timeseries.csv").is_file()
    if to == "csv-per-run" and not has_ts:
        raise RunDirError(f"{run_dir} has no timeseries.csv: no per-run CSV to write")
    if not has_ts and not any((run_dir / f"{t}.csv").is_file() for t in ROW_TABLES):
        raise RunDirError(
            f"{run_dir} has no timeseries.csv, runs.csv or sweep.csv: nothing to export"
        )


def _plan(run_dir: Path, to: str) -> dict[str, Any]:
    """File name -> what to write (a pyarrow Table, text, or .mat variables)."""
    labels = _labels(run_dir)
    if to == "parquet":
        ordered = [labels[k] for k in sorted(labels)]
        return dict(parquet_files(run_dir, ordered))
    if to == "csv-per-run":
        text = (run_dir / "timeseries.csv").read_text(encoding="utf-8")
        return {f"timeseries-{k:03d}.csv": part for k, part in per_run_csv(text)}
    name, variables = mat_dict(run_dir, labels)
    return {name: variables}


def _write(path: Path, content: Any) -> None:
    if isinstance(content, str):
        with open(path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(content)
    elif isinstance(content, dict):
        import scipy.io

        scipy.io.savemat(str(path), content, appendmat=False, do_compression=True, oned_as="column")
    else:
        write_parquet(content, path)


def export_run_dir(run_dir: str | Path, to: str) -> list[Path]:
    """Write another form of a run directory's tables into it (see the module docstring).

    Parameters
    ----------
    run_dir
        A tiltcli run directory.
    to
        ``parquet``, ``csv-per-run`` or ``mat``.

    Returns
    -------
    list of pathlib.Path
        The files written.

    Raises
    ------
    RunDirError
        Not a tiltcli run directory, no table to export, or a target file tiltcli did not
        write (nothing is written then).
    FormatError
        An unknown ``to``, or Parquet without pyarrow.
    """
    run_dir = Path(run_dir)
    _check_source(run_dir, to)
    if to == "parquet":
        require_pyarrow()
    plan = _plan(run_dir, to)
    for name in plan:
        target = run_dir / name
        if os.path.lexists(target) and not _written_by_tiltcli(target):
            raise RunDirError(f"{target} exists and tiltcli did not write it: nothing was written")
    partial: dict[str, Path] = {}
    try:
        for name, content in plan.items():
            tmp = run_dir / f".{name}.{os.getpid()}-{secrets.token_hex(4)}.partial"
            partial[name] = tmp
            _write(tmp, content)
        for name, tmp in partial.items():
            os.replace(tmp, run_dir / name)
    except OSError as exc:
        raise RunDirError(f"cannot write into {run_dir}: {exc.strerror or exc}") from None
    finally:
        for tmp in partial.values():
            with contextlib.suppress(OSError):
                tmp.unlink()
    return [run_dir / name for name in plan]
