"""Send a run to rerun: time series, a default blueprint and a moving side view.

The API takes the time series as a mapping of column name to array (the names of
the run directory contract, see :mod:`tiltcli.outputs.rundir`), so a simulation
can log what it holds in memory: :func:`log_run` takes contract columns (a ``run``
column or (n_runs, n_samples) batch arrays), :func:`log_tables` one table per run
(runs may differ in length), and :func:`log_run_dir` reads a run directory.

Each run of a batch becomes its own recording (``rr.RecordingStream("tiltcli",
recording_id=<uuid4>)``, never ``rr.init``), all under the same application id, so the
viewer lists them side by side. :func:`log_comparison` instead writes several runs into ONE
recording, each under ``/runs/<slug>/`` with a blueprint that overlays them (a campaign's
worst runs against its median run, a sweep's rates: :mod:`tiltcli.outputs.rerun_runs`).
Scalar series go out whole with ``send_columns``; the side view, flight path and corridor
point are decimated (10 Hz by default) and also sent as columns. The entities and the
blueprint are :mod:`tiltcli.outputs.rerun_entities`.

The 2-D views use rerun's image convention (y down), which is exactly the
paper's earth frame (X forward, Z down): altitude grows upwards on screen.

rerun is imported lazily inside the functions.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import sys
import time
import uuid
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal
from urllib.parse import urlsplit

import numpy as np

from tiltcli._runtime.state import FLAGS
from tiltcli.outputs import rerun_entities as RE
from tiltcli.outputs import rerun_views as RV
from tiltcli.outputs.formats import gc_paused
from tiltcli.outputs.geometry import AircraftGeometry, geometry_for_run
from tiltcli.outputs.split import Columns, split_runs

Options = dict[str, Any]
SinkMode = Literal["spawn", "save", "connect", "serve"]
"""Where the recording goes: a spawned viewer, an .rrd file, a running viewer, or a server."""

DEFAULT_URL = "rerun+http://127.0.0.1:9876/proxy"
"""Default gRPC proxy of a rerun viewer (``connect``) or of our server (``serve``)."""

APPLICATION_ID = "tiltcli"

_PROBE_TIMEOUT_S = 1.0

_log_one_run = RE.log_one_run  # what each run's entities go out through (tests patch it)


class RerunUnavailable(RuntimeError):  # noqa: N818 - the name callers catch
    """The rerun sink asked for cannot be reached (no display, nobody listening, ...).

    Callers print the message and carry on: a missing viewer never fails a run.
    """


# --------------------------------------------------------------------------------------
# Sinks
# --------------------------------------------------------------------------------------


def _host_port(url: str) -> tuple[str, int]:
    parts = urlsplit(url)
    if not parts.hostname:
        raise RerunUnavailable(f"rerun: cannot read a host from URL {url!r}")
    try:
        port = parts.port
    except ValueError as exc:
        raise RerunUnavailable(f"rerun: bad port in URL {url!r}") from exc
    if port is None:
        port = 443 if parts.scheme.endswith("https") else 9876
    return parts.hostname, port


def port_open(host: str, port: int, timeout_s: float = _PROBE_TIMEOUT_S) -> bool:
    """Whether something accepts TCP connections on ``host:port`` (within ``timeout_s``)."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


_H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"
"""HTTP/2 client connection preface and an empty SETTINGS frame (RFC 9113 3.4)."""
HANDSHAKE_TIMEOUT_S = 3.0
"""How long a viewer has to answer the gRPC (HTTP/2) handshake before it is given up."""


def viewer_answers(host: str, port: int, timeout_s: float = HANDSHAKE_TIMEOUT_S) -> str | None:
    """Whether a gRPC server (a rerun viewer's proxy) answers on ``host:port``: the HTTP/2
    connection preface is sent and its SETTINGS frame awaited for ``timeout_s`` (a rerun
    viewer answers within milliseconds). Returns None when it answers, else why not: a
    port that accepts but never answers would otherwise take the recording into a stream
    that never drains, and rerun waits for it without end when the stream is closed."""
    try:
        with socket.create_connection((host, port), timeout=timeout_s) as sock:
            sock.settimeout(timeout_s)
            sock.sendall(_H2_PREFACE)
            deadline = time.monotonic() + timeout_s
            head = b""
            while len(head) < 9:
                sock.settimeout(max(0.01, deadline - time.monotonic()))
                chunk = sock.recv(9 - len(head))
                if not chunk:
                    return "closed the connection without answering"
                head += chunk
    except TimeoutError:
        return f"accepted the connection but did not answer within {timeout_s:g} s"
    except OSError as exc:
        return f"cannot be reached ({exc.strerror or exc.__class__.__name__})"
    if head[3] != 0x04:  # the server's first frame must be SETTINGS
        return "answered, but not as a gRPC (HTTP/2) server"
    return None


def _in_thread(work: Any, timeout_s: float, name: str) -> dict[str, Any] | None:
    """``work()`` in a daemon thread: its outcome (``result`` or ``error``), or None when it
    has not ended within ``timeout_s``. A stream is then stalled: rerun's flush at exit
    (which would wait on it for ever) is unregistered, and the process must end with
    ``os._exit`` (``cli.main`` does)."""
    import threading

    outcome: dict[str, Any] = {}

    def run() -> None:
        try:
            outcome["result"] = work()
        except BaseException as exc:  # handed to the caller's thread
            outcome["error"] = exc

    worker = threading.Thread(target=run, name=name, daemon=True)
    worker.start()
    worker.join(timeout_s)
    if not worker.is_alive():
        return outcome
    import rerun as rr

    FLAGS.rerun_stalled = True
    rr.unregister_shutdown()
    return None


def _disconnect_all(streams: Sequence[Any], timeout_s: float) -> str | None:
    """Close every stream (this is when rerun sends what is still buffered), giving up
    after ``timeout_s``: a viewer that stops reading would keep ``disconnect`` (and
    rerun's own exit handler) waiting for ever. Returns None, or why it gave up."""

    def close() -> None:
        for rec in streams:
            with contextlib.suppress(Exception):
                rec.disconnect()

    if _in_thread(close, timeout_s, "rerun-disconnect") is not None:
        return None
    return f"the viewer did not take the recording within {timeout_s:g} s"


def find_rerun_executable() -> str | None:
    """The ``rerun`` executable next to ``sys.executable`` or on PATH, if any."""
    name = "rerun.exe" if sys.platform == "win32" else "rerun"
    beside = Path(sys.executable).parent / name
    if beside.is_file() and os.access(beside, os.X_OK):
        return str(beside)
    return shutil.which("rerun")


@dataclass
class RerunResult:
    """What :func:`log_run` did.

    Attributes
    ----------
    mode
        The sink used.
    recording_ids
        One per run, in run order.
    paths
        Files written (``save``).
    url
        The gRPC URL that got the data (``connect``, ``spawn``, ``serve``).
    streams
        Streams still open: only in ``serve`` mode, where the in-process server
        lives as long as they do. Call :meth:`close` when done serving.
    """

    mode: SinkMode
    recording_ids: list[str]
    paths: list[Path] = field(default_factory=list)
    url: str | None = None
    streams: list[Any] = field(default_factory=list, repr=False)

    def close(self, timeout_s: float = 5.0) -> None:
        """Flush and disconnect any stream still open (stops a ``serve`` server)."""
        for rec in self.streams:
            with contextlib.suppress(RuntimeError):
                rec.flush(timeout_sec=timeout_s)
            rec.disconnect()
        self.streams.clear()

    def __enter__(self) -> RerunResult:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _check_sink(
    mode: SinkMode, url: str | None, timeout_s: float = HANDSHAKE_TIMEOUT_S
) -> tuple[str | None, str | None]:
    """Fail fast, before any data is buffered. Returns (url, executable)."""
    target = url or DEFAULT_URL
    if mode == "spawn":
        if not (
            os.environ.get("DISPLAY")
            or os.environ.get("WAYLAND_DISPLAY")
            or sys.platform in ("darwin", "win32")
        ):
            raise RerunUnavailable(
                "rerun: cannot spawn a viewer: no display (DISPLAY and WAYLAND_DISPLAY are unset); "
                "save the recording to a file and open it later, or use serve/connect"
            )
        exe = find_rerun_executable()
        if exe is None:
            raise RerunUnavailable(
                "rerun: cannot spawn a viewer: no 'rerun' executable found "
                "next to the Python interpreter or on PATH"
            )
        return target, exe
    if mode == "connect":
        host, port = _host_port(target)
        if not port_open(host, port):
            raise RerunUnavailable(
                f"rerun: no viewer listening at {target} (start a viewer with `rerun`, "
                "or save the recording to a file instead)"
            )
        if not urlsplit(target).scheme.endswith("https"):  # h2c: the handshake can be tried
            why = viewer_answers(host, port, min(timeout_s, HANDSHAKE_TIMEOUT_S))
            if why is not None:
                raise RerunUnavailable(f"rerun: the viewer at {target} {why}; nothing was sent")
        return target, None
    if mode == "serve":
        port = _host_port(target)[1]
        if port_open("127.0.0.1", port, timeout_s=0.3):
            raise RerunUnavailable(f"rerun: cannot serve on port {port}: it is already in use")
        return target, None
    if mode == "save":
        return None, None
    raise ValueError(f"unknown rerun sink {mode!r} (expected spawn, save, connect or serve)")


def _save_paths(n_runs: int, save_path: Path | None, run_dir: Path | None) -> list[Path]:
    if save_path is None:
        if run_dir is None:
            raise ValueError("rerun save needs save_path or run_dir")
        save_path = Path(run_dir) / "run.rrd"
    save_path = Path(save_path)
    if not save_path.parent.is_dir():
        raise ValueError(f"cannot save the recording: folder {save_path.parent} does not exist")
    if n_runs == 1:
        return [save_path]
    return [
        save_path.with_name(f"{save_path.stem}-{k:03d}{save_path.suffix}") for k in range(n_runs)
    ]


def log_run(
    columns: Columns,
    *,
    labels: Sequence[str] | Mapping[int, str] | None = None,
    name: str | None = None,
    serve_block: bool = False,
    **options: Any,
) -> RerunResult:
    """Log one or several runs (one recording each) to a rerun sink.

    Parameters
    ----------
    columns
        Column name -> array, names as in ``timeseries.csv``. 1-D columns with a
        ``run`` column, or (n_runs, n_samples) batch arrays; see :func:`split_runs`.
        ``time_s`` is required; ``mode`` may be an array of strings.
    labels
        Run labels (by position or by run index), used as recording names.
    name
        Prefix of the recording names (e.g. the command or run directory name).
    serve_block
        As for :func:`log_tables` (here False by default: the open streams come back).
    **options
        ``mode`` (required), ``url``, ``save_path``, ``run_dir``, ``geometry``,
        ``aircraft_rate_hz``, ``flush_timeout_s``, ``corridor``, ``config``, ``events``:
        as for :func:`log_tables`.

    Returns
    -------
    RerunResult

    Raises
    ------
    RerunUnavailable, ValueError
        As for :func:`log_tables`.
    """
    runs = split_runs(columns)

    def label_of(position: int, run_index: int) -> str:
        default = f"run {run_index}"
        if isinstance(labels, Mapping):
            return str(labels.get(run_index, default))
        return str(labels[position]) if labels and position < len(labels) else default

    return log_tables(
        [cols for _, cols in runs],
        [label_of(k, r) for k, (r, _) in enumerate(runs)],
        title=name,
        serve_block=serve_block,
        **options,
    )


def log_tables(
    tables: Sequence[Columns],
    labels: Sequence[str] | None = None,
    *,
    mode: SinkMode,
    url: str | None = None,
    save_path: Path | None = None,
    run_dir: Path | None = None,
    title: str | None = None,
    geometry: AircraftGeometry | None = None,
    aircraft_rate_hz: float = 10.0,
    flush_timeout_s: float = 10.0,
    serve_block: bool = True,
    corridor: RV.CorridorView | None = None,
    config: Any = None,
    events: Sequence[RV.Event] = (),
) -> RerunResult:
    """Log runs held as one table (column name -> 1-D array) per run, as a simulation has
    them: one recording per run.

    Parameters
    ----------
    tables
        One mapping per run, contract column names, ``time_s`` required.
    labels
        One label per run (recording names); default ``run 0``, ``run 1``, ...
    mode
        ``save`` (an .rrd file), ``connect`` (a running viewer at ``url``),
        ``serve`` (an in-process gRPC server on the port of ``url``) or
        ``spawn`` (start a viewer; needs a display).
    url
        gRPC proxy URL for ``connect``/``serve``; default ``DEFAULT_URL``.
    save_path
        File for ``save``; default ``<run_dir>/run.rrd``. With several runs the
        files are ``<stem>-000.rrd``, ``<stem>-001.rrd``, ... (one recording each:
        open them together with ``rerun <dir>/run-*.rrd``).
    run_dir
        Run directory (for the default save path).
    title
        Prefix of the recording names (e.g. the scenario name).
    geometry
        Side-view drawing; default the shipped aircraft's.
    aircraft_rate_hz
        Frame rate of the side view, flight-path and corridor points [Hz].
    flush_timeout_s
        Longest wait for the streams to deliver their data [s].
    serve_block
        In ``serve`` mode, keep serving until Ctrl-C (a note goes to stderr), then
        close. Default True, so a command that does not keep the result still
        serves; pass False to get the open streams back instead.
    corridor
        A corridor (:func:`tiltcli.outputs.rerun_views.corridor_view`) to draw with the
        aircraft's (airspeed, tilt) point moving on it; no corridor view when None.
    config
        The run's resolved config (:class:`tiltcli.config.schema.Config`), for the wing's
        lift in the side view (no lift arrow without it).
    events
        Instants marked on every time axis (:func:`tiltcli.outputs.rerun_views.fault_events`).

    Returns
    -------
    RerunResult
        In ``serve`` mode without ``serve_block`` the streams stay open (the
        server lives as long as they do): call ``result.close()`` when done.

    Raises
    ------
    RerunUnavailable
        Within about a second when no display (spawn) or nobody listening
        (connect), or when a flush fails.
    ValueError
        On malformed columns or an unusable save path.
    """
    drawing: Options = {"corridor": corridor, "geometry": geometry, "config": config}
    drawing["events"] = events
    sink: Options = {"mode": mode, "url": url, "save_path": save_path, "run_dir": run_dir}
    sink |= {"name": title, "flush_timeout_s": flush_timeout_s}
    return _record(
        tables, labels, None, {**drawing, "rate_hz": aircraft_rate_hz}, sink, serve_block
    )


def _record(
    tables: Sequence[Columns],
    labels: Sequence[str] | None,
    compare: tuple[Any, int, str] | None,
    drawing: dict[str, Any],
    sink: dict[str, Any],
    serve_block: bool,
) -> RerunResult:
    """The recording of :func:`log_tables` (``compare`` None: one per run) or of
    :func:`log_comparison` (``compare``: colours, side run and note; one for all)."""
    _quiet_rerun()
    with gc_paused(), pandas_deferred():
        runs = _labelled(tables, labels)
        names = RE.panel_columns(runs, list(dict.fromkeys(c for table in tables for c in table)))
        if compare is None:
            layout = RE.layout_for([c for _, c in runs], **drawing)
            blueprint = RE.default_blueprint(names, layout)
            sent = [(label, cols, RE.RunStyle()) for label, cols in runs]
        else:
            colors, side, note = compare
            slugs = [RE.slug(label) for label, _ in runs]
            if len(set(slugs)) != len(slugs):
                raise ValueError(f"run labels must be distinct as entity paths (got {slugs})")
            palette = list(colors or RE.RUN_COLORS)
            styles = [
                RE.RunStyle(f"/runs/{slug}", palette[k % len(palette)], label)
                for k, (slug, (label, _)) in enumerate(zip(slugs, runs, strict=True))
            ]
            tables = [c for _, c in runs]
            layout = RE.layout_for(tables, panels=RV.COMPARE_PANELS, legends=False, **drawing)
            blueprint = RE.comparison_blueprint(styles, layout, names, side)
            sent = [(label, cols, style) for (label, cols), style in zip(runs, styles, strict=True)]
            sent.insert(0, sent.pop(side))  # the run the side view shows loads first in a viewer
            layout.key = RE.color_key(styles, note)
        result = _log_runs(sent, layout, blueprint, together=compare is not None, **sink)
    return _serve_if(result, serve_block)


@contextlib.contextmanager
def pandas_deferred() -> Iterator[None]:
    """Within the block, pyarrow does not import pandas, when nothing has imported it yet
    and no other Python thread runs (none could import it meanwhile).

    A recording is numpy arrays only, yet rerun's first ``pa.array`` call makes pyarrow's
    lazy pandas shim (``pyarrow.lib._pandas_api``) import pandas: about 0.3 s of a CLI
    process that never uses it. For the block only, a finder first on ``sys.meta_path``
    answers ``import pandas`` with an ImportError, which the shim takes as "no pandas" (a
    None in ``sys.modules`` would not do: Cython's import hands the None back). After the
    block the finder is removed and the shim is put back to its never-tried state, so a
    later ``import pandas`` and pyarrow's pandas integration (``Table.to_pandas``,
    ``pa.array(series)``) work as if nothing had happened. Otherwise (pandas imported
    already, other threads running) the block runs unchanged.
    """
    import threading

    import pyarrow.lib
    import rerun  # noqa: F401 - imported outside the block (it never asks for pandas)

    shim = getattr(pyarrow.lib, "_pandas_api", None)
    if "pandas" in sys.modules or threading.active_count() > 1 or shim is None:
        yield
        return
    blocker = _NoPandas()
    sys.meta_path.insert(0, blocker)
    try:
        yield
    finally:
        sys.meta_path.remove(blocker)
        shim.__init__()  # untried again: its next use imports pandas


class _NoPandas:
    """A meta path finder refusing ``pandas`` and its submodules (:func:`pandas_deferred`)."""

    def find_spec(self, name: str, path: object = None, target: object = None) -> None:
        if name == "pandas" or name.startswith("pandas."):
            raise ModuleNotFoundError(f"pandas deferred while a recording is made: {name}")


def _quiet_rerun() -> None:
    """rerun's own log lines quietened to errors (no "will keep waiting" WARN lines) unless
    ``RUST_LOG`` says otherwise: set before rerun is first imported (the blueprint imports
    it), when its logger reads the variable."""
    os.environ.setdefault("RUST_LOG", "error")


def _labelled(
    tables: Sequence[Columns], labels: Sequence[str] | None
) -> list[tuple[str, dict[str, np.ndarray]]]:
    """(label, columns) per table, ``run`` dropped, lengths and ``time_s`` validated."""
    runs = []
    for k, table in enumerate(tables):
        cols = {name: np.asarray(v) for name, v in table.items() if name != "run"}
        split_runs(cols)  # validates lengths and time_s
        label = str(labels[k]) if labels is not None and k < len(labels) else f"run {k}"
        runs.append((label, cols))
    return runs


def log_comparison(
    tables: Sequence[Columns],
    labels: Sequence[str],
    *,
    mode: SinkMode,
    save_path: Path | None = None,
    title: str | None = None,
    colors: Sequence[tuple[int, int, int]] | None = None,
    side: int = 0,
    note: str = "",
    **options: Any,
) -> RerunResult:
    """Log several runs into ONE recording, each under ``/runs/<slug of its label>/``,
    with a blueprint overlaying them (:func:`tiltcli.outputs.rerun_entities.comparison_blueprint`).

    Parameters
    ----------
    tables, labels
        One table and one label per run; labels must give distinct slugs.
    mode, save_path, title
        As for :func:`log_tables` (``save`` writes the one file ``save_path``).
    colors
        One colour per run; default :data:`tiltcli.outputs.rerun_entities.RUN_COLORS`.
    side
        The run whose side view and mode log the blueprint shows.
    note
        Markdown after the colour key (``/key``): how the runs were chosen.
    **options
        ``url``, ``run_dir``, ``geometry``, ``aircraft_rate_hz``, ``flush_timeout_s``,
        ``serve_block`` (default True), ``corridor``, ``config``, ``events``: as for
        :func:`log_tables`.

    Returns
    -------
    RerunResult
        One recording id.
    """
    keys = ("corridor", "geometry", "config", "events")
    drawing: Options = {k: options.pop(k) for k in keys if k in options}
    drawing["rate_hz"] = options.pop("aircraft_rate_hz", 10.0)
    serve_block = options.pop("serve_block", True)
    sink: Options = {"mode": mode, "save_path": save_path, "name": title, "url": None}
    sink["run_dir"] = None
    sink = {**sink, "flush_timeout_s": 10.0, **options}
    return _record(tables, labels, (colors, side, note), drawing, sink, serve_block)


WATCHDOG_EXTRA_S = 30.0
"""How long a ``connect`` sink may take beyond its flush budget before it is given up."""


def _log_runs(*args: Any, **kwargs: Any) -> RerunResult:
    """:func:`_send_runs`; for a ``connect`` sink in a watched thread, so that a viewer that
    stalls anywhere (connect, send, flush, close) costs at most the flush budget plus
    :data:`WATCHDOG_EXTRA_S`, never a hang."""
    if kwargs.get("mode") != "connect":
        return _send_runs(*args, **kwargs)
    budget_s = float(kwargs.get("flush_timeout_s", 10.0)) + WATCHDOG_EXTRA_S
    outcome = _in_thread(lambda: _send_runs(*args, **kwargs), budget_s, "rerun-connect")
    if outcome is None:
        raise RerunUnavailable(
            f"rerun: the viewer did not take the recording within {budget_s:g} s"
        )
    if "error" in outcome:
        raise outcome["error"]
    return outcome["result"]


def _open_stream(
    rec: Any,
    mode: SinkMode,
    first: bool,
    path: Path | None,
    target: str | None,
    exe: str | None,
    blueprint: Any,
) -> str | None:
    """Attach ``rec`` to the sink (the first stream of ``serve``/``spawn`` starts it);
    returns the URL that gets the data."""
    import rerun as rr

    if mode == "save":
        rec.save(path, default_blueprint=blueprint)
    elif mode == "connect" or not first:
        rec.connect_grpc(target, default_blueprint=blueprint)
    elif mode == "serve":
        _, port = _host_port(target or DEFAULT_URL)
        return str(rec.serve_grpc(grpc_port=port, default_blueprint=blueprint))
    else:  # spawn
        _, port = _host_port(target or DEFAULT_URL)
        rr.spawn(
            port=port, connect=True, executable_path=exe, default_blueprint=blueprint, recording=rec
        )
        if not port_open("127.0.0.1", port):
            raise RerunUnavailable(f"rerun: the spawned viewer is not listening on {port}")
    return target


def _send_runs(
    runs: Sequence[tuple[str, Columns, RE.RunStyle]],
    layout: RE.Layout,
    blueprint: Any,
    *,
    mode: SinkMode,
    url: str | None,
    save_path: Path | None,
    run_dir: Path | None,
    name: str | None,
    flush_timeout_s: float,
    together: bool = False,
) -> RerunResult:
    """Open one stream per (label, columns, style) run on the sink (one for them all when
    ``together``), send, flush, disconnect: within ``flush_timeout_s`` of the first data
    sent, or a :class:`RerunUnavailable` (rerun's own log lines quietened to errors, unless
    ``RUST_LOG`` says otherwise)."""
    _quiet_rerun()
    import rerun as rr

    target, exe = _check_sink(mode, url, flush_timeout_s)
    if not runs:
        raise ValueError("time series holds no run")
    n_streams = 1 if together else len(runs)
    paths = _save_paths(n_streams, save_path, run_dir) if mode == "save" else []

    deadline = time.monotonic() + flush_timeout_s
    result = RerunResult(mode=mode, recording_ids=[], paths=paths, url=target)
    streams: list[Any] = []
    failures: list[str] = []
    completed = False
    try:
        for position, (label, cols, style) in enumerate(runs):
            if position == 0 or not together:
                recording_id = str(uuid.uuid4())
                rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id)
                streams.append(rec)
                result.recording_ids.append(recording_id)
                path = paths[position] if paths else None
                target = _open_stream(rec, mode, position == 0, path, target, exe, blueprint)
                result.url = target
                rec_name = name if together else (f"{name}: {label}" if name else label)
                rec.send_recording_name(rec_name or label)
                RE.log_shared(rec, layout)
            _log_one_run(rec, cols, layout, style)
        for rec in streams:  # one time budget for every stream, not one each
            if failures:
                break
            try:
                rec.flush(timeout_sec=max(0.1, deadline - time.monotonic()))
            except RuntimeError as exc:
                failures.append(str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
        completed = not failures
    finally:
        if mode != "serve" or failures:
            stalled = _disconnect_all(streams, max(1.0, deadline - time.monotonic()))
            if stalled is not None:
                failures.append(stalled)
                completed = False
            streams.clear()
        if not completed:  # a recording not written whole is removed, never left truncated
            for path in paths:
                with contextlib.suppress(OSError):
                    path.unlink(missing_ok=True)
    if failures:
        raise RerunUnavailable(
            f"rerun: could not deliver the recording to {mode} sink: {failures[0]}"
        )
    result.streams = streams
    return result


def _serve_if(result: RerunResult, block: bool) -> RerunResult:
    """In ``serve`` mode with ``block``: keep serving until Ctrl-C (a note goes to stderr),
    then close. Otherwise ``result`` as it is."""
    if result.mode != "serve" or not block:
        return result
    sys.stderr.write(
        f"rerun: serving {len(result.recording_ids)} recording(s) at {result.url}; "
        f"view with `rerun {result.url}`; press Ctrl-C to stop\n"
    )
    sys.stderr.flush()
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        result.close()
    return result


def log_run_dir(
    run_dir: Path,
    mode: SinkMode,
    url: str | None = None,
    save_path: Path | None = None,
    **kwargs: Any,
) -> RerunResult:
    """Read a run directory (``timeseries.csv``, ``run.json``, ``config.toml``) and log it with
    :func:`log_run`: its geometry, the config for the wing's lift, a fault run's failure marked.

    Parameters
    ----------
    run_dir
        The run directory.
    mode, url, save_path
        As for :func:`log_run` (``save`` defaults to ``<run_dir>/run.rrd``).
    **kwargs
        Passed on to :func:`log_run`.

    Returns
    -------
    RerunResult

    Raises
    ------
    tiltcli.outputs.rundir.RunDirError
        When the run directory or its time series is missing or malformed.
    RerunUnavailable
        As for :func:`log_run`.
    """
    from tiltcli.outputs.rundir import RunDirError, read_run_dir

    run = read_run_dir(Path(run_dir))
    if run.timeseries is None:
        raise RunDirError(f"{run_dir}: no timeseries.csv to log")
    kwargs.setdefault("labels", run.batch_labels() or None)
    kwargs.setdefault("name", Path(run_dir).resolve().name)
    config = run.config()
    kwargs.setdefault("geometry", geometry_for_run(config, run.timeseries))
    kwargs.setdefault("config", config)
    scenario = config.get("scenario")
    faults = [run.meta["fault"]] if isinstance(run.meta.get("fault"), dict) else []
    if not faults and isinstance(scenario, dict):
        faults = list(scenario.get("faults") or [])
    kwargs.setdefault("events", RV.fault_events(faults))
    return log_run(
        run.timeseries, mode=mode, url=url, save_path=save_path, run_dir=run_dir, **kwargs
    )
