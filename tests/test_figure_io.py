"""Figure writing (tiltcli.outputs.mpl): the CLI's lean matplotlib import and the PNG and
SVG written side by side give the same bytes as matplotlib's plain import and two
``savefig`` calls in a row, and a failed SVG child is never trusted."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import pytest

from tiltcli.outputs import mpl

DRAW = """
import sys
from pathlib import Path
from tiltcli.outputs import mpl
if sys.argv[1] == "lean":
    mpl.lean_imports()
    import matplotlib.artist
    before = matplotlib.artist.kwdoc
from tiltcli.config import load
from tiltcli.physics import corridor as phys
from tiltcli.outputs.corridor_plot import draw_corridor
cfg, _ = load()
out = Path(sys.argv[2])
draw_corridor(phys.compute_corridor(cfg, 300.0), cfg, out / "c.png", out / "c.svg")
import matplotlib.artist
from matplotlib.lines import Line2D
if sys.argv[1] == "lean":
    assert matplotlib.artist.kwdoc is before  # put back after the import
    assert "Properties" not in (Line2D.set.__doc__ or "")
else:
    assert "Properties" in (Line2D.set.__doc__ or "")
"""


def _draw(kind: str, out: Path, fork: str) -> tuple[bytes, bytes]:
    out.mkdir()
    env = {**os.environ, "TILTCLI_FIGURE_FORK": fork}
    subprocess.run([sys.executable, "-c", DRAW, kind, str(out)], check=True, env=env)
    return (out / "c.png").read_bytes(), (out / "c.svg").read_bytes()


def test_lean_import_and_forked_svg_write_the_same_bytes(tmp_path: Path) -> None:
    plain = _draw("plain", tmp_path / "plain", fork="0")
    lean_forked = _draw("lean", tmp_path / "lean", fork="1")
    assert plain[0][:8] == b"\x89PNG\r\n\x1a\n" and b"<svg" in plain[1]
    assert lean_forked == plain


def test_the_lean_import_is_opt_in() -> None:
    code = "from tiltcli._runtime.state import FLAGS; print(FLAGS.lean_matplotlib)"
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)
    assert out.stdout.strip() == b"False"  # a Python session keeps matplotlib's docstrings


class _Figure:
    """Records which process wrote which file; its SVG fails where told to."""

    def __init__(self, log: Path, svg_fails_in: str) -> None:
        self.log, self.parent, self.svg_fails_in = log, os.getpid(), svg_fails_in

    def savefig(self, path: Path, **kwargs: Any) -> None:
        here = "parent" if os.getpid() == self.parent else "child"
        with self.log.open("a") as f:
            f.write(f"{here} {Path(path).suffix}\n")
        if Path(path).suffix == ".svg" and self.svg_fails_in in (here, "both"):
            raise RuntimeError(f"svg failed in the {here}")
        Path(path).write_text(f"{here}:{kwargs}")


@pytest.fixture
def single_threaded(monkeypatch: pytest.MonkeyPatch) -> None:
    """The forked path, whatever threads earlier tests left running in this process (the
    child here only writes a file and leaves with ``os._exit``)."""
    if not sys.platform.startswith("linux"):
        pytest.skip("the figure is forked on Linux only")
    monkeypatch.setattr(mpl.threading, "active_count", lambda: 1)
    monkeypatch.delenv("TILTCLI_FIGURE_FORK", raising=False)


def _lines(log: Path) -> list[str]:
    return sorted(log.read_text().splitlines())


@pytest.mark.usefixtures("single_threaded")
def test_the_child_writes_the_svg_while_the_parent_writes_the_png(tmp_path: Path) -> None:
    fig = _Figure(tmp_path / "log", svg_fails_in="none")
    mpl.save_png_and_svg(fig, tmp_path / "a.png", tmp_path / "a.svg", {"dpi": 1}, {"x": 2})
    assert _lines(tmp_path / "log") == ["child .svg", "parent .png"]
    assert (tmp_path / "a.png").read_text() == "parent:{'dpi': 1}"
    assert (tmp_path / "a.svg").read_text() == "child:{'x': 2}"


@pytest.mark.usefixtures("single_threaded")
def test_a_failed_child_is_not_trusted_the_parent_writes_the_svg(tmp_path: Path) -> None:
    fig = _Figure(tmp_path / "log", svg_fails_in="child")
    mpl.save_png_and_svg(fig, tmp_path / "a.png", tmp_path / "a.svg", {}, {})
    assert _lines(tmp_path / "log") == ["child .svg", "parent .png", "parent .svg"]
    assert (tmp_path / "a.svg").read_text() == "parent:{}"


@pytest.mark.usefixtures("single_threaded")
def test_an_svg_that_cannot_be_written_raises_in_the_parent(tmp_path: Path) -> None:
    fig = _Figure(tmp_path / "log", svg_fails_in="both")
    with pytest.raises(RuntimeError, match="svg failed in the parent"):
        mpl.save_png_and_svg(fig, tmp_path / "a.png", tmp_path / "a.svg", {}, {})


def test_no_fork_with_another_thread_running_or_when_switched_off(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("TILTCLI_FIGURE_FORK", raising=False)
    stop = threading.Event()
    worker = threading.Thread(target=stop.wait)
    worker.start()
    try:
        fig = _Figure(tmp_path / "log", svg_fails_in="none")
        mpl.save_png_and_svg(fig, tmp_path / "a.png", tmp_path / "a.svg", {}, {})
    finally:
        stop.set()
        worker.join()
    monkeypatch.setenv("TILTCLI_FIGURE_FORK", "0")
    mpl.save_png_and_svg(fig, tmp_path / "b.png", tmp_path / "b.svg", {}, {})
    assert _lines(tmp_path / "log") == ["parent .png"] * 2 + ["parent .svg"] * 2
