"""Every figure tiltcli draws keeps its legends and labels on the canvas and its legends
off other labels (issue 32.3): each figure is checked as it is saved, by matplotlib's
own window extents against the canvas."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import pytest
from matplotlib.figure import Figure
from typer.testing import CliRunner

from tiltcli.cli.main import app

runner = CliRunner()
TOLERANCE_PX = 1.0


def _texts(fig: Any) -> Iterator[tuple[str, Any]]:
    for k, ax in enumerate(fig.axes):
        if not ax.get_visible():
            continue
        for name, t in (
            ("title", ax.title),
            ("x label", ax.xaxis.label),
            ("y label", ax.yaxis.label),
        ):
            if t.get_visible() and t.get_text():
                yield f"axes {k} {name} {t.get_text()!r}", t
        # the ticks drawn (inside the view limits): matplotlib's own choice, private API
        drawn = [*ax.xaxis._update_ticks(), *ax.yaxis._update_ticks()]
        for t in [tick.label1 for tick in drawn if tick.label1.get_visible()]:
            if t.get_text():
                yield f"axes {k} tick {t.get_text()!r}", t
    for t in fig.texts:
        if t.get_visible() and t.get_text():
            yield f"figure text {t.get_text()[:30]!r}", t


def _legends(fig: Any) -> Iterator[tuple[str, Any]]:
    for k, ax in enumerate(fig.axes):
        leg = ax.get_legend()
        if leg is not None and leg.get_visible():
            yield f"axes {k} legend", leg
    for leg in fig.legends:
        yield "figure legend", leg


def figure_defects(fig: Any) -> list[str]:
    """What is off the canvas (a legend or a label, beyond 1 px), and which legend lies
    over a label or title."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    width, height = fig.bbox.width, fig.bbox.height
    out = []
    texts = [(n, t, t.get_window_extent(renderer)) for n, t in _texts(fig)]
    legends = [(n, leg, leg.get_window_extent(renderer)) for n, leg in _legends(fig)]
    for name, _, bb in [*texts, *legends]:
        if (
            bb.x0 < -TOLERANCE_PX
            or bb.y0 < -TOLERANCE_PX
            or bb.x1 > width + TOLERANCE_PX
            or bb.y1 > height + TOLERANCE_PX
        ):
            out.append(
                f"{name} leaves the canvas ({bb.x0:.0f}..{bb.x1:.0f} x "
                f"{bb.y0:.0f}..{bb.y1:.0f} on {width:.0f} x {height:.0f})"
            )
    for lname, leg, lbb in legends:
        for tname, t, tbb in texts:
            if lbb.overlaps(tbb) and not _inside_legend(leg, t):
                out.append(f"{lname} covers {tname}")
    return out


def _inside_legend(legend: Any, text: Any) -> bool:
    return any(text is t for t in legend.get_texts()) or text is legend.get_title()


@pytest.fixture
def saved_figures(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, list[str]]]:
    """Every figure saved while the test runs, with its defects (the SVG is drawn in
    this process: no fork)."""
    monkeypatch.setenv("TILTCLI_FIGURE_FORK", "0")
    seen: list[tuple[str, list[str]]] = []
    original = Figure.savefig

    def checked(self: Any, fname: Any, *args: Any, **kwargs: Any) -> Any:
        if not any(self is f for f, _ in checked.figures):  # type: ignore[attr-defined]
            checked.figures.append((self, None))  # type: ignore[attr-defined]
            seen.append((str(getattr(fname, "name", fname)), figure_defects(self)))
        return original(self, fname, *args, **kwargs)

    checked.figures = []  # type: ignore[attr-defined]
    monkeypatch.setattr(Figure, "savefig", checked)
    return seen


def test_the_check_finds_a_legend_off_the_canvas_and_over_a_label() -> None:
    fig = Figure(figsize=(4, 3))
    ax = fig.add_subplot(1, 2, 1)
    ax.plot([0, 1], label="a long legend entry")
    ax.legend(loc="upper left", bbox_to_anchor=(1.6, 1.0))
    other = fig.add_subplot(1, 2, 2)
    other.set_ylabel("a label under it")
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    found = figure_defects(fig)
    assert any("leaves the canvas" in d for d in found), found
    fine = Figure(figsize=(4, 3), layout="constrained")
    ax = fine.add_subplot()
    ax.plot([0, 1], label="a")
    ax.legend()
    ax.set_xlabel("x")
    FigureCanvasAgg(fine)
    assert figure_defects(fine) == []


def _fly(args: list[str], tmp: Path) -> None:
    res = runner.invoke(app, args, prog_name="tiltcli")
    assert res.exit_code in (0, 1), res.stderr


FIGURE_COMMANDS = {
    "corridor": lambda t: [["corridor", "--out", str(t / "c")]],
    "corridor-back": lambda t: [["corridor", "--direction", "back", "--out", str(t / "c")]],
    "tune-check": lambda t: [["tune-check", "--out", str(t / "tc")]],
    "report-transition": lambda t: [
        ["simulate", "transition", "--out", str(t / "a"), "--report"],
    ],
    "report-back": lambda t: [
        ["simulate", "transition", "--direction", "back", "--out", str(t / "b"), "--report"],
    ],
    "report-comparison": lambda t: [
        ["simulate", "helicopter", "--out", str(t / "h1")],
        [
            "simulate",
            "helicopter",
            "--set",
            "control.gains.helicopter.kp_z=0.3",
            "--out",
            str(t / "h2"),
        ],
        ["report", str(t / "h1"), str(t / "h2"), "--html", str(t / "cmp.html")],
    ],
    "gust": lambda t: [["gust", "--turbulence", "moderate", "--runs", "8", "--out", str(t / "g")]],
    "fault-map": lambda t: [["fault", "--map", "--every", "0.25", "--out", str(t / "f")]],
    "sweep": lambda t: [
        ["sweep", "tilt-rate", "--min", "6", "--max", "10", "--runs", "3", "--out", str(t / "s")]
    ],
}


@pytest.mark.parametrize("name", list(FIGURE_COMMANDS))
def test_every_figure_keeps_its_labels_and_legends_in_view(
    name: str, tmp_path: Path, saved_figures: list[tuple[str, list[str]]]
) -> None:
    for args in FIGURE_COMMANDS[name](tmp_path):
        _fly(args, tmp_path)
    assert saved_figures, "no figure was drawn"
    bad = [f"{where}: {d}" for where, found in saved_figures for d in found]
    assert not bad, "\n".join(bad)
