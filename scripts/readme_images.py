"""Regenerate the README's pictures (docs/img/*.png) from real runs of the tool.

Usage: python scripts/readme_images.py [NAME ...] [--list] [--optimize] [--rerun]

Each picture is made by running its ``tiltcli`` command into a temporary run directory
and copying the figure it wrote, or, for the report, by a headless Chromium screenshot
of the HTML report showing only some of its sections; nothing is drawn by hand. ``NAME`` picks
pictures (default: all but the slow ones); ``--optimize`` adds the Pareto front (a few
minutes of IPOPT), ``--rerun`` the rerun viewer screenshots (scripts/screenshot_rerun.py:
chromium and websocket-client). A command that fails (exit 2 or 3) stops the script
with its stderr, and the old picture is kept.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from tiltcli.sim.flight import PAPER_MODEL  # noqa: E402  (this checkout's)

IMG = ROOT / "docs" / "img"
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"

#: picture -> (tiltcli arguments, what to take: a file of the run directory, or
#: "report.html#ID,ID" for a screenshot of the report's sections of those ids)
PICTURES: dict[str, tuple[list[str], str]] = {
    "report-claims.png": (["simulate", "transition", "--report"], "report.html#identity,claims"),
    "report-plots.png": (["simulate", "transition", "--report"], "report.html#plots"),
    "corridor.png": (["corridor"], "corridor.png"),
    "corridor-back.png": (["corridor", "--direction", "back"], "corridor.png"),
    "tilt-rate-sweep.png": (
        ["sweep", "tilt-rate", "--min", "2", "--max", "20", "--runs", "25"],
        "sweep.png",
    ),
    "tune-check-poles-paper-model.png": (  # what simulate's --model paper sets
        ["tune-check"] + [f"--set={key}={value}" for key, value in PAPER_MODEL],
        "poles.png",
    ),
    "fault-decision.png": (["fault", "--map"], "decision.png"),
}
SLOW = {
    "optimize-pareto.png": (["optimize", "--pareto"], "pareto.png"),
}
RERUN = {
    "rerun-viewer.png": (["simulate", "transition", "--rerun", "save"], "run.rrd"),
    "rerun-back.png": (
        ["simulate", "transition", "--direction", "back", "--rerun", "save"],
        "run.rrd",
    ),
    "rerun-campaign.png": (
        ["gust", "--turbulence", "moderate", "--runs", "50", "--rerun", "save"],
        "run.rrd",
    ),
}


def fly(args: list[str], out: Path) -> None:
    """``tiltcli ARGS --out NAME`` in OUT's folder (so the report shows a short command);
    exit 0 or 1 (a claim failing) is a run that was made."""
    cmd = [sys.executable, "-m", "tiltcli", *args, "--out", out.name]
    print("$ tiltcli", " ".join(args), flush=True)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}  # this checkout's tiltcli, not an installed one
    proc = subprocess.run(cmd, cwd=out.parent, env=env, capture_output=True, text=True, check=False)
    if proc.returncode not in (0, 1):
        sys.exit(f"tiltcli {' '.join(args)}: exit {proc.returncode}\n{proc.stderr}")


def screenshot(html: Path, sections: str, png: Path, profile: Path) -> None:
    """A 1200x1500 headless-Chromium screenshot of ``html`` showing only ``sections``
    (comma-separated ids of its <section>s: the others are hidden by an added style)."""
    keep = "".join(f":not(#{s})" for s in sections.split(","))
    page = html.with_name("screenshot.html")
    style = f"<style>section{keep}{{display:none}}</style></head>"
    page.write_text(html.read_text(encoding="utf-8").replace("</head>", style, 1), "utf-8")
    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--hide-scrollbars",
        f"--user-data-dir={profile}",
        "--window-size=1200,1500",
        "--virtual-time-budget=3000",
        f"--screenshot={png}",
        page.as_uri(),
    ]
    subprocess.run(cmd, capture_output=True, text=True, check=True, timeout=120)
    from PIL import Image, ImageOps  # matplotlib's dependency

    with Image.open(png) as shot:
        box = ImageOps.invert(shot.convert("RGB")).getbbox()  # what is not white
        bottom = shot.height if box is None else min(shot.height, box[3] + 24)
        shot.crop((0, 0, shot.width, bottom)).save(png)


def make(name: str, args: list[str], take: str, tmp: Path) -> None:
    run = tmp / "reports" / name.removesuffix(".png")
    run.parent.mkdir(exist_ok=True)
    fly(args, run)
    new = tmp / f"new-{name}"
    if take.startswith("report.html#"):
        screenshot(run / "report.html", take.split("#", 1)[1], new, tmp / "profile")
    elif take.endswith(".rrd"):
        script = ROOT / "scripts" / "screenshot_rerun.py"
        subprocess.run([sys.executable, str(script), str(run / take), str(new)], check=True)
    else:
        shutil.copyfile(run / take, new)
    shutil.move(new, IMG / name)  # the old picture stays until the new one exists
    print(f"  -> docs/img/{name}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*")
    parser.add_argument("--list", action="store_true", help="list the pictures and stop")
    parser.add_argument("--optimize", action="store_true", help="add the Pareto front")
    parser.add_argument("--rerun", action="store_true", help="add the rerun screenshots")
    opts = parser.parse_args()
    known = PICTURES | SLOW | RERUN
    chosen = dict(PICTURES)
    chosen |= SLOW if opts.optimize else {}
    chosen |= RERUN if opts.rerun else {}
    if opts.names:
        unknown = [n for n in opts.names if n not in known]
        if unknown:
            sys.exit(f"unknown picture(s) {unknown}; known: {sorted(known)}")
        chosen = {n: known[n] for n in opts.names}
    if opts.list:
        for name, (args, take) in known.items():
            print(f"{name:36s} tiltcli {' '.join(args)}  ({take})")
        return
    with tempfile.TemporaryDirectory(prefix="tiltcli-img-") as tmp:
        for name, (args, take) in chosen.items():
            make(name, args, take, Path(tmp))


if __name__ == "__main__":
    main()
