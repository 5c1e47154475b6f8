"""Other forms of a run's tables: ``--parquet``, ``tiltcli export`` (Parquet, one CSV per
run, MATLAB .mat) and ``--format json``, each read back by an independent reader
(pandas, pyarrow, scipy.io.loadmat, json) and compared with the CSV tiltcli wrote."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from tiltcli.cli.main import app
from tiltcli.outputs.formats import rows_csv, timeseries_csv
from tiltcli.outputs.rundir import MARKER_KEY, MARKER_VALUE, read_timeseries
from tiltcli.sim.columns import unit_of

pd = pytest.importorskip("pandas")
pq = pytest.importorskip("pyarrow.parquet")
scipy_io = pytest.importorskip("scipy.io")

runner = CliRunner()
ENV = {"COLUMNS": "200"}


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="tiltcli", env=ENV)


def listing(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


@pytest.fixture(scope="module")
def heli(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real two-run step directory written with --parquet."""
    out = tmp_path_factory.mktemp("heli") / "run"
    res = invoke("simulate", "helicopter", "--parquet", "--out", str(out), "--quiet")
    assert res.exit_code in (0, 1), res.output  # 1: a step claim may fail; files are written
    return out


def _csv_frame(path: Path) -> Any:  # a pandas DataFrame
    return pd.read_csv(path, keep_default_na=False, na_values=[""])


def _assert_same_values(a: Any, b: Any) -> None:  # pandas DataFrames
    assert list(a.columns) == list(b.columns)
    assert len(a) == len(b)
    for name in a.columns:
        x, y = a[name].to_numpy(), b[name].to_numpy()
        if name == "mode":
            assert [str(v) for v in x] == [str(v) for v in y]
        else:  # every bit: NaN where NaN, else the same float64
            assert np.array_equal(x.astype(float), y.astype(float), equal_nan=True), name


# --------------------------------------------------------------------------------------
# --parquet
# --------------------------------------------------------------------------------------


def test_parquet_values_equal_the_csv_to_the_bit(heli: Path):
    frame = pd.read_parquet(heli / "timeseries.parquet")
    _assert_same_values(frame, _csv_frame(heli / "timeseries.csv"))
    assert frame["run"].dtype == np.int64
    assert frame["altitude_m"].dtype == np.float64
    assert sorted(frame["run"].unique().tolist()) == [0, 1]


def test_parquet_rendered_back_is_the_csv_byte_for_byte(heli: Path):
    table = pq.read_table(heli / "timeseries.parquet").to_pydict()
    runs = np.asarray(table.pop("run"))
    tables = [{k: np.asarray(v)[runs == r] for k, v in table.items()} for r in np.unique(runs)]
    assert timeseries_csv(tables).encode() == (heli / "timeseries.csv").read_bytes()


def test_parquet_schema_carries_units_and_labels(heli: Path):
    schema = pq.read_schema(heli / "timeseries.parquet")
    for name in ("altitude_m", "pitch_deg", "f1_n", "tilt_rate_deg_s", "time_s"):
        assert schema.field(name).metadata[b"unit"].decode() == unit_of(name)
    assert schema.field("altitude_m").metadata[b"description"] == b"altitude"
    info = json.loads(schema.metadata[b"tiltcli"])
    assert info["units"]["u_m_s"] == "m/s" and info["source"] == "timeseries.csv"
    assert info["labels"] == ["altitude step", "pitch step"]


def test_parquet_refused_without_pyarrow(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow -> ImportError
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    out = tmp_path / "run"
    res = invoke("simulate", "helicopter", "--parquet", "--out", str(out))
    assert res.exit_code == 2
    assert "pyarrow" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not out.exists() and os.listdir(tmp_path) == []


# --------------------------------------------------------------------------------------
# tiltcli export
# --------------------------------------------------------------------------------------


def test_export_parquet_rewrites_the_same_bytes(heli: Path):
    before = (heli / "timeseries.parquet").read_bytes()
    res = invoke("export", str(heli), "--to", "parquet")
    assert res.exit_code == 0, res.output
    assert (heli / "timeseries.parquet").read_bytes() == before


def test_export_csv_per_run_is_the_csv_split(heli: Path):
    res = invoke("export", str(heli), "--to", "csv-per-run")
    assert res.exit_code == 0, res.output
    whole = _csv_frame(heli / "timeseries.csv")
    lines = (heli / "timeseries.csv").read_text().splitlines()
    for k in (0, 1):
        path = heli / f"timeseries-{k:03d}.csv"
        part = _csv_frame(path)
        assert list(part.columns) == list(whole.columns[1:])  # time_s first, no run
        _assert_same_values(
            part, whole[whole["run"] == k].drop(columns="run").reset_index(drop=True)
        )
        body = path.read_text().splitlines()[1:]
        assert body == [ln.partition(",")[2] for ln in lines[1:] if ln.startswith(f"{k},")]
    assert not (heli / "timeseries-002.csv").exists()


def test_export_mat_loads_back_with_scipy(heli: Path):
    res = invoke("export", str(heli), "--to", "mat")
    assert res.exit_code == 0, res.output
    mat = scipy_io.loadmat(heli / "timeseries.mat", squeeze_me=True, simplify_cells=True)
    cols = read_timeseries(heli / "timeseries.csv")
    for k in (0, 1):
        struct = mat[f"run_{k}"]
        mask = cols["run"] == k
        for name, values in cols.items():
            if name == "run":
                continue
            got = struct[name]
            if name == "mode":
                assert [str(v) for v in got] == values[mask].tolist()
            else:
                assert np.array_equal(got, values[mask], equal_nan=True), name
    assert mat["tiltcli"]["units"]["altitude_m"] == "m"
    assert list(mat["tiltcli"]["labels"]) == ["altitude step", "pitch step"]


def test_export_refuses_a_folder_that_is_not_a_run_dir(tmp_path: Path):
    folder = tmp_path / "notes"
    folder.mkdir()
    (folder / "timeseries.csv").write_text("run,time_s,mode\n0,0,hover\n")
    before = listing(folder)
    for to in ("parquet", "csv-per-run", "mat"):
        res = invoke("export", str(folder), "--to", to)
        assert res.exit_code == 2, (to, res.output)
        assert "not a tiltcli run directory" in res.stderr
        assert listing(folder) == before and sorted(os.listdir(folder)) == ["timeseries.csv"]
    res = invoke("export", str(tmp_path / "missing"), "--to", "mat")
    assert res.exit_code == 2 and not (tmp_path / "missing").exists()


def _campaign_dir(path: Path) -> list[dict]:
    rows = [
        {
            "run": 0,
            "seed": 11,
            "status": "ok",
            "max_altitude_deviation_m": 3.25,
            "exceeds_altitude_limit": False,
            "transition_time_s": 14.5,
        },
        {
            "run": 1,
            "seed": 12,
            "status": "diverged",
            "max_altitude_deviation_m": 1 / 3,
            "exceeds_altitude_limit": True,
            "transition_time_s": None,
        },
    ]
    path.mkdir()
    (path / "run.json").write_text(json.dumps({MARKER_KEY: MARKER_VALUE, "kind": "gust"}))
    cols = [
        "run",
        "seed",
        "status",
        "max_altitude_deviation_m",
        "exceeds_altitude_limit",
        "transition_time_s",
    ]
    (path / "runs.csv").write_text(rows_csv(rows, cols))
    return rows


def test_export_of_a_campaign_types_the_runs_table(tmp_path: Path):
    rows = _campaign_dir(tmp_path / "camp")
    res = invoke("export", str(tmp_path / "camp"), "--to", "parquet")
    assert res.exit_code == 0, res.output
    table = pq.read_table(tmp_path / "camp" / "runs.parquet")
    assert str(table.schema.field("run").type) == "int64"
    assert str(table.schema.field("exceeds_altitude_limit").type) == "bool"
    assert str(table.schema.field("status").type) == "string"
    assert table.schema.field("max_altitude_deviation_m").metadata[b"unit"] == b"m"
    got = table.to_pydict()
    assert got["max_altitude_deviation_m"] == [r["max_altitude_deviation_m"] for r in rows]
    assert got["transition_time_s"] == [14.5, None]
    res = invoke("export", str(tmp_path / "camp"), "--to", "mat")
    assert res.exit_code == 0, res.output
    mat = scipy_io.loadmat(tmp_path / "camp" / "runs.mat", squeeze_me=True, simplify_cells=True)
    assert mat["runs"]["max_altitude_deviation_m"][1] == 1 / 3
    assert np.isnan(mat["runs"]["transition_time_s"][1])
    res = invoke("export", str(tmp_path / "camp"), "--to", "csv-per-run")
    assert res.exit_code == 2 and "no timeseries.csv" in res.stderr


def test_export_never_replaces_a_file_tiltcli_did_not_write(tmp_path: Path):
    _campaign_dir(tmp_path / "camp")
    mine = tmp_path / "camp" / "runs.parquet"
    mine.write_bytes(b"my own notes, not Parquet")
    before = listing(tmp_path / "camp")
    res = invoke("export", str(tmp_path / "camp"), "--to", "parquet")
    assert res.exit_code == 2 and "tiltcli did not write it" in res.stderr
    assert listing(tmp_path / "camp") == before
    assert not [n for n in os.listdir(tmp_path / "camp") if n.endswith(".partial")]


# --------------------------------------------------------------------------------------
# --format json: strict JSON, the table's numbers
# --------------------------------------------------------------------------------------


def _strict(text: str) -> dict:
    """Parse strict JSON (no NaN / Infinity tokens)."""

    def refuse(token: str) -> None:
        raise AssertionError(f"non-strict JSON token {token}")

    return json.loads(text, parse_constant=refuse)


def _words(stdout: str) -> list[list[str]]:
    """The lines of ``stdout`` split into words: the rows of the tables of
    ``tiltcli.cli.tables`` (one space between columns, no rules), whose metric, unit and
    value cells are single words."""
    return [line.split() for line in stdout.splitlines() if line.strip()]


def _g4(v: object) -> str:
    return "-" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v))


def test_json_of_simulate_matches_its_table(tmp_path: Path):
    text = invoke("simulate", "fixed-wing", "--out", str(tmp_path / "a"))
    res = invoke("simulate", "fixed-wing", "--out", str(tmp_path / "b"), "--format", "json")
    assert res.exit_code == text.exit_code and res.exit_code in (0, 1), res.output
    data = _strict(res.stdout)
    assert data["run_directory"] == str(tmp_path / "b")
    assert data["metrics"] == json.loads((tmp_path / "b" / "metrics.json").read_text())
    rows = {r[0]: r[-1] for r in _words(text.stdout) if len(r) in (2, 3)}  # 2: no unit
    units = {r[0]: r[1] for r in _words(text.stdout) if len(r) == 3}
    assert units["altitude.rise_time_s"] == "s" and units["altitude.overshoot_pct"] == "%"
    assert units["altitude.steady_state_error"] == "m"
    assert units["pitch.steady_state_error"] == "deg"
    flat = {
        f"{k}.{k2}" if isinstance(v, dict) else k: v2
        for k, v in data["metrics"].items()
        for k2, v2 in (v.items() if isinstance(v, dict) else [(None, v)])
    }
    assert len(flat) >= 10
    for key, value in flat.items():
        assert rows[key] == _g4(value), key
    claims = text.stdout[text.stdout.index("claims against this run") :]
    assert [c["pass"] for c in data["claims"]] == [
        r[-1] == "pass" for r in _words(claims) if r[-1] in ("pass", "FAIL")
    ]


def test_json_of_sweep_matches_its_table(tmp_path: Path):
    args = ("sweep", "tilt-rate", "--min", "4", "--max", "12", "--runs", "3")
    text = invoke(*args, "--out", str(tmp_path / "a"))
    res = invoke(*args, "--out", str(tmp_path / "b"), "-f", "json", "--parquet")
    assert res.exit_code == text.exit_code == 0, res.output
    data = _strict(res.stdout)
    saved = json.loads((tmp_path / "b" / "sweep.json").read_text())
    sweep = pq.read_table(tmp_path / "b" / "sweep.parquet").to_pydict()
    assert sweep["tilt_rate_deg_s"] == [r["tilt_rate_deg_s"] for r in saved["rows"]]
    assert sweep["within_limits"] == [r["within_limits"] for r in saved["rows"]]
    assert invoke("export", str(tmp_path / "b"), "--to", "mat").exit_code == 0
    mat = scipy_io.loadmat(tmp_path / "b" / "sweep.mat", squeeze_me=True, simplify_cells=True)
    assert mat["sweep"]["peak_f1_ratio"].tolist() == [r["peak_f1_ratio"] for r in saved["rows"]]
    assert data["rows"] == saved["rows"]
    assert data["fastest_within_limits"] == saved["fastest_within_limits"]
    table = [r for r in _words(text.stdout) if len(r) == 7 and r[-1] in ("yes", "NO")]
    assert len(table) == 3
    for row, r in zip(table, data["rows"], strict=True):
        assert row[:4] == [
            f"{r['tilt_rate_deg_s']:.2f}",
            f"{r['transition_time_s']:.2f}",
            f"{r['peak_f1_ratio']:.3f}",
            f"{r['peak_f2_ratio']:.3f}",
        ]
        assert row[4] == f"{r['max_altitude_deviation_m']:.2f}"


def test_json_of_a_gust_campaign_matches_its_table(tmp_path: Path):
    args = ("gust", "--turbulence", "light", "--runs", "4", "--seed", "3")
    text = invoke(*args, "--out", str(tmp_path / "a"))
    res = invoke(*args, "--out", str(tmp_path / "b"), "--format", "json")
    assert res.exit_code == text.exit_code, res.output
    data = _strict(res.stdout)
    saved = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert data["summary"] == saved
    metrics = data["summary"]["metrics"]
    table = {r[0]: r[2:] for r in _words(text.stdout) if len(r) == 8 and r[0] in metrics}
    assert table["max_altitude_deviation_m"] and len(table) == len(metrics)
    for key, d in data["summary"]["metrics"].items():
        assert table[key] == [f"{d[c]:.4g}" for c in ("mean", "std", "p05", "p50", "p95", "max")]


def test_json_of_linearise_matches_its_table():
    args = ("linearise", "--speed-m-s", "0", "--tilt-deg", "90")
    text = invoke(*args)
    res = invoke(*args, "-f", "json")
    assert res.exit_code == text.exit_code == 0, res.output
    loops = _strict(res.stdout)["loops"]
    lines = {ln.split()[0]: ln.split() for ln in text.stdout.splitlines() if ln.strip()}
    for name in ("altitude", "pitch", "tilt"):
        m = loops[name]["margins"]
        db = "inf" if m["gain_margin_db"] is None else f"{m['gain_margin_db']:.3g}"
        assert lines[name][1] == db
        assert lines[name][3] == f"{m['phase_margin_deg']:.3g}"
        assert lines[name][4] == f"{m['delay_margin_s']:.3g}"


# --------------------------------------------------------------------------------------
# Reports: margins, campaign outcomes, exceedance curves, labels
# --------------------------------------------------------------------------------------


def test_report_shows_the_loop_margins_of_tune_check(tmp_path: Path):
    from tiltcli.outputs.report import fmt_value
    from tiltcli.sim.tunecheck import margin_rows

    out = tmp_path / "tc"
    res = invoke("tune-check", "--out", str(out), "--report")
    assert res.exit_code in (0, 1), res.output
    html = (out / "report.html").read_text()
    section = html[html.index('id="margins-1"') :]
    section = section[: section.index("</section>")]
    rows = margin_rows(json.loads((out / "tune-check.json").read_text()))
    assert section.count("<tr") == len(rows) + 1  # + the header row
    for h in ("gain margin [dB]", "phase margin [deg]", "delay margin [s]", "speed [m/s]"):
        assert h in section
    for r in rows:
        if r["active"]:
            assert f">{fmt_value(r['phase_margin_deg'])}<" in section
    low = sum(
        r["active"]
        and (
            (r["gain_margin_db"] is not None and r["gain_margin_db"] < 6)
            or r["phase_margin_deg"] < 45
        )
        for r in rows
    )
    assert section.count('class="low') == low
    assert ".margins." not in html[html.index('id="metrics"') :]  # not twice


def test_exceedance_is_the_share_of_runs_above_x():
    from tiltcli.outputs.campaign_plot import exceedance

    rng = np.random.default_rng(4)
    values = np.concatenate([rng.gamma(3.0, 2.0, 300), [np.inf, np.inf]])  # 2 diverged
    x, p = exceedance(values)
    assert x.size == 300 and np.all(np.diff(x) >= 0)
    mids = (x[:-1] + x[1:]) / 2  # P(X > m) for m between two samples is p at the next one
    assert np.allclose(p[1:], [np.mean(values > m) for m in mids])
    assert p[-1] == pytest.approx(3 / 302)  # the largest run and the two diverged
    assert p[0] == 1.0


def _gust_dir(path: Path) -> Path:
    from tiltcli.outputs.campaign_plot import plot_campaign

    rng = np.random.default_rng(1)
    rows = [
        {
            "run": k,
            "status": "ok" if k != 7 else "diverged",
            "max_altitude_deviation_m": float(rng.gamma(4.0, 1.8)) if k != 7 else None,
            "max_pitch_deviation_deg": float(rng.gamma(3.0, 1.0)),
            "peak_f1_ratio": float(rng.uniform(0.8, 1.0)),
            "peak_f2_ratio": float(rng.uniform(0.8, 1.0)),
            "exceeds_altitude_limit": k == 7,
        }
        for k in range(60)
    ]
    alt = np.array([r["max_altitude_deviation_m"] or np.nan for r in rows], float)
    stats = {
        "mean": float(np.nanmean(alt)),
        "std": float(np.nanstd(alt)),
        "p05": 1.0,
        "p50": 2.0,
        "p95": 3.0,
        "max": float(np.nanmax(alt)),
        "count": 59,
    }
    summary = {
        "runs": 60,
        "metrics": {"max_altitude_deviation_m": stats, "peak_f1_ratio": stats},
        "p_exceed_altitude_10m": 0.05,
        "p_exceed_altitude_10m_ci95": [0.017, 0.137],
        "p_diverged": 1 / 60,
    }
    path.mkdir()
    (path / "run.json").write_text(
        json.dumps({MARKER_KEY: MARKER_VALUE, "kind": "gust", "aircraft_name": "A"})
    )
    (path / "summary.json").write_text(json.dumps(summary))
    (path / "metrics.json").write_text(json.dumps(summary))
    (path / "runs.csv").write_text(rows_csv(rows, list(rows[0])))
    plot_campaign(rows, summary, "A", path / "campaign.png", path / "campaign.svg")
    return path


def test_campaign_report_has_an_outcome_table_with_units(tmp_path: Path):
    from tiltcli.outputs.report import build_report, fmt_value

    run = _gust_dir(tmp_path / "camp")
    html = build_report([run]).read_text()
    section = html[html.index('id="campaign-1"') :]
    section = section[: section.index("</section>")]
    summary = json.loads((run / "summary.json").read_text())
    stats = summary["metrics"]["max_altitude_deviation_m"]
    assert '>max_altitude_deviation_m</td><td class="unit">m</td>' in section
    assert f">{fmt_value(stats['mean'])}<" in section
    assert ">5.0 %<" in section and "1.7–13.7 %" in section
    for h in ("mean", "p5", "p50", "p95", "max", "probability [%]"):
        assert f"<th>{h}</th>" in section
    assert "metrics.max_altitude_deviation_m.mean" not in html  # not the 80-row list
    assert "exceedance curves" in html  # campaign.png inlined under its caption


def test_sweep_report_shows_its_own_table(tmp_path: Path):
    from tiltcli.outputs.report import build_report

    run = tmp_path / "sweep"
    run.mkdir()
    (run / "run.json").write_text(json.dumps({MARKER_KEY: MARKER_VALUE, "kind": "sweep"}))
    rows = [
        {
            "tilt_rate_deg_s": r,
            "transition_time_s": 40 / r,
            "peak_f1_ratio": 0.8,
            "peak_f2_ratio": 0.8,
            "max_altitude_deviation_m": 0.1,
            "max_pitch_deviation_deg": 0.1,
            "max_thrust_step_ratio": 0.01,
            "within_limits": r < 10,
            "status": "ok",
        }
        for r in (4.0, 8.0, 12.0)
    ]
    best = rows[1]
    (run / "sweep.json").write_text(json.dumps({"rows": rows, "fastest_within_limits": best}))
    html = build_report([run]).read_text()
    assert "No metrics.json" not in html
    assert "tilt rate [deg/s]" in html and "transition time [s]" in html
    assert "fastest conversion within the limits: 8 deg/s, 5 s" in html
    assert html.count('<tr class="low">') == 1


def test_labels_name_the_runs_of_a_comparison(tmp_path: Path):
    from tiltcli.cli.common import UsageError, run_label
    from tiltcli.outputs.report import display_names, read_run_dir

    assert run_label(None, ["aircraft.mass_kg=13000", "control.x = 2"]) == "mass_kg=13000, x=2"
    assert run_label(None, []) is None
    assert run_label("  heavy   case ", []) == "heavy case"
    with pytest.raises(UsageError):
        run_label(" ", [])
    a, b = _gust_dir(tmp_path / "a"), _gust_dir(tmp_path / "b")
    meta = json.loads((b / "run.json").read_text())
    (b / "run.json").write_text(json.dumps({**meta, "label": "heavy"}))
    runs = [read_run_dir(a), read_run_dir(b)]
    assert display_names(runs) == ["a", "heavy"]
    assert display_names(runs, ["x", "x"]) == ["x (a)", "x (b)"]
    res = invoke("report", str(a), str(b), "--label", "first", "--html", str(tmp_path / "c.html"))
    assert res.exit_code == 0, res.output
    html = (tmp_path / "c.html").read_text()
    assert "<th>first</th>" in html and "<th>heavy</th>" in html
    res = invoke(
        "report", str(a), "--label", "1", "--label", "2", "--html", str(tmp_path / "d.html")
    )
    assert res.exit_code == 2 and not (tmp_path / "d.html").exists()


def test_sweep_plot_says_why_a_rate_is_not_within_the_limits():
    from tiltcli.outputs.sweep_plot import _why_not

    ok = {"within_limits": True, "status": "ok", "transition_time_s": 12.0}
    assert _why_not(ok) is None
    assert _why_not({**ok, "within_limits": False}) == "outside the limits"
    assert _why_not({**ok, "within_limits": False, "status": "diverged"}) == "diverged"
    slow = {**ok, "within_limits": False, "transition_time_s": None}
    assert _why_not(slow) == "did not finish converting in the run"


def test_gust_campaign_parquet_equals_its_runs_csv(tmp_path: Path):
    out = tmp_path / "camp"
    res = invoke("gust", "--turbulence", "light", "--runs", "3", "--parquet", "-o", str(out), "-q")
    assert res.exit_code in (0, 1), res.output
    table = pq.read_table(out / "runs.parquet")
    assert str(table.schema.field("seed").type) == "uint64"  # 64-bit seeds, exact
    got = table.to_pandas()
    csv_rows = pd.read_csv(out / "runs.csv", dtype=str, keep_default_na=False)
    assert list(got.columns) == list(csv_rows.columns) and len(got) == 3
    for name in got.columns:
        for value, text in zip(got[name].tolist(), csv_rows[name].tolist(), strict=True):
            if text == "":
                assert value is None or (isinstance(value, float) and np.isnan(value)), name
            elif isinstance(value, bool):
                assert str(value) == text, name
            elif isinstance(value, int):
                assert value == int(text), name
            elif isinstance(value, float):
                assert value == float(text), name
            else:
                assert value == text, name
    res = invoke("gust", "--max-gust", "--parquet", "-o", str(tmp_path / "m"))
    assert res.exit_code == 2 and "--parquet" in res.stderr and not (tmp_path / "m").exists()
