"""The run directory: its one writer (:class:`RunDir`) and its one reader (:func:`read_run_dir`).

A run directory holds ``run.json`` (identity, with the marker ``"tiltcli_run_dir": 1``),
``config.toml`` (the resolved config), ``timeseries.csv`` (one row per recorded sample, a
``run`` column for batches), ``metrics.json`` and, as a command asks, figures, tables,
``.rrd`` recordings and ``report.html``.

Writing rules (never delete what tiltcli did not write):

* files are written into a partial folder private to the process (``.<name>.<pid>-<hex>
  .partial`` next to the target, created exclusively with ``mkdir``) and published at
  the end of the ``with`` block; on an exception or Ctrl-C the partial folder (and any
  parent folder this run created) is removed and the exception goes on;
* a target that does not exist, or an empty folder, is published by one ``rename``: of
  two processes publishing the same path one wins, the other is refused;
* a target that is not empty is refused unless it is a tiltcli run directory (its
  ``run.json`` carries the marker) and ``overwrite`` is given; then only the files tiltcli
  writes are replaced (under a lock on the folder, ``run.json`` last) and a user's own
  files survive;
* ``.``, ``..``, ``~``, a symlink (dangling or not), a path under a file, an existing file,
  a name too long for its partial folder and an unwritable place are refused with one
  line (:class:`RunDirError`), before anything is created.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import json
import os
import re
import secrets
import shutil
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from tiltcli.outputs.formats import STRING_COLUMNS, dumps_json
from tiltcli.outputs.split import split_runs

MARKER_KEY = "tiltcli_run_dir"
"""Key of ``run.json`` that says tiltcli wrote the folder (value: the layout version)."""
MARKER_VALUE = 1

NAME_MAX = 255
"""Longest file name in bytes (ext4, xfs, btrfs, APFS, NTFS)."""

_FIGURES = ("corridor", "sweep", "campaign", "poles", "decision", "decision_turbulence")
TILTCLI_FILES = frozenset(
    [f"{t}.{ext}" for t in ("timeseries", "sweep", "runs") for ext in ("csv", "parquet", "mat")]
    + [f"{f}.{ext}" for f in (*_FIGURES, "pareto") for ext in ("png", "svg")]
    + ["run.json", "config.toml", "metrics.json", "corridor.json", "sweep.json", "summary.json"]
    + ["max_gust.json", "tune-check.json", "report.html", "run.rrd", "faults.csv"]
    + ["probabilities.csv", "linear-model.json", "linear-model.mat", "optimize.json"]
    + ["optimize.png", "pareto.json", "pareto.csv"]
)
"""Files a tiltcli command writes at the top of a run directory (``--overwrite`` replaces
these and nothing else)."""
_TILTCLI_FILE_RE = re.compile(r"run-\d{3,}\.rrd|timeseries-\d{3,}\.csv")
TILTCLI_FOLDER = "rerun"
"""Folder of per-run recordings; only ``*.rrd`` files named by tiltcli are replaced in it."""
_TILTCLI_RRD_RE = re.compile(r"(run|rate)-\d+\.rrd")


class RunDirError(ValueError):
    """A run directory cannot be written or read (one-line message, exit code 2)."""


def _is_tiltcli_file(name: str) -> bool:
    return name in TILTCLI_FILES or bool(_TILTCLI_FILE_RE.fullmatch(name))


def _suffix() -> str:
    return secrets.token_hex(3)


def default_run_dir(command: str, root: Path | None = None) -> Path:
    """``reports/<command>-<UTC time>-<6 hex>``: two runs in the same second get different
    names (:class:`RunDir` also draws again when a default name is taken, and publishing
    never replaces an existing folder)."""
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    return (root or Path("reports")) / f"{command}-{stamp}-{_suffix()}"


def is_run_dir(path: Path) -> bool:
    """Whether ``path`` is a folder whose ``run.json`` carries the tiltcli marker."""
    meta = Path(path) / "run.json"
    if meta.is_symlink() or not meta.is_file():
        return False
    try:
        data = json.loads(meta.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return isinstance(data, dict) and data.get(MARKER_KEY) == MARKER_VALUE


def _partial_name(name: str) -> str:
    return f".{name}.{os.getpid()}-{secrets.token_hex(4)}.partial"


def check_target(path: Path, overwrite: bool = False) -> None:
    """Refuse a run-directory target the writing rules forbid (see the module docstring).

    Raises
    ------
    RunDirError
        With one line naming the path and the reason.
    """
    text = str(path)
    if text.startswith("~"):
        raise RunDirError(f"run directory {text!r}: '~' is not expanded here; give a full path")
    if path.name in ("", ".", ".."):
        raise RunDirError(f"run directory {text!r}: name a new folder, not {text!r}")
    absolute = Path(os.path.abspath(path))
    if absolute == Path(absolute.anchor) or absolute == Path.home():
        raise RunDirError(f"run directory {text!r}: name a new folder, not {absolute}")
    if os.path.islink(path):
        raise RunDirError(f"run directory {path} is a symbolic link: name a real folder")
    size = len(os.fsencode(_partial_name(path.name)))
    if len(os.fsencode(path.name)) > NAME_MAX or size > NAME_MAX:
        raise RunDirError(
            f"run directory name is too long ({len(os.fsencode(path.name))} bytes; at most "
            f"{NAME_MAX - (size - len(os.fsencode(path.name)))} so its partial folder fits)"
        )
    for parent in absolute.parents:
        if os.path.lexists(parent):
            if not parent.is_dir():
                raise RunDirError(f"cannot write run directory {path}: {parent} is not a folder")
            break
    if not os.path.lexists(path):
        return
    if not path.is_dir():
        raise RunDirError(f"run directory {path} exists and is not a folder")
    _check_replaceable(path, overwrite)


def _check_replaceable(path: Path, overwrite: bool) -> None:
    try:
        empty = not os.listdir(path)
    except OSError as exc:
        raise RunDirError(f"cannot read run directory {path}: {exc.strerror}") from None
    if empty:
        return
    if not is_run_dir(path):
        raise RunDirError(
            f"{path} is not empty and is not a tiltcli run directory: nothing was written "
            "(choose another --out)"
        )
    if not overwrite:
        raise RunDirError(
            f"{path} is a tiltcli run directory already: add --overwrite to replace its files"
        )
    if not os.access(path, os.W_OK | os.X_OK):
        raise RunDirError(
            f"cannot replace the files of {path}: permission denied; nothing was replaced"
        )


class RunDir:
    """Collects files in a private partial folder and publishes them as one run directory.

    Use as a context manager::

        with RunDir(path, overwrite=False) as rd:
            rd.write_json("run.json", identity)
            rd.write_text("config.toml", text)
            plot(rd.file("figure.png"))
        final = rd.path

    Parameters
    ----------
    path
        The run directory to publish; None for :func:`default_run_dir` of ``command``.
    overwrite
        Replace the tiltcli files of an existing tiltcli run directory.
    add
        Add files to a run directory already published (with ``overwrite``: figures drawn
        after the results), keeping its other files.
    command
        Name stem of the default folder.

    Raises
    ------
    RunDirError
        When the target is refused (see :func:`check_target`) or cannot be created.
    """

    def __init__(
        self,
        path: Path | None,
        *,
        overwrite: bool = False,
        command: str = "run",
        add: bool = False,
    ):
        self._default = path is None
        self._add = add
        self._command = command
        self.path = Path(path) if path is not None else default_run_dir(command)
        for _ in range(8):
            if not self._default or not os.path.lexists(self.path):
                break
            self.path = default_run_dir(command)
        self.overwrite = overwrite
        check_target(self.path, overwrite)
        self._created_parents: list[Path] = []
        self._make_parents(self.path.parent)
        self.tmp = self.path.parent / _partial_name(self.path.name)
        for attempt in range(2):
            try:
                os.mkdir(self.tmp)
                break
            except FileNotFoundError:
                if attempt == 0:  # a parent another run made was removed meanwhile
                    self._make_parents(self.path.parent)
                    continue
                self._remove_parents()
                raise RunDirError(f"cannot create run directory {self.path}") from None
            except OSError as exc:
                self._remove_parents()
                msg = f"cannot create run directory {self.path}: {exc.strerror}"
                raise RunDirError(msg) from None
        self._open = True

    # -- context manager -----------------------------------------------------------------
    def __enter__(self) -> RunDir:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *_: object) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()

    # -- writing -------------------------------------------------------------------------
    def file(self, name: str) -> Path:
        """Where to write ``name`` (inside the partial folder)."""
        return self.tmp / name

    def write_text(self, name: str, text: str | Sequence[str]) -> None:
        """Write ``text``, or its pieces one after the other, each in pieces of 16 MiB at
        most (a signal is answered between them)."""
        with open(self.tmp / name, "w", encoding="utf-8", newline="\n") as fh:
            for part in [text] if isinstance(text, str) else text:
                for first in range(0, len(part), 1 << 24):
                    fh.write(part[first : first + (1 << 24)])

    def write_json(self, name: str, data: Any) -> None:
        """Write JSON; ``run.json`` gets the tiltcli marker."""
        if name == "run.json" and isinstance(data, Mapping):
            data = {**data, MARKER_KEY: MARKER_VALUE}
        self.write_text(name, dumps_json(data))

    # -- publishing ----------------------------------------------------------------------
    def commit(self) -> Path:
        """Publish the partial folder as :attr:`path` (see the module docstring)."""
        if not self._open:
            return self.path
        try:
            for _ in range(8):
                if self._publish():
                    break
                # a default name taken meanwhile: pick another one
                self.path = default_run_dir(self._command, self.path.parent)
        except BaseException:
            self.abort()
            raise
        self._open = False
        return self.path

    def _publish(self) -> bool:
        if os.path.lexists(self.path) and not _empty_dir(self.path):
            if self._default:
                return False
            check_target(self.path, self.overwrite)
            with _locked(self.path):
                check_target(self.path, self.overwrite)
                try:
                    _merge(self.tmp, self.path, keep_others=self._add)
                except OSError as exc:
                    raise RunDirError(
                        f"replacing the files of {self.path} failed part-way "
                        f"({exc.strerror}): it may mix old and new files"
                    ) from None
            shutil.rmtree(self.tmp, ignore_errors=True)
            return True
        try:
            os.rename(self.tmp, self.path)
        except OSError as exc:
            if exc.errno not in (errno.EEXIST, errno.ENOTEMPTY, errno.ENOTDIR, errno.EISDIR):
                raise RunDirError(
                    f"cannot publish run directory {self.path}: {exc.strerror}"
                ) from None
            if self._default:
                return False
            raise RunDirError(
                f"{self.path} was written by another process meanwhile: nothing was written"
            ) from None
        return True

    def abort(self) -> None:
        """Remove the partial folder (ours: created exclusively by this object)."""
        if self._open:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self._remove_parents()
            self._open = False

    def _make_parents(self, parent: Path) -> None:
        missing = []
        p = parent
        while not os.path.lexists(p) and p != p.parent:
            missing.append(p)
            p = p.parent
        for folder in reversed(missing):
            try:
                os.mkdir(folder)
            except FileExistsError:
                continue
            except OSError as exc:
                self._remove_parents()
                raise RunDirError(f"cannot create folder {folder}: {exc.strerror}") from None
            self._created_parents.append(folder)

    def _remove_parents(self) -> None:
        for folder in reversed(self._created_parents):
            with contextlib.suppress(OSError):
                os.rmdir(folder)  # only if still empty
        self._created_parents.clear()


def _empty_dir(path: Path) -> bool:
    try:
        return path.is_dir() and not path.is_symlink() and not os.listdir(path)
    except OSError:
        return False


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    """An exclusive lock on a folder (flock on its descriptor; no lock file left)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _merge(src: Path, dst: Path, keep_others: bool = False) -> None:
    """Move the files of ``src`` into the run directory ``dst``, replacing tiltcli's files
    only: stale tiltcli files of the previous run go (unless ``keep_others``: files added
    to a run just published), ``run.json`` comes last."""
    names = sorted(os.listdir(src))
    for name in names:
        target = dst / name
        if os.path.islink(target) or (
            os.path.lexists(target) and target.is_dir() != (src / name).is_dir()
        ):
            raise RunDirError(f"cannot replace {target}: not a file tiltcli wrote")
    for name in [] if keep_others else os.listdir(dst):
        if name not in names and _is_tiltcli_file(name) and name != "run.json":
            _unlink_file(dst / name)
    if not keep_others and TILTCLI_FOLDER not in names and (dst / TILTCLI_FOLDER).is_dir():
        _clear_recordings(dst / TILTCLI_FOLDER, keep=())
    for name in names:
        if name == "run.json":
            continue
        if (src / name).is_dir():
            _merge_folder(src / name, dst / name)
        else:
            os.replace(src / name, dst / name)
    if "run.json" in names:
        os.replace(src / "run.json", dst / "run.json")


def _merge_folder(src: Path, dst: Path) -> None:
    if not os.path.lexists(dst):
        os.rename(src, dst)
        return
    new = os.listdir(src)
    _clear_recordings(dst, keep=new)
    for name in new:
        os.replace(src / name, dst / name)


def _clear_recordings(folder: Path, keep: Any) -> None:
    for name in os.listdir(folder):
        if name not in keep and _TILTCLI_RRD_RE.fullmatch(name):
            _unlink_file(folder / name)
    with contextlib.suppress(OSError):
        os.rmdir(folder)  # only if nothing else is in it


def _unlink_file(path: Path) -> None:
    if path.is_file() and not path.is_symlink():
        path.unlink()


# --------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunDirectory:
    """The content of one run directory.

    Attributes
    ----------
    path
        The directory.
    meta
        ``run.json``.
    config_text
        ``config.toml`` as text ('' when absent).
    metrics
        ``metrics.json`` or None when absent.
    timeseries
        Column name -> 1-D array (``mode`` as strings), or None when absent.
    corridor
        ``corridor.json`` or None.
    """

    path: Path
    meta: dict[str, Any]
    config_text: str
    metrics: dict[str, Any] | None
    timeseries: dict[str, np.ndarray] | None
    corridor: dict[str, Any] | None

    @property
    def name(self) -> str:
        """Directory name, used as the run's label in comparisons."""
        return self.path.resolve().name or str(self.path)

    @property
    def kind(self) -> str:
        """``transition``, ``step``, ``corridor``, ... (from run.json)."""
        return str(self.meta.get("kind") or "")

    def config(self) -> dict[str, Any]:
        """``config.toml`` parsed ({} when absent or malformed)."""
        import tomllib

        try:
            return tomllib.loads(self.config_text)
        except tomllib.TOMLDecodeError:
            return {}

    def batch_labels(self) -> dict[int, str]:
        """Batch run index -> label, from run.json ``runs``."""
        out: dict[int, str] = {}
        for k, entry in enumerate(self.meta.get("runs") or []):
            if isinstance(entry, Mapping):
                out[int(entry.get("run", k))] = str(entry.get("label", f"run {k}"))
        return out

    def batch_runs(self) -> list[tuple[int, str, dict[str, np.ndarray]]]:
        """(run index, label, columns) per batch run of the time series."""
        if self.timeseries is None:
            return []
        labels = self.batch_labels()
        return [(r, labels.get(r, f"run {r}"), cols) for r, cols in split_runs(self.timeseries)]


_META_STRINGS = ("kind", "mode", "direction", "command", "aircraft_name", "config_hash")


def _check_meta(meta: Mapping[str, Any], path: Path) -> None:
    """The fields of ``run.json`` a reader relies on have their types (a hand-edited file
    is refused, one line, not read as something else)."""
    for key in _META_STRINGS:
        value = meta.get(key)
        if value is not None and not isinstance(value, str):
            raise RunDirError(f"{path}: {key} must be a string (got {type(value).__name__})")
    runs = meta.get("runs")
    if runs is not None and not (
        isinstance(runs, list)
        and all(
            isinstance(r, Mapping)
            and isinstance(r.get("run", 0), int)
            and not isinstance(r.get("run", 0), bool)
            for r in runs
        )
    ):
        raise RunDirError(f"{path}: runs must be a list of {{run, label}} objects")


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise RunDirError(f"{path}: invalid JSON at line {exc.lineno}: {exc.msg}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RunDirError(f"{path}: cannot read ({exc.__class__.__name__})") from None


def _read_object(path: Path) -> dict[str, Any]:
    data = _read_json(path)
    if not isinstance(data, dict):
        raise RunDirError(f"{path}: expected a JSON object")
    return data


def read_rows(path: Path, needs: str | None = "time_s") -> tuple[list[str], list[list[str]]]:
    """The header and the rows of a CSV table tiltcli wrote (``needs``: a column the header
    must hold), refused with one line when unreadable, ragged, truncated or without it."""
    import io

    try:
        with path.open(newline="", encoding="utf-8") as f:
            text = f.read()
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        detail = str(exc)[:120]
        raise RunDirError(f"{path}: cannot read ({exc.__class__.__name__}: {detail})") from None
    if not rows or not any(h.strip() for h in rows[0]):
        raise RunDirError(f"{path}: empty file (expected a header row)")
    header = [h.strip() for h in rows[0]]
    if len(set(header)) != len(header):
        raise RunDirError(f"{path}: duplicate column names in the header")
    if needs is not None and needs not in header:
        raise RunDirError(f"{path}: no {needs} column in the header")
    body = [r for r in rows[1:] if r]
    truncated = f"{path}: truncated (the last line has no end; tiltcli ends every line)"
    for lineno, r in enumerate(body, start=2):
        if len(r) != len(header) and text and not text.endswith("\n") and lineno == len(body) + 1:
            raise RunDirError(truncated)
        if len(r) != len(header):
            raise RunDirError(f"{path}: line {lineno} has {len(r)} fields, expected {len(header)}")
    if text and not text.endswith("\n"):
        raise RunDirError(truncated)
    return header, body


def read_timeseries(path: Path) -> dict[str, np.ndarray]:
    """Read ``timeseries.csv`` into column arrays (numpy and csv, no pandas).

    Returns
    -------
    dict of str to numpy.ndarray
        float64 columns (``run`` as int64; empty cells as NaN); ``mode`` and any
        non-numeric column as str arrays.

    Raises
    ------
    RunDirError
        Missing file, no header, ragged rows, no ``time_s`` column or a bad ``run``.
    """
    path = Path(path)
    header, body = read_rows(path)
    columns = list(zip(*body, strict=True)) if body else [() for _ in header]
    out: dict[str, np.ndarray] = {}
    for name, values in zip(header, columns, strict=True):
        if name in STRING_COLUMNS:
            out[name] = np.array(values, dtype=str)
            continue
        try:
            arr = np.array([v if v.strip() else "nan" for v in values], dtype=np.float64)
        except ValueError:
            out[name] = np.array(values, dtype=str)
            continue
        if name == "run":
            if not np.all(np.isfinite(arr)) or not np.all(arr == np.round(arr)):
                raise RunDirError(f"{path}: column run must hold integers")
            out[name] = arr.astype(np.int64)
        else:
            out[name] = arr
    if out["time_s"].dtype.kind != "f":
        raise RunDirError(f"{path}: column time_s must be numeric")
    return out


#: what the report draws from a corridor.json (:func:`tiltcli.outputs.plots.corridor_plot`)
CORRIDOR_KEYS = ("speed_m_s", "tilt_min_deg", "tilt_max_deg")


def read_run_dir(path: Path, corridor_path: Path | None = None) -> RunDirectory:
    """Read a run directory.

    Parameters
    ----------
    path
        The run directory (must hold ``run.json``).
    corridor_path
        A ``corridor.json`` to use instead of the one in the directory.

    Raises
    ------
    RunDirError
        The directory or ``run.json`` is missing, or a file is malformed.
    """
    path = Path(path)
    if not path.exists():
        raise RunDirError(f"run directory {path} does not exist")
    if not path.is_dir():
        raise RunDirError(f"{path} is not a directory (expected a run directory)")
    if not (path / "run.json").is_file():
        raise RunDirError(f"{path} is not a run directory: no run.json")
    meta = _read_object(path / "run.json")
    _check_meta(meta, path / "run.json")
    config_path = path / "config.toml"
    try:
        config_text = config_path.read_text(encoding="utf-8") if config_path.is_file() else ""
    except (OSError, UnicodeDecodeError) as exc:
        raise RunDirError(f"{config_path}: cannot read ({exc.__class__.__name__})") from None
    metrics_path = path / "metrics.json"
    metrics = _read_object(metrics_path) if metrics_path.is_file() else None
    ts_path = path / "timeseries.csv"
    timeseries = read_timeseries(ts_path) if ts_path.is_file() else None
    cpath = Path(corridor_path) if corridor_path is not None else path / "corridor.json"
    if corridor_path is not None and not cpath.is_file():
        raise RunDirError(f"corridor file {cpath} does not exist")
    corridor = _read_object(cpath) if cpath.is_file() else None
    lacks = [k for k in CORRIDOR_KEYS if corridor is not None and k not in corridor]
    if lacks:
        raise RunDirError(
            f"{cpath} is not a corridor.json that tiltcli corridor wrote (no {', '.join(lacks)})"
        )
    if timeseries is not None and timeseries["time_s"].shape[0] == 0:
        raise RunDirError(f"{ts_path}: no data rows")
    return RunDirectory(path, meta, config_text, metrics, timeseries, corridor)


_INT_RE = re.compile(r"-?\d+")


def _cell(text: str) -> Any:
    """A ``runs.csv`` cell as the value :func:`tiltcli.outputs.formats.rows_csv` wrote:
    empty -> None, ``True``/``False`` -> bool, integers, floats, else the text."""
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    if _INT_RE.fullmatch(text):
        return int(text)
    try:
        return float(text)
    except ValueError:
        return text


def read_rows_csv(path: Path) -> tuple[list[str], list[dict[str, Any]]]:
    """Read a ``runs.csv`` back into the rows it was written from: the columns and one
    dict per row, each cell as it was before writing (see :func:`_cell`). The rows are
    written again and compared with the file: a file that would not come back the same
    bytes (edited by hand, or not tiltcli's) is refused.

    Raises
    ------
    RunDirError
        Unreadable, truncated, ragged, or not what tiltcli writes.
    """
    from tiltcli.outputs.formats import rows_csv

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RunDirError(f"{path}: cannot read ({exc.__class__.__name__})") from None
    if not text.endswith("\n"):
        raise RunDirError(f"{path}: truncated (the last line has no end; tiltcli ends every line)")
    lines = text[:-1].split("\n")
    columns = lines[0].split(",")
    if not columns or "run" not in columns:
        raise RunDirError(f"{path}: no run column in the header")
    rows = []
    for lineno, line in enumerate(lines[1:], start=2):
        cells = line.split(",")
        if len(cells) != len(columns):
            raise RunDirError(
                f"{path}: line {lineno} has {len(cells)} fields, expected {len(columns)}"
            )
        rows.append({c: v for c, v in zip(columns, map(_cell, cells), strict=True)})
    if rows_csv(rows, columns) != text or any(not isinstance(r["run"], int) for r in rows):
        raise RunDirError(f"{path}: not a runs.csv as tiltcli writes it (edited?)")
    return columns, rows
