"""matplotlib for tiltcli's figures: the Agg canvas, imported once, and leanly in the CLI.

Every figure module takes ``Figure`` and ``FigureCanvasAgg`` from :func:`agg` (a figure
on its own Agg canvas, whatever backend a Python session has chosen); the fault charts,
drawn through ``pyplot``, ask for it on the Agg backend.

In a CLI process (:func:`lean_imports`, called by ``tiltcli``'s entry point) the import
skips matplotlib's per-artist property listing. matplotlib builds a text table of every
settable property of every Artist subclass as it defines the class (``artist.kwdoc``: the
docstring of each class's ``set()`` and of the drawing functions that take its keywords).
That is 0.08 s of its 0.35 s import on the reference machine (medians of 8 alternating
runs), for docstrings a command-line process never shows. While the import runs the
table is an empty string; the original function is put back as soon as the import ends.
Classes defined later, and every docstring in a Python session that imports tiltcli (the
CLI alone opts in), keep the full text. Nothing a figure draws depends on it: the PNG
and SVG files are byte-identical (test).
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from tiltcli._runtime.state import FLAGS


def lean_imports() -> None:
    """Let :func:`agg` import matplotlib without its property docstrings (CLI only)."""
    FLAGS.lean_matplotlib = True


def _no_property_table(artist: Any) -> str:
    """Stands in for ``matplotlib.artist.kwdoc`` while the lean import runs."""
    return ""


def _import(pyplot: bool) -> None:
    import matplotlib.backends.backend_agg
    import matplotlib.figure

    if pyplot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot


def agg(pyplot: bool = False) -> tuple[Any, Any]:
    """(``matplotlib.figure.Figure``, ``matplotlib.backends.backend_agg.FigureCanvasAgg``);
    with ``pyplot`` the Agg backend is selected and ``matplotlib.pyplot`` imported too.
    The first call of a CLI process imports them leanly (see the module docstring)."""
    lean = FLAGS.lean_matplotlib and "matplotlib.figure" not in sys.modules
    if lean:
        import matplotlib.artist

        original = matplotlib.artist.kwdoc
        matplotlib.artist.kwdoc = _no_property_table
        try:
            _import(pyplot)
        finally:
            matplotlib.artist.kwdoc = original
    else:
        _import(pyplot)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    return Figure, FigureCanvasAgg


@contextmanager
def figure(
    salt: str = "tiltcli", rc: Mapping[str, Any] | None = None, **kwargs: Any
) -> Iterator[Any]:
    """A ``Figure(**kwargs)`` on its own Agg canvas, built in an ``rc_context`` of font size 9
    and the SVG hash salt ``salt`` (``rc`` on top): draw and save it inside the block."""
    import matplotlib

    Figure, FigureCanvasAgg = agg()
    params: dict[str, Any] = {"svg.hashsalt": salt, "font.size": 9, **(rc or {})}
    with matplotlib.rc_context(params):  # type: ignore[arg-type]
        fig = Figure(**kwargs)
        FigureCanvasAgg(fig)
        yield fig


def save(fig: Any, png: Path, svg: Path | None, dpi: float, **png_kwargs: Any) -> None:
    """:func:`save_png_and_svg` with tiltcli's options: PNG at ``dpi`` without the Software
    tag (``png_kwargs`` on top), SVG without its date."""
    png_options = {"format": "png", "dpi": dpi, "metadata": {"Software": None}, **png_kwargs}
    save_png_and_svg(fig, png, svg, png_options, {"format": "svg", "metadata": {"Date": None}})


def save_png_and_svg(
    fig: Any,
    png: Path,
    svg: Path | None,
    png_kwargs: dict[str, Any],
    svg_kwargs: dict[str, Any],
) -> None:
    """Write ``fig`` to ``png`` and (unless None) ``svg``, both whole when this returns.

    On Linux, in a process that runs no other Python thread, a child process writes
    the SVG while this one writes the PNG (the two renderers share nothing but the figure,
    which the child has as a copy): on two cores the SVG's 0.07-0.1 s of the corridor
    leaves the command's wall time. The child's result is trusted only on a clean exit
    (status 0); any other end (an exception, a signal) and the SVG is written again here,
    after the PNG, so a failure there shows as its own exception. Without fork, or with
    other threads running (a notebook, a viewer's stream), they are written one after
    the other.
    """
    if svg is None:
        fig.savefig(png, **png_kwargs)
        return
    pid = _fork_for_figure()
    if pid == 0:  # the child: the SVG, then out without Python's exit handlers
        code = 1
        try:
            fig.savefig(svg, **svg_kwargs)
            code = 0
        finally:
            os._exit(code)
    try:
        fig.savefig(png, **png_kwargs)
    finally:
        status = os.waitpid(pid, 0)[1] if pid is not None else 1
    if status != 0:
        fig.savefig(svg, **svg_kwargs)


def _fork_for_figure() -> int | None:
    """``os.fork()`` where it is safe to (Linux, this the only Python thread, not switched
    off by ``TILTCLI_FIGURE_FORK=0``), else None. Not on macOS: a forked child there may
    be stopped by the Objective-C runtime (the SVG would be written again, after a
    message on stderr)."""
    if not sys.platform.startswith("linux") or threading.active_count() > 1:
        return None
    if os.environ.get("TILTCLI_FIGURE_FORK", "1") == "0":
        return None
    try:
        return os.fork()
    except OSError:
        return None
