"""What a recording costs a CLI process: pyarrow's pandas import deferred while rerun logs
numpy arrays (rerun_sink.pandas_deferred), and nothing broken for pandas after it."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytest.importorskip("rerun")
pytest.importorskip("pandas")

ROOT = Path(__file__).resolve().parent.parent


def _python(code: str, tmp_path: Path) -> str:
    """Run ``code`` in a fresh interpreter (this one may have imported pandas already)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


_LOG = textwrap.dedent("""
    import sys
    from pathlib import Path
    import numpy as np
    sys.path.insert(0, {tests!r})
    from _rundir import transition_columns
    from _rrd import iter_entity_rows
    from tiltcli.outputs import rerun_sink as sink
    {before}
    result = sink.log_run(transition_columns(duration_s=3.0), mode="save",
                          save_path=Path("run.rrd"))
    print("pandas after recording:", "pandas" in sys.modules)
    rows = sorted(iter_entity_rows(Path("run.rrd")))
    print("rows", len(rows), sum(r for _, _, r in rows))
""")


def test_recording_leaves_pandas_unimported_and_usable(tmp_path: Path) -> None:
    after = """
        import pyarrow as pa
        import pyarrow.lib
        import pandas as pd
        series = pd.Series([1.0, None, 3.0])
        # pyarrow's pandas path (from_pandas: NaN is a null); a shim left believing there
        # is no pandas would take the series as a plain sequence and keep the NaN
        print("series nulls", pa.array(series).null_count)
        frame = pd.DataFrame({"a": [1, 2], "b": ["x", "y"]})
        print("round trip", pa.Table.from_pandas(frame).to_pandas().equals(frame))
        print("shim has pandas", pyarrow.lib._pandas_api.have_pandas)
    """
    code = _LOG.format(tests=str(ROOT / "tests"), before="") + textwrap.dedent(after)
    out = _python(code, tmp_path)
    assert "pandas after recording: False" in out
    assert "series nulls 1" in out
    assert "round trip True" in out
    assert "shim has pandas True" in out


def test_recording_is_the_same_with_pandas_imported(tmp_path: Path) -> None:
    tests = str(ROOT / "tests")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    deferred = _python(_LOG.format(tests=tests, before=""), tmp_path / "a")
    imported = _python(_LOG.format(tests=tests, before="import pandas"), tmp_path / "b")
    assert "pandas after recording: True" in imported
    rows = [line for line in deferred.splitlines() if line.startswith("rows")]
    assert rows and rows == [line for line in imported.splitlines() if line.startswith("rows")]


def test_deferral_stands_aside(monkeypatch: pytest.MonkeyPatch) -> None:
    """With pandas imported already or another thread running, nothing is changed."""
    import threading

    from tiltcli.outputs import rerun_sink as sink

    finders = list(sys.meta_path)
    monkeypatch.setitem(sys.modules, "pandas", sys.modules.get("pandas") or object())
    with sink.pandas_deferred():
        assert sys.meta_path == finders
    monkeypatch.delitem(sys.modules, "pandas")
    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    other.start()
    try:
        with sink.pandas_deferred():
            assert sys.meta_path == finders
    finally:
        stop.set()
        other.join()
    if threading.active_count() == 1:
        with sink.pandas_deferred():
            assert isinstance(sys.meta_path[0], sink._NoPandas)
            with pytest.raises(ImportError):
                __import__("pandas.core")
        assert sys.meta_path == finders


def test_cli_conversion_with_rerun_save_never_imports_pandas(tmp_path: Path) -> None:
    """The whole ``simulate transition --rerun save`` process: no pandas import."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-X", "importtime", "-m", "tiltcli", "simulate", "transition"]
    cmd += ["--out", str(tmp_path / "run"), "-q", "--rerun", "save"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (tmp_path / "run" / "run.rrd").stat().st_size > 0
    imported = [line.split("|")[-1].strip() for line in proc.stderr.splitlines() if "|" in line]
    assert "rerun" in imported
    # an import refused while the recording is made still has its line (a few us)
    assert not [name for name in imported if name.startswith("pandas.")]


def test_gc_paused_puts_the_collector_back() -> None:
    import gc

    from tiltcli.outputs import rerun_sink as sink

    assert gc.isenabled()
    with sink.gc_paused():
        assert not gc.isenabled()
    assert gc.isenabled()
    gc.disable()
    try:
        with sink.gc_paused():
            assert not gc.isenabled()
        assert not gc.isenabled()  # a caller's disabled collector stays disabled
    finally:
        gc.enable()
    with pytest.raises(RuntimeError), sink.gc_paused():
        raise RuntimeError("inside")
    assert gc.isenabled()
