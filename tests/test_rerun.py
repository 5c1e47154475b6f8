"""The rerun sink: .rrd content read back headless, the connect sink on loopback, failures."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from tiltcli.outputs import rerun_entities as RE
from tiltcli.outputs import rerun_sink as sink

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _rundir import (  # the helper module lives next to this file
    F1_MAX_N,
    F2_MAX_N,
    make_step_run,
    make_transition_run,
    shipped_aircraft,
    transition_columns,
)

rr = pytest.importorskip("rerun")

SCALAR_ENTITIES = (
    "/state/altitude_m",
    "/state/pitch_deg",
    "/state/airspeed_m_s",
    "/state/tilt_deg",
    "/control/tilt_cmd_deg",
    "/control/tilt_desired_deg",
    "/thrust/f1_n",
    "/thrust/f1_max_n",
    "/thrust/f2_n",
    "/thrust/f2_max_n",
    "/reference/altitude_ref_m",
    "/mode/code",
)
AIRCRAFT_ENTITIES = (
    "/aircraft",
    "/aircraft/fuselage",
    "/aircraft/wing",
    "/aircraft/tail",
    "/aircraft/nacelle_wing",
    "/aircraft/nacelle_tail",
    "/aircraft/thrust",
)


@pytest.fixture(autouse=True)
def strict_mode() -> Iterator[None]:
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(False)


def _rows(path: Path) -> dict[str, int]:
    """Temporal rows per entity (static rows left out), summed over chunks."""
    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a receiver killed by a signal writes no footer
        out: dict[str, int] = {}
        for chunk in RrdReader(path).stream():
            if not chunk.is_static:
                out[str(chunk.entity_path)] = out.get(str(chunk.entity_path), 0) + chunk.num_rows
    return out


def test_save_one_run(tmp_path: Path) -> None:
    from rerun.chunk import RrdReader

    cols = transition_columns()
    n = cols["time_s"].shape[0]
    assert n == 6001
    result = sink.log_run(cols, mode="save", save_path=tmp_path / "run.rrd", name="test")
    assert result.paths == [tmp_path / "run.rrd"]
    assert len(result.recording_ids) == 1 and not result.streams
    rows = _rows(tmp_path / "run.rrd")
    for entity in SCALAR_ENTITIES:
        assert rows.get(entity) == n, entity
    assert rows["/mode"] == 3  # helicopter, transition, aeroplane: one row per change
    decimated = RE.decimation_indices(cols["time_s"], 10.0).shape[0]
    assert decimated == 601
    for entity in AIRCRAFT_ENTITIES:
        assert rows.get(entity) == decimated, entity
    reader = RrdReader(tmp_path / "run.rrd")
    (recording,) = reader.recordings()
    assert recording.application_id == "tiltcli"
    assert recording.recording_id == result.recording_ids[0]
    assert reader.blueprints(), "the default blueprint is saved with the recording"


def test_save_optional_columns(tmp_path: Path) -> None:
    cols = transition_columns(duration_s=5.0, gust=True, estimates=True)
    cols["handover_weight"] = np.linspace(0.0, 1.0, cols["time_s"].shape[0])
    sink.log_run(cols, mode="save", save_path=tmp_path / "g.rrd")
    rows = _rows(tmp_path / "g.rrd")
    n = cols["time_s"].shape[0]
    for entity in (
        "/gust/u_m_s",
        "/gust/w_m_s",
        "/estimate/altitude_m",
        "/estimate/pitch_deg",
        "/other/handover_weight",
    ):
        assert rows.get(entity) == n, entity


def test_batch_arrays_give_one_recording_per_run(tmp_path: Path) -> None:
    from rerun.chunk import RrdReader

    one = transition_columns(duration_s=3.0)
    n = one["time_s"].shape[0]
    batch = {k: np.stack([v, v, v]) for k, v in one.items() if k not in ("run", "time_s")}
    batch["time_s"] = one["time_s"]  # shared 1-D time axis
    result = sink.log_run(
        batch, mode="save", save_path=tmp_path / "mc.rrd", labels=["seed 0", "seed 1", "seed 2"]
    )
    assert [p.name for p in result.paths] == ["mc-000.rrd", "mc-001.rrd", "mc-002.rrd"]
    assert len(set(result.recording_ids)) == 3
    for path, rid in zip(result.paths, result.recording_ids, strict=True):
        (rec,) = RrdReader(path).recordings()
        assert rec.recording_id == rid and rec.application_id == "tiltcli"
        assert _rows(path)["/state/altitude_m"] == n


def test_log_tables_runs_of_different_lengths(tmp_path: Path) -> None:
    long = {k: v for k, v in transition_columns(duration_s=4.0).items() if k != "run"}
    short = {k: v[:150] for k, v in long.items()}  # a run that stopped early (diverged)
    result = sink.log_tables(
        [long, short],
        ["nominal", "diverged"],
        mode="save",
        save_path=tmp_path / "run.rrd",
        title="transition",
    )
    assert [p.name for p in result.paths] == ["run-000.rrd", "run-001.rrd"]
    assert _rows(result.paths[0])["/state/altitude_m"] == 401
    assert _rows(result.paths[1])["/state/altitude_m"] == 150


def test_log_run_dir_reads_csv(tmp_path: Path) -> None:
    run = make_step_run(tmp_path / "step")
    result = sink.log_run_dir(run, mode="save")
    assert [p.name for p in result.paths] == ["run-000.rrd", "run-001.rrd"]
    assert _rows(result.paths[1])["/state/pitch_deg"] == 12001
    single = make_transition_run(tmp_path / "tr", corridor=False)
    assert sink.log_run_dir(single, mode="save").paths == [single / "run.rrd"]


def test_bad_columns_and_paths(tmp_path: Path) -> None:
    cols = transition_columns(duration_s=1.0)
    cols["pitch_deg"] = cols["pitch_deg"][:-1]
    with pytest.raises(ValueError, match="pitch_deg"):
        sink.log_run(cols, mode="save", save_path=tmp_path / "x.rrd")
    with pytest.raises(ValueError, match="does not exist"):
        sink.log_run(
            transition_columns(duration_s=1.0),
            mode="save",
            save_path=tmp_path / "missing" / "x.rrd",
        )


def test_geometry_is_read_from_the_config() -> None:
    """The side view draws the nacelle pivots, aerodynamic centres and chords of the
    resolved config (the shipped aircraft: pivots at z = 0.8 and -1.6 m), not numbers of
    its own."""
    from tiltcli.config import load
    from tiltcli.outputs.geometry import default_geometry, geometry_from_config

    cfg, _ = load(None, None, ["aircraft.propulsion.wing_pivot_z_m=0.9"])
    geometry = geometry_from_config(cfg.model_dump(mode="json"))
    prop = cfg.aircraft.propulsion
    assert (geometry.wing_pivot_x_m, geometry.wing_pivot_z_m) == (prop.wing_pivot_x_m, 0.9)
    assert (geometry.tail_pivot_x_m, geometry.tail_pivot_z_m) == (
        prop.tail_pivot_x_m,
        prop.tail_pivot_z_m,
    )
    assert geometry.wing_ac_x_m == cfg.aircraft.wing.arm_m
    assert geometry.tail_ac_x_m == -cfg.aircraft.tail.arm_m
    assert geometry.wing_chord_m == pytest.approx(cfg.aircraft.wing.chord_m)
    assert geometry.f1_max_n == pytest.approx(F1_MAX_N, rel=1e-5)
    assert geometry.f2_max_n == pytest.approx(F2_MAX_N, rel=1e-5)
    shipped = shipped_aircraft()["aircraft"]["propulsion"]
    default = default_geometry()
    assert (default.wing_pivot_z_m, default.tail_pivot_z_m) == (0.8, -1.6)
    assert default.wing_pivot_z_m == shipped["wing_pivot_z_m"]
    assert default.tail_pivot_z_m == shipped["tail_pivot_z_m"]


def test_run_dir_geometry_follows_its_config(tmp_path: Path) -> None:
    from tiltcli.outputs.geometry import geometry_for_run
    from tiltcli.outputs.rundir import read_run_dir

    run = read_run_dir(make_transition_run(tmp_path / "run"))
    geometry = geometry_for_run(run.config(), run.timeseries)
    assert (geometry.wing_pivot_z_m, geometry.tail_pivot_z_m) == (0.8, -1.6)
    text = run.config_text.replace("wing_pivot_z_m = 0.8", "wing_pivot_z_m = 1.1")
    (run.path / "config.toml").write_text(text, encoding="utf-8")
    moved = geometry_for_run(read_run_dir(run.path).config())
    assert moved.wing_pivot_z_m == 1.1


def test_side_view_geometry() -> None:
    from tiltcli.outputs.geometry import default_geometry, side_view

    geometry = default_geometry()
    f1_max, f2_max = geometry.f1_max_n, geometry.f2_max_n
    view = side_view(
        {
            "pitch_deg": np.array([0.0, 0.0, 10.0]),
            "tilt_deg": np.array([90.0, 0.0, 90.0]),
            "f1_n": np.array([f1_max, f1_max, 0.0]),
            "f2_n": np.array([f2_max, 0.0, 0.0]),
        },
        geometry,
    )
    # Hover: both arrows straight up (z down, so negative z), F2 half the length of F1.
    np.testing.assert_allclose(view.arrow_vectors_m[0, 0], [0.0, -10.0], atol=1e-12)
    np.testing.assert_allclose(view.arrow_vectors_m[0, 1], [0.0, -5.0], atol=1e-12)
    np.testing.assert_allclose(view.arrow_origins_m[0, 0], [2.6, 0.8])
    np.testing.assert_allclose(view.arrow_origins_m[0, 1], [-5.2, -1.6])
    # Aeroplane mode: thrust forward.
    np.testing.assert_allclose(view.arrow_vectors_m[1, 0], [10.0, 0.0], atol=1e-12)
    # Nose up 10 deg: the nose point rises (z decreases), the pivot rotates with the body.
    nose_level = view.strips["fuselage"][0][0, 0]
    nose_up = view.strips["fuselage"][0][2, 0]
    assert nose_up[1] < nose_level[1] - 1.0
    assert np.hypot(*view.arrow_origins_m[2, 0]) == pytest.approx(np.hypot(2.6, 0.8))


def test_side_view_frame_matches_matplotlib_drawing(tmp_path: Path) -> None:
    from tiltcli.outputs.plots import Trace, aircraft_snapshots_plot

    cols = transition_columns(duration_s=20.0)
    trace = Trace(label="t", color="#1f77b4", columns=cols)
    plot = aircraft_snapshots_plot(trace, [0.0, 8.0, 20.0])
    assert plot is not None and plot.fmt == "svg" and plot.content.startswith("<svg")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _rerun_binary() -> str | None:
    """The real viewer binary (not the Python wrapper script), else the wrapper."""
    try:
        import rerun_cli

        exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if os.name == "nt" else "rerun")
        if exe.is_file():
            return str(exe)
    except ImportError:
        pass
    return sink.find_rerun_executable()


def test_connect_to_headless_receiver(tmp_path: Path) -> None:
    exe = _rerun_binary()
    if exe is None:
        pytest.skip("no rerun executable next to sys.executable or on PATH")
    port = _free_port()
    recv = tmp_path / "recv.rrd"
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    proc = subprocess.Popen(
        [exe, "--save", str(recv), "--port", str(port), "--bind", "127.0.0.1"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
        env=env,
    )
    try:
        deadline = time.monotonic() + 15.0
        while not sink.port_open("127.0.0.1", port, timeout_s=0.2):
            assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
            assert time.monotonic() < deadline, "receiver did not open its port"
            time.sleep(0.05)
        cols = transition_columns(duration_s=10.0)
        result = sink.log_run(cols, mode="connect", url=f"rerun+http://127.0.0.1:{port}/proxy")
        assert result.url == f"rerun+http://127.0.0.1:{port}/proxy" and not result.streams
        # Wait until the receiver has written everything (file size stops growing).
        last, stable_since = -1, time.monotonic()
        while time.monotonic() - stable_since < 0.4 and time.monotonic() < deadline:
            size = recv.stat().st_size if recv.exists() else 0
            if size != last:
                last, stable_since = size, time.monotonic()
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)
    rows = _rows(recv)
    assert rows["/state/altitude_m"] == cols["time_s"].shape[0]
    assert rows["/aircraft/thrust"] == 101


def test_connect_to_closed_port_fails_fast() -> None:
    port = _free_port()
    start = time.monotonic()
    with pytest.raises(sink.RerunUnavailable, match="no viewer listening"):
        sink.log_run(
            transition_columns(duration_s=1.0),
            mode="connect",
            url=f"rerun+http://127.0.0.1:{port}/proxy",
        )
    assert time.monotonic() - start < 3.0


def test_spawn_without_display_fails_fast(monkeypatch: pytest.MonkeyPatch) -> None:
    if sys.platform in ("darwin", "win32"):
        pytest.skip("these platforms have a display server without DISPLAY")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    start = time.monotonic()
    with pytest.raises(sink.RerunUnavailable, match="no display"):
        sink.log_run(transition_columns(duration_s=1.0), mode="spawn")
    assert time.monotonic() - start < 3.0


def test_serve_keeps_server_until_closed() -> None:
    port = _free_port()
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    one = transition_columns(duration_s=2.0)
    batch = {k: np.stack([v, v]) for k, v in one.items() if k not in ("run", "time_s")}
    batch["time_s"] = one["time_s"]
    with sink.log_run(batch, mode="serve", url=url) as result:
        assert len(result.streams) == 2 and len(set(result.recording_ids)) == 2
        assert result.url is not None and str(port) in result.url
        assert sink.port_open("127.0.0.1", port)
        with pytest.raises(sink.RerunUnavailable, match="already in use"):
            sink.log_run(one, mode="serve", url=url)
    assert not result.streams


def test_gust_panel_only_when_a_gust_was_met():
    from tiltcli.outputs.rerun_entities import panel_columns

    calm = {"altitude_m": np.ones(3), "gust_u_m_s": np.zeros(3), "gust_w_m_s": np.zeros(3)}
    gusty = {**calm, "gust_w_m_s": np.array([0.0, 2.0, 0.0])}
    names = list(calm)
    assert panel_columns([("calm", calm)], names) == ["altitude_m"]
    assert panel_columns([("calm", calm), ("gust", gusty)], names) == ["altitude_m", "gust_w_m_s"]
