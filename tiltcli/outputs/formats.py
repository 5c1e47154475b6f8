"""Text formats of a run directory's files: JSON, the time-series CSV and row tables.

The time-series columns, their order and their units come from the one table of
columns, :mod:`tiltcli.sim.columns`: nothing here lists column names.
"""

from __future__ import annotations

import contextlib
import gc
import json
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from tiltcli.sim.columns import ESTIMATE_COLUMNS, NAMES

STRING_COLUMNS = frozenset({"mode"})
"""Columns written and read as text."""

#: numeric columns of the table, in the table's order (``mode`` goes last, after extras)
NUMERIC_NAMES = tuple(n for n in NAMES if n not in STRING_COLUMNS)
#: optional columns (estimator loop), in the table's order
EXTRA_NAMES = tuple(c.name for c in ESTIMATE_COLUMNS)


NULL_REASONS_KEY = "null_reasons"
"""Top-level key of a JSON object that lists the values written as null because they
were not finite numbers (dotted path -> why)."""


def _clean(value: Any, path: str = "", reasons: dict[str, str] | None = None) -> Any:
    if isinstance(value, dict):
        return {k: _clean(v, f"{path}{k}.", reasons) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v, f"{path}{i}.", reasons) for i, v in enumerate(value)]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        if reasons is not None:
            reasons[path.rstrip(".")] = f"not a finite number ({value})"
        return None
    return value


def dumps_json(data: Any) -> str:
    """Strict JSON text of ``data`` (numpy scalars as numbers), indented: NaN and
    infinities become null, and an object gets :data:`NULL_REASONS_KEY` saying which
    values and why (no ``NaN`` / ``Infinity`` tokens, which JSON does not have)."""
    reasons: dict[str, str] = {}
    clean = _clean(data, "", reasons)
    if reasons and isinstance(clean, dict):
        clean[NULL_REASONS_KEY] = reasons
    return json.dumps(clean, indent=2, sort_keys=False, allow_nan=False) + "\n"


def timeseries_header(tables: Sequence[Mapping[str, Any]], extra: Iterable[str] = ()) -> list[str]:
    """Header of ``timeseries.csv``: ``run``, the table's numeric columns, the requested
    optional columns present in the first table (table order), then ``mode``."""
    wanted = set(extra)
    extras = [c for c in EXTRA_NAMES if c in wanted and c in tables[0]]
    extras += sorted(c for c in wanted if c not in EXTRA_NAMES and c in tables[0])
    return ["run", *NUMERIC_NAMES, *extras, "mode"]


CSV_BLOCK_ROWS = 20_000
"""Rows of :func:`timeseries_csv` formatted at a time."""


def timeseries_csv(tables: Sequence[Mapping[str, Any]], extra: Iterable[str] = ()) -> str:
    """CSV text of one or several runs (``run`` column first, ``mode`` last): the
    :func:`timeseries_csv_parts` joined."""
    return "".join(timeseries_csv_parts(tables, extra))


def timeseries_csv_parts(
    tables: Sequence[Mapping[str, Any]], extra: Iterable[str] = ()
) -> list[str]:
    """The CSV text of :func:`timeseries_csv` in pieces of :data:`CSV_BLOCK_ROWS` rows
    (the header first): a long run's file is written piece by piece, never joined.

    Numbers are written with ``%.10g``; one ``%`` format string per row (the same bytes
    as formatting each value, about twice as fast).
    """
    header = timeseries_header(tables, extra)
    numeric = header[1:-1]
    row_format = "%d," + "%.10g," * len(numeric) + "%s"
    parts = [",".join(header) + "\n"]
    with gc_paused():  # millions of short-lived lists and no cycles: collections only cost
        for k, tb in enumerate(tables):
            values = np.column_stack([np.asarray(tb[c], float) for c in numeric])
            modes = np.asarray(tb["mode"]).astype(str).tolist()
            # in blocks: one ``tolist`` of a long run holds the interpreter for seconds (a
            # 20000 s run: 19 s, Ctrl-C unanswered) and its Python floats take gigabytes
            for first in range(0, len(values), CSV_BLOCK_ROWS):
                block = values[first : first + CSV_BLOCK_ROWS].tolist()
                mode = modes[first : first + CSV_BLOCK_ROWS]
                rows = (row_format % (k, *row, m) for row, m in zip(block, mode, strict=True))
                parts.append("\n".join(rows) + "\n")
    return parts


@contextlib.contextmanager
def gc_paused() -> Iterator[None]:
    """Python's cyclic garbage collector paused for the block, and put back as it was
    after: rerun's import and a recording allocate some 35 000 tracked objects, hardly any
    of them garbage, which set off about 90 collections (one of them full) that cost a
    conversion's recording 0.05 to 0.09 s; the CSV's rows are millions of short-lived
    lists."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def rows_csv(rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> str:
    """CSV text of a list of records (``runs.csv``, ``sweep.csv``): None as an empty cell."""
    lines = [",".join(columns)]
    lines.extend(",".join("" if r.get(c) is None else str(r.get(c)) for c in columns) for r in rows)
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------
# Units of table columns, and the Parquet form of the CSV tables
# --------------------------------------------------------------------------------------

_SUFFIX_UNITS = (
    ("_deg_s", "deg/s"),
    ("_rad_s", "rad/s"),
    ("_m_s", "m/s"),
    ("_pct", "%"),
    ("_ratio", "-"),
    ("_deg", "deg"),
    ("_db", "dB"),
    ("_s", "s"),
    ("_m", "m"),
    ("_n", "N"),
)
"""Unit of a column not in the table of recorded columns, from its name's suffix (the
naming rule every metric follows: ``max_altitude_deviation_m``, ``peak_f1_ratio``)."""


def unit_for(name: str) -> str:
    """Unit of a column or metric: the table of recorded columns
    (:func:`tiltcli.sim.columns.unit_of`), else the name's suffix (:data:`_SUFFIX_UNITS`),
    else ``''`` (a count, a flag, a label)."""
    from tiltcli.sim.columns import unit_of

    unit = unit_of(name)
    if unit is not None:
        return unit
    parent, _, leaf = name.rpartition(".")
    if leaf == "steady_state_error" and parent.rsplit(".", 1)[-1] in _AXIS_UNITS:
        return _AXIS_UNITS[parent.rsplit(".", 1)[-1]]  # a step metric: the axis's unit
    return next((u for suffix, u in _SUFFIX_UNITS if leaf.endswith(suffix)), "")


_AXIS_UNITS = {"altitude": "m", "pitch": "deg"}
"""Unit of a step run's ``<axis>.steady_state_error`` (the step's own unit)."""


def readable_header(name: str) -> str:
    """``max_altitude_deviation_m`` -> ``max altitude deviation [m]``: the name without
    its unit suffix, words spaced, the unit in brackets (a ratio keeps its word:
    ``peak f1 ratio [-]``)."""
    unit = unit_for(name)
    leaf = name
    for suffix, u in _SUFFIX_UNITS:
        if u == unit and leaf.endswith(suffix) and suffix not in ("_ratio", "_pct"):
            leaf = leaf[: -len(suffix)]
            break
    words = leaf.replace("_", " ").strip()
    return f"{words} [{unit}]" if unit else words


class FormatError(ValueError):
    """A file format cannot be written here (one line; the CLI exits 2)."""


PARQUET_MISSING = (
    "Parquet needs pyarrow, which is not installed: pip install pyarrow "
    "(it comes with rerun-sdk; 'pip install tiltcli' installs it)"
)


def require_pyarrow() -> Any:
    """The ``pyarrow`` module, or :class:`FormatError` saying how to install it."""
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError:
        raise FormatError(PARQUET_MISSING) from None
    return pyarrow


PARQUET_META_KEY = b"tiltcli"
"""Schema metadata key of a Parquet file tiltcli wrote (JSON: source file, units)."""


def arrow_table(columns: Mapping[str, Any], source: str, labels: Sequence[str] = ()) -> Any:
    """A pyarrow Table of typed columns (numpy arrays or lists; None is null), each field
    with its unit (and description) in the field metadata, and the table's metadata under
    :data:`PARQUET_META_KEY`: the file it was made from and every column's unit."""
    pa = require_pyarrow()
    from tiltcli.sim.columns import ALL_BY_NAME

    arrays, fields = [], []
    for name, values in columns.items():
        big = isinstance(values, list) and any(isinstance(v, int) and v >= 2**63 for v in values)
        arr = pa.array(values, type=pa.uint64() if big else None)
        col = ALL_BY_NAME.get(name)
        arrays.append(arr)
        meta = {b"unit": unit_for(name).encode()}
        if col is not None and col.description:
            meta[b"description"] = col.description.encode()
        fields.append(pa.field(name, arr.type, nullable=True, metadata=meta))
    info = {
        "source": source,
        "units": {n: unit_for(n) for n in columns},
        "labels": list(labels),
    }
    meta = {PARQUET_META_KEY: json.dumps(info, sort_keys=True).encode()}
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=meta))


def write_parquet(table: Any, path: Any) -> None:
    """Write a pyarrow Table as Parquet (zstd, no pandas index, statistics on)."""
    require_pyarrow()
    import pyarrow.parquet as pq

    pq.write_table(table, str(path), compression="zstd")


def timeseries_arrow(columns: Mapping[str, np.ndarray], labels: Sequence[str] = ()) -> Any:
    """The time series (as :func:`tiltcli.outputs.rundir.read_timeseries` reads
    ``timeseries.csv``) as a pyarrow Table: ``run`` int64, ``mode`` string, every other
    column float64 with the CSV's values to the bit."""
    out: dict[str, Any] = {}
    for name, values in columns.items():
        arr = np.asarray(values)
        if name == "run":
            out[name] = arr.astype(np.int64)
        elif arr.dtype.kind in "fiu":
            out[name] = arr.astype(np.float64)
        else:
            out[name] = arr.astype(str).tolist()
    return arrow_table(out, "timeseries.csv", labels)


def typed_column(values: Sequence[str]) -> list[Any] | np.ndarray:
    """One runs.csv column in its type: bool (True/False), int64, float64 (an empty cell
    is null, ``nan`` NaN), else text (an empty cell is null)."""
    present = [v for v in values if v != ""]
    if present and all(v in ("True", "False") for v in present):
        return [None if v == "" else v == "True" for v in values]
    try:
        if present and all(str(int(v)) == v for v in present):
            ints = [None if v == "" else int(v) for v in values]
            low, high = min(i for i in ints if i is not None), max(i for i in ints if i is not None)
            if low >= -(2**63) and high < 2**63:
                return ints  # int64
            if low >= 0 and high < 2**64:  # seeds: uint64
                return np.array(ints, dtype=np.uint64) if None not in ints else ints
            return [None if v == "" else v for v in values]  # beyond 64 bits: text
    except ValueError:
        pass
    try:
        return [None if v == "" else float(v) for v in values]
    except ValueError:
        return [None if v == "" else v for v in values]


def rows_arrow(header: Sequence[str], body: Sequence[Sequence[str]], source: str) -> Any:
    """A row table (``runs.csv``) read as text cells, as a typed pyarrow Table."""
    cols = list(zip(*body, strict=True)) if body else [() for _ in header]
    typed = {name: typed_column(list(v)) for name, v in zip(header, cols, strict=True)}
    return arrow_table(typed, source)
