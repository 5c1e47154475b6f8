"""``gust`` as a library: discrete gusts, grids of them and Dryden turbulence campaigns."""

from __future__ import annotations

import hashlib
import os
import shlex
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tiltcli.app.common import (
    RunOptions,
    command_line,
    open_run_dir,
    parquet_beside,
    utc_now,
    write_identity,
)
from tiltcli.app.config import config_and_scenario
from tiltcli.app.errors import UsageError
from tiltcli.app.simulate import check_choice

if TYPE_CHECKING:
    import pandas as pd


@dataclass
class CampaignResult:
    """A gust or turbulence campaign (``tiltcli gust``): ``rows`` as ``runs.csv`` (one
    dict per run), ``summary`` as ``summary.json``, the ``spec`` that re-flies it."""

    rows: list[dict[str, Any]]
    summary: dict[str, Any]
    spec: Any = field(repr=False)

    def to_pandas(self) -> pd.DataFrame:
        """The runs table, one row per run, sorted by run."""
        import pandas as pd

        return pd.DataFrame(self.rows)


def campaign(
    config: Any = None,
    *,
    scenario: str = "transition",
    turbulence: str | None = None,
    w20_m_s: float | None = None,
    amplitude_m_s: float = 5.0,
    gradient_m: float = 30.0,
    onset_s: float = 8.0,
    direction: str = "vertical",
    runs: int = 1,
    seed: int = 0,
    amplitudes_m_s: Sequence[float] = (),
    gradients_m: Sequence[float] = (),
    onsets_s: Sequence[float] = (),
    workers: int = 1,
    chunk_size: int = 100,
) -> CampaignResult:
    """A gust campaign, as ``tiltcli gust``: a discrete 1-cosine gust (CS-25.341), a
    grid of them (``amplitudes_m_s`` x ``gradients_m`` x ``onsets_s``) or Dryden
    turbulence (``turbulence`` light/moderate/severe or ``w20_m_s``, ``runs`` seeds).
    A :class:`Setup` passed as ``config`` brings its own scenario.

    Examples
    --------
    >>> import tiltcli
    >>> res = tiltcli.campaign(amplitudes_m_s=[2.0, 4.0])
    >>> res.to_pandas()[["run", "amplitude_m_s", "status"]].values.tolist()
    [[0, 2.0, 'ok'], [1, 4.0, 'ok']]
    >>> res.summary["runs"], res.summary["p_diverged"]
    (2, 0.0)
    """
    from tiltcli.sim import campaign as C
    from tiltcli.sim.requests import GustRequest

    try:  # the checks and messages of tiltcli gust
        request = GustRequest(
            runs=runs,
            seed=seed,
            amplitude_m_s=amplitude_m_s,
            gradient_m=gradient_m,
            onset_s=onset_s,
            w20_m_s=w20_m_s,
            turbulence=turbulence,
            amplitudes_m_s=tuple(amplitudes_m_s),
            gradients_m=tuple(gradients_m),
            onsets_s=tuple(onsets_s),
            chunk_size=chunk_size,
            workers=workers,
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    check_choice("direction", direction, ("vertical", "horizontal"))
    cfg, scn = config_and_scenario(config, scenario)
    _, spec = gust_spec(cfg, scn, request, direction)
    rows = C.run_local(spec, chunk_size, workers)
    return CampaignResult(rows, C.summarise(rows, spec), spec)


def gust_spec(
    cfg: Any,
    scn: Any,
    request: Any,
    direction: str,
    design_gust: bool = False,
    estimator_backend: str = "compiled",
) -> tuple[Any, Any]:
    """The disturbance template and the campaign of a validated
    :class:`tiltcli.sim.requests.GustRequest` on ``scn`` (``design_gust``: the
    CS-25.341(a) amplitude for its gradient at the scenario altitude, F_g = 1)."""
    from tiltcli.sim import campaign as C

    try:
        request.check_scenario(scn.duration_s)
        amp = request.amplitude_m_s
        if design_gust:
            from tiltcli.physics import gusts as G

            velocity = G.design_gust_velocity_m_s(request.gradient_m, scn.altitude_m, 1.0)
            amp = float(G.eas_to_tas(velocity, scn.altitude_m))
        dist = C.Disturbance(
            kind="dryden" if request.dryden else "discrete",
            direction=direction,  # type: ignore[arg-type]
            amplitude_m_s=amp,
            gradient_m=request.gradient_m,
            onset_s=request.onset_s,
            severity=request.turbulence,
            w20_m_s=request.w20_m_s,
        )
        options = request.campaign_options()
        return dist, C.make_spec(cfg, scn, dist, estimator_backend=estimator_backend, **options)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


@dataclass(frozen=True)
class Partial:
    """An interrupted campaign's run directory: its run.json and the rows flown."""

    meta: dict[str, Any]
    rows: list[dict[str, Any]]


JOURNAL = ".chunks"
"""Folder of a campaign's run directory holding the chunks flown since ``runs.csv`` was
last written: one JSON file per chunk (the SHA-256 of its JSON on the first line: a chunk
cut short or edited is refused), each written atomically and synced to disk as the chunk
lands (:class:`Journal`), so that ``--resume`` after a kill -9 or a power cut loses at
most the chunks in flight."""


def _sync(path: Path) -> None:
    """fsync a file or a folder (its entries: a rename into it is then durable)."""
    fd = os.open(path, os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if path.is_dir() else 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def sync_run_dir(path: Path) -> None:
    """Sync a published run directory: its files, the folder, and its parent (the rename
    that published it)."""
    for child in path.iterdir():
        if child.is_file() and not child.is_symlink():
            _sync(child)
    _sync(path)
    _sync(path.parent if str(path.parent) else Path("."))


def _jsonable(value: Any) -> Any:
    import numpy as np

    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    raise TypeError(f"cannot journal a {type(value).__name__}")


@dataclass
class Journal:
    """The durable record of a campaign being flown: the first chunk to land publishes the
    run directory (a partial campaign, ``summary.json`` ``"complete": false``) and syncs
    it; each later chunk is one file in its :data:`JOURNAL` folder, written to a private
    name, synced, renamed into place and the folder synced. ``publish`` writes the run
    directory of the rows flown so far (``rows``: a callable giving them) and returns its
    path; ``path`` is set once it exists (a resumed campaign's from the start)."""

    publish: Callable[[], Path]
    path: Path | None = None

    def chunk(self, rows: list[dict[str, Any]]) -> None:
        """Make one finished chunk's ``rows`` durable."""
        import json

        if not rows:
            return
        if self.path is None:
            self.path = self.publish()
            sync_run_dir(self.path)
            return
        folder = self.path / JOURNAL
        if not folder.is_dir():
            os.mkdir(folder)
            _sync(self.path)
        name = f"chunk-{min(int(r['run']) for r in rows):09d}.json"
        tmp = folder / f".{name}.{os.getpid()}.tmp"
        body = json.dumps(rows, default=_jsonable, separators=(",", ":")).encode()
        data = hashlib.sha256(body).hexdigest().encode() + b"\n" + body
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        try:
            os.write(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, folder / name)
        _sync(folder)

    def clear(self) -> None:
        """Drop the journal once ``runs.csv`` holds its rows (after a publish)."""
        if self.path is not None:
            import shutil

            shutil.rmtree(self.path / JOURNAL, ignore_errors=True)


def remove_stale_partials(out: Path) -> list[Path]:
    """Remove the partial folders of run directory ``out`` (``.<name>.<pid>-<hex>.partial``,
    :mod:`tiltcli.outputs.rundir`) whose process is gone: a kill -9 while publishing
    leaves one. Those of a live process are left alone. Returns what was removed."""
    import re
    import shutil

    pattern = re.compile(rf"\.{re.escape(out.name)}\.(\d+)-[0-9a-f]{{8}}\.partial")
    removed = []
    try:
        siblings = list(out.parent.iterdir()) if str(out.parent) else []
    except OSError:
        return []
    for path in siblings:
        match = pattern.fullmatch(path.name)
        if match is None or not path.is_dir() or path.is_symlink():
            continue
        try:
            os.kill(int(match.group(1)), 0)
            continue  # its process lives
        except ProcessLookupError:
            pass
        except (PermissionError, OverflowError):
            continue
        shutil.rmtree(path, ignore_errors=True)
        removed.append(path)
    return removed


def _same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """The same row (a missing cell and an empty one alike; NaN equal to NaN)."""
    import json

    def text(r: dict[str, Any]) -> str:
        kept = {k: v for k, v in r.items() if v is not None}
        return json.dumps(kept, sort_keys=True, default=_jsonable)

    return a is b or text(a) == text(b)


def journal_rows(path: Path, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """``rows`` (from ``runs.csv``) with the journal's chunks of run directory ``path``:
    each run once (a run in both must be the same row, else :class:`RunDirError`);
    leftover private files of a write cut short are removed."""
    import json

    from tiltcli.outputs.rundir import RunDirError

    folder = path / JOURNAL
    by_run = {int(r["run"]): r for r in rows}
    if not folder.is_dir():
        return rows
    for file in sorted(folder.iterdir()):
        if file.name.startswith("."):
            file.unlink(missing_ok=True)  # a chunk whose write was cut short: flown again
            continue
        try:
            digest, _, body = file.read_bytes().partition(b"\n")
            if hashlib.sha256(body).hexdigest().encode() != digest:
                raise ValueError  # cut short, or edited
            chunk = json.loads(body)
            if not isinstance(chunk, list) or not all(isinstance(r, dict) for r in chunk):
                raise ValueError
            for r in chunk:
                if not _same(by_run.setdefault(int(r["run"]), r), r):
                    raise ValueError
        except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
            raise RunDirError(f"{file}: not a chunk tiltcli wrote (edited?): not resumed") from None
    return sorted(by_run.values(), key=lambda r: int(r["run"]))


def read_partial(path: Path) -> Partial:
    """The interrupted campaign in run directory ``path`` (refused, a :class:`UsageError`
    naming why, if it is not one or is complete): the rows of ``runs.csv`` and of its
    journal (:data:`JOURNAL`: the chunks that landed before a kill -9)."""
    from tiltcli.outputs.rundir import RunDirError, read_rows_csv, read_run_dir

    rd = read_run_dir(path)
    summary_path = path / "summary.json"
    if rd.meta.get("kind") != "gust" or not summary_path.is_file():
        raise UsageError(f"{path} is not a gust campaign's run directory: nothing to resume")
    import json

    try:
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        raise RunDirError(f"{summary_path}: cannot read it as JSON") from None
    if not isinstance(summary, dict) or summary.get("complete") is not False:
        runs = summary.get("runs") if isinstance(summary, dict) else "?"
        raise UsageError(f"{path}: the campaign is complete ({runs} runs): nothing to resume")
    _, rows = read_rows_csv(path / "runs.csv")
    return Partial(rd.meta, journal_rows(path, rows))


def check_resumed(partial: Partial, ident: dict[str, Any], spec: Any, path: Path) -> None:
    """The resumed campaign is the one that was interrupted: same configuration (its
    hash in run.json), same number of runs, rows of distinct runs within it."""
    if partial.meta.get("config_hash") != ident["config_hash"]:
        raise UsageError(
            f"{path}/config.toml does not hash to the run.json config_hash (edited since?): "
            "not resumed"
        )
    runs = [r["run"] for r in partial.rows]
    total = spec.total_runs
    if partial.meta.get("campaign_runs") != total or len(set(runs)) != len(runs):
        raise UsageError(f"{path}: runs.csv does not match the campaign in config.toml")
    if any(not 0 <= i < total for i in runs):
        raise UsageError(f"{path}/runs.csv: a run outside 0-{total - 1}")
    for row in partial.rows:  # each row is the run its index flies (not another's, edited)
        if not _flies_as(row, spec):
            raise UsageError(
                f"{path}: the row of run {row['run']} is not what that run flies (its seed or "
                "gust differs: edited?): not resumed"
            )
    ident["command"] = partial.meta.get("command", ident["command"])
    ident["created_utc"] = partial.meta.get("created_utc", ident["created_utc"])
    resumed = list(partial.meta.get("resumed") or [])
    ident["resumed"] = [
        *resumed,
        {"command": command_line(), "utc": utc_now(), "runs_before": len(runs)},
    ]


def _flies_as(row: dict[str, Any], spec: Any) -> bool:
    """Whether ``row`` carries the seeds and gust its run index gives in ``spec``."""
    from tiltcli.sim import campaign as C

    i = int(row["run"])
    if row.get("seed") != C.run_seed(spec, i):
        return False
    if spec.estimator is not None and row.get("sensor_seed") != C.sensor_seed(spec, i):
        return False
    if spec.is_grid:
        keys = ("amplitude_m_s", "gradient_m", "onset_s")
        return tuple(row.get(k) for k in keys) == tuple(spec.grid()[i])
    return True


def config_text(cfg: Any, scn: Any, spec: Any, **extra: Any) -> str:
    """config.toml: the resolved aircraft and scenario and the ``[gust]`` settings, so
    ``tiltcli gust --config RUN/config.toml`` flies the run again."""
    import tomli_w

    from tiltcli.config import to_toml
    from tiltcli.sim import campaign as C

    table = {"scenario": shipped_name(scn), **C.settings(spec), **extra}
    return to_toml(cfg, scn) + "\n" + tomli_w.dumps({C.SETTINGS_TABLE: table})


def shipped_name(scn: Any) -> str:
    """The shipped scenario flying the same manoeuvre (its values come from the file's
    own [scenario], see :func:`tiltcli.config.loader.load`)."""
    if scn.kind == "transition":
        return "back-transition" if scn.direction == "back" else "transition"
    return "helicopter" if scn.mode == "helicopter" else "fixed-wing"


def describe(spec: Any) -> str:
    """What a campaign flew through, for titles."""
    d = spec.disturbance
    if d["kind"] == "dryden":
        what = (
            f"{d['severity']} Dryden turbulence"
            if d.get("severity")
            else f"Dryden turbulence, W20 = {d['w20_m_s']:g} m/s"
        )
    elif spec.is_grid:
        what = f"1-cosine {d['direction']} gust grid"
    else:
        what = (
            f"1-cosine {d['direction']} gust {d['amplitude_m_s']:g} m/s, H = {d['gradient_m']:g} m"
        )
    estimator = spec.estimator.upper() + " in the loop" if spec.estimator else "true state fed back"
    return f"{what}, {estimator}"


def refly_prefix(command: str) -> str:
    """The campaign's own command line without the campaign-only options (shell-quoted,
    so it can be pasted back)."""
    toks = shlex.split(command)
    out: list[str] = []
    skip = {"--runs", "-n", "--workers", "--scheduler", "--chunk-size", "--out", "-o"}
    i = 0
    while i < len(toks):
        name = toks[i].split("=", 1)[0]
        if name in skip:
            i += 1 if "=" in toks[i] else 2
            continue
        if toks[i] in ("--quiet", "-q", "--overwrite"):
            i += 1
            continue
        out.append(toks[i])
        i += 1
    return shlex.join(out) if out and out[0] == "tiltcli" else "tiltcli gust"


@dataclass
class CampaignPublisher:
    """Writes a campaign's run directory (whole, or the rows flown before it stopped, for
    ``--resume``): where (``run``), with Parquet, figures and recordings as asked;
    ``warn`` takes the one-line warnings (a missing rerun viewer)."""

    spec: Any
    cfg: Any
    scn: Any
    ident: dict[str, Any]
    run: RunOptions
    parquet: bool = False
    plot: bool = True
    sink: tuple[str, str | None] | None = None
    warn: Callable[[str], None] = print

    def summary(self, rows: list[dict[str, Any]]) -> dict[str, Any]:
        from tiltcli.sim import campaign as C

        prefix = refly_prefix(self.ident["command"])
        return C.summarise(rows, self.spec, command_prefix=prefix)

    def publish(self, rows: list[dict[str, Any]], chunk_size: int = 100) -> Path:
        """Write the run directory of ``rows`` (partial when not every run): run.json,
        config.toml, runs.csv, summary.json, metrics.json, then the figures (a whole
        campaign, unless ``plot`` is off) and the per-run recordings (``sink``)."""
        from tiltcli.outputs.campaign_plot import plot_campaign
        from tiltcli.outputs.formats import rows_csv

        total = self.spec.total_runs
        summary = self.summary(rows)
        cols = sorted({k for r in rows for k in r}, key=lambda k: (k != "run", k != "seed", k))
        meta = {**self.ident, "kind": "gust", "runs": [], "campaign_runs": total}
        with open_run_dir(self.run, "gust-campaign") as rd:
            write_identity(rd, meta, config_text(self.cfg, self.scn, self.spec))
            rd.write_text("runs.csv", rows_csv(rows, cols))
            parquet_beside(self.parquet, rd)
            rd.write_json("summary.json", summary)
            rd.write_json("metrics.json", {k: v for k, v in summary.items() if k != "worst_runs"})
        sink = self.sink if summary["complete"] else None
        plot = summary["complete"] and self.plot
        if plot or (sink is not None and sink[0] == "save"):  # the results are safe first
            from tiltcli.outputs.rundir import RunDir

            with RunDir(rd.path, overwrite=True, add=True) as more:
                if plot:
                    title = f"{self.cfg.aircraft.name}: {total} runs, {describe(self.spec)}"
                    png, svg = more.file("campaign.png"), more.file("campaign.svg")
                    plot_campaign(rows, summary, title, png, svg)
                if sink is not None and sink[0] == "save":  # recordings: files of the run
                    path = more.file("run.rrd")
                    self.to_rerun(path, rows, summary, self.cfg)
        if sink is not None and sink[0] != "save":  # a viewer gets them after publishing
            self.to_rerun(None, rows, summary, self.cfg)
        return Path(rd.path)

    def to_rerun(
        self, path: Path | None, rows: list[dict[str, Any]], summary: dict[str, Any], cfg: Any
    ) -> None:
        """The campaign's median and worst runs in one recording (re-flown: they are
        deterministic), saved as ``path`` (``--rerun save``) or streamed to a viewer; a
        viewer that is not there is one line to ``warn``."""
        from tiltcli.outputs import rerun_runs, rerun_sink

        assert self.sink is not None
        mode, url = self.sink
        try:
            rerun_runs.log_campaign(
                self.spec, rows, summary, cfg, mode=mode, url=url, save_path=path
            )
        except rerun_sink.RerunUnavailable as exc:
            self.warn(f"warning: {exc}; the run directory is complete without it")


@dataclass
class CampaignRun:
    """A campaign flown (or the missing runs of an interrupted one, ``partial``) and
    published by ``publisher``: whole, or the runs flown before an interruption or an
    error (:meth:`stopped`), which ``--resume`` finishes. ``finish`` is called with the
    run directory once a complete campaign is published."""

    publisher: CampaignPublisher
    partial: Partial | None = None
    finish: Callable[[Path], None] = lambda path: None
    journal: Journal | None = None
    collected: list[dict[str, Any]] = field(default_factory=list)

    def rows(self) -> list[dict[str, Any]]:
        """The rows of every run flown, the interrupted campaign's and this one's, by run."""
        done = list(self.partial.rows) if self.partial is not None else []
        return sorted(done + self.collected, key=lambda r: r["run"])

    def fly(
        self,
        workers: int | None,
        scheduler: str | None,
        chunk_size: int,
        advance: Callable[[int], None],
    ) -> list[dict[str, Any]]:
        """Fly the runs not flown yet (on the Dask cluster at ``scheduler``, else on
        ``workers`` threads), each chunk made durable as it lands (:class:`Journal`: the
        first one publishes the run directory); returns :meth:`rows`."""
        from tiltcli.sim import campaign as C

        spec, run = self.publisher.spec, self.publisher.run
        flown = {r["run"] for r in self.rows()}
        missing = [i for i in range(spec.total_runs) if i not in flown]
        journal = Journal(self._publish_flown, run.out if self.partial is not None else None)
        self.journal = journal

        def landed(rows: list[dict[str, Any]]) -> None:
            if len(flown) + len(self.collected) < spec.total_runs:  # the last: published after
                journal.chunk(rows)

        if run.out is not None:
            remove_stale_partials(run.out)
        kw: dict[str, Any] = {"only": missing, "collect": self.collected, "on_chunk": landed}
        if scheduler:
            C.run_dask(spec, chunk_size, scheduler, advance, **kw)
        else:
            C.run_local(spec, chunk_size, workers or (os.cpu_count() or 1), advance, **kw)
        return self.rows()

    def _publish_flown(self) -> Path:
        """Publish the rows flown so far; later publishes replace that run directory (the
        rows it holds are all among theirs)."""
        path = self.publisher.publish(self.rows())
        self.publisher.run = replace(self.publisher.run, out=path, overwrite=True)
        return path

    def publish(self, rows: list[dict[str, Any]], chunk_size: int = 100) -> Path:
        """Write the run directory of ``rows`` and drop the journal they are in."""
        path = self.publisher.publish(rows, chunk_size)
        if self.journal is not None:
            self.journal.clear()
        if self.publisher.summary(rows)["complete"]:
            self.finish(path)
        return path

    def stopped(self, why: str) -> tuple[str, Path | None]:
        """Publish the rows flown before ``why`` stopped the campaign: the line saying so
        and the run directory written (None: nothing new to write)."""
        rows = self.rows()
        if not rows:
            return f"{why}: no run was flown; nothing written", None
        if self.partial is not None and len(rows) == len(self.partial.rows):
            return f"{why}: no further run was flown; {self.publisher.run.out} unchanged", None
        path = self.publish(rows)
        return (
            f"{why}: {len(rows)} of {self.publisher.spec.total_runs} runs written to {path} "
            f'(summary.json "complete": false); finish with: tiltcli gust --resume '
            f"{shlex.quote(str(path))}"
        ), path


def check_scheduler(address: str, timeout_s: float = 5.0) -> None:
    """Refuse a ``--scheduler`` address that is malformed or where nothing listens (a
    :class:`UsageError` within ``timeout_s``, before any run is flown): ``tcp://HOST:PORT``
    (the port defaults to Dask's 8786)."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme not in ("tcp", "tls") or not parts.hostname:
        raise UsageError(f"--scheduler: expected tcp://HOST:PORT (got {address!r})")
    try:
        port = parts.port or 8786
    except ValueError:
        raise UsageError(f"--scheduler: bad port in {address!r}") from None
    try:
        with socket.create_connection((parts.hostname, port), timeout=timeout_s):
            pass
    except OSError as exc:
        why = exc.strerror or exc.__class__.__name__
        raise UsageError(
            f"--scheduler {address}: no Dask scheduler answers there ({why}); start one with "
            "'dask scheduler' and its workers with 'dask worker ADDRESS'"
        ) from None
