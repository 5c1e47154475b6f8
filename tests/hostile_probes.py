"""100 hostile probes of issue 31's third round (campaigns, budgets, signals, resume,
sweeps, corridor, fault maps, schedulers, the Python API), scripted: each runs the
worktree's ``python -m tiltcli`` (or a Python snippet) in a fresh folder and checks the
exit code, that a refusal is one ``error:`` line with no traceback, and that nothing is
left half-written. Prints a markdown table (probe, expected, got, verdict).

    python3 tests/hostile_probes.py [--only TEXT] > probes.md

Not collected by pytest (its name has no ``test_`` prefix): the findings it turned up
are tests in tests/test_hostile_round3.py.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import _spawn as spawn

SHORT = ("--set", "scenario.duration_s=20")  # a short conversion: cheap runs
BIG_TILTS = ("--set", "corridor.tilt_points=100", "--out", "o")


@dataclass
class Got:
    code: int
    out: str
    err: str
    seconds: float
    folder: Path


def cli(args: list[str], folder: Path, timeout: float = 300, stdin: str | None = None) -> Got:
    t0 = time.monotonic()
    try:
        p = spawn.run(args, folder, timeout, input=stdin)
        return Got(p.returncode, p.stdout, p.stderr, time.monotonic() - t0, folder)
    except subprocess.TimeoutExpired:
        return Got(-999, "", "timeout", time.monotonic() - t0, folder)


def py(code: str, folder: Path, timeout: float = 300) -> Got:
    t0 = time.monotonic()
    p = spawn.run(cwd=folder, timeout=timeout, code=code)
    return Got(p.returncode, p.stdout, p.stderr, time.monotonic() - t0, folder)


def signalled(args: list[str], folder: Path, sig: int, after_s: float) -> Got:
    """Run, send ``sig`` ``after_s`` in, and time the exit from the signal."""
    proc = spawn.start(args, folder)
    time.sleep(after_s)
    t0 = time.monotonic()
    if proc.poll() is None:
        proc.send_signal(sig)
    out, err = proc.communicate(timeout=300)
    return Got(proc.returncode, out, err, time.monotonic() - t0, folder)


def refused(g: Got, *words: str) -> str | None:
    """None if ``g`` is a clean refusal (exit 2, one error line naming ``words``, nothing
    written); else what is wrong."""
    lines = [ln for ln in g.err.splitlines() if ln.strip() and not ln.startswith("compiling")]
    if g.code != 2:
        return f"exit {g.code}: {g.err.strip()[-160:]}"
    if "Traceback" in g.err or len(lines) != 1 or not lines[0].startswith("error:"):
        return f"not one error line: {g.err.strip()[-160:]}"
    missing = [w for w in words if w.lower() not in lines[0].lower()]
    if missing:
        return f"line does not name {missing}: {lines[0][:160]}"
    left = [p.name for p in g.folder.iterdir() if p.name not in ("mine", "cfg.toml")]
    if left:
        return f"left {left}"
    return None


def done(g: Got, codes: tuple[int, ...] = (0, 1)) -> str | None:
    if g.code not in codes or "Traceback" in g.err:
        return f"exit {g.code}: {g.err.strip()[-160:]}"
    return None


def interrupted(g: Got, code: int, limit_s: float = 1.0) -> str | None:
    if g.code != code or "Traceback" in g.err:
        return f"exit {g.code} after {g.seconds:.2f} s: {g.err.strip()[-120:]}"
    partial = [p.name for p in g.folder.rglob("*.partial")]
    if partial:
        return f"left {partial}"
    if g.seconds > limit_s:
        return f"exit {g.code} but {g.seconds:.2f} s after the signal"
    return None


Probe = tuple[str, str, Callable[[Path], str | None]]
PROBES: list[Probe] = []


def probe(name: str, expected: str) -> Callable[[Callable[[Path], str | None]], None]:
    def add(fn: Callable[[Path], str | None]) -> None:
        PROBES.append((name, expected, fn))

    return add


def gust_refusal(name: str, args: list[str], *words: str) -> None:
    PROBES.append(
        (
            f"gust {' '.join(args)}",
            "exit 2, one line" + (f" naming {'/'.join(words)}" if words else ""),
            lambda f: refused(cli(["gust", *args, "--out", "o"], f), *words),
        )
    )


# -- A. gust options: refusals ----------------------------------------------------------
for args, words in [
    (["--runs", "0", "--turbulence", "light"], ("--runs",)),
    (["--runs", "-5", "--turbulence", "light"], ("--runs",)),
    (["--runs", "1000001", "--turbulence", "light"], ("--runs",)),
    (["--runs", "1e3", "--turbulence", "light"], ("--runs",)),
    (["--runs", "99999999999999999999999", "--turbulence", "light"], ("--runs",)),
    (["--chunk-size", "0", "--turbulence", "light", "--runs", "5"], ("--chunk-size",)),
    (["--chunk-size", "-1", "--turbulence", "light", "--runs", "5"], ("--chunk-size",)),
    (["--workers", "0", "--turbulence", "light", "--runs", "5"], ("--workers",)),
    (["--workers", "5000", "--turbulence", "light", "--runs", "5"], ("--workers",)),
    (["--seed", "-1", "--turbulence", "light", "--runs", "5"], ("seed",)),
    (["--seed", str(2**64), "--turbulence", "light", "--runs", "5"], ("--seed",)),
    (["--amplitude", "nan"], ("--amplitude",)),
    (["--amplitude", "inf"], ("--amplitude",)),
    (["--amplitude", "101"], ("--amplitude",)),
    (["--gradient", "8"], ("--gradient",)),
    (["--gradient", "108"], ("--gradient",)),
    (["--onset", "-1"], ("--onset",)),
    (["--onset", "1e9"], ("--onset",)),
    (["--amplitudes", "2,,x"], ("--amplitudes",)),
    (["--amplitudes", ","], ("--amplitudes",)),
    (["--amplitudes", "2,nan"], ("--amplitudes",)),
    (["--amplitudes", "3,3"], ("--amplitudes",)),
    (["--onsets", "5,5.0"], ("--onsets",)),
    (["--onsets", "1,99"], ("--onsets",)),
    (["--w20", "0"], ("--w20",)),
    (["--w20", "61"], ("--w20",)),
    (["--w20", "0.1", "--runs", "3"], ("--w20",)),
    (["--turbulence", "light", "--w20", "5"], ("--w20",)),
    (["--turbulence", "light", "--amplitudes", "2,4"], ("--amplitudes",)),
    (["--runs", "5"], ("--runs",)),
    (["--seed", "3"], ("--seed",)),
    (["--max-gust", "--runs", "3"], ("--max-gust",)),
    (["--max-gust", "--estimator", "ekf"], ("--max-gust",)),
    (["--max-gust", "--report"], ("--report",)),
    (["--max-gust", "--parquet"], ("--parquet",)),
    (["--run-index", "-1", "--turbulence", "light", "--runs", "5"], ("--run-index",)),
    (["--run-index", "9", "--amplitudes", "2,4"], ("--run-index",)),
    (["--scenario", "nope"], ("nope",)),
    (["--estimator", "kalman"], ("kalman",)),
]:
    gust_refusal("", args, *words)


# -- B. budgets -------------------------------------------------------------------------
@probe("fault --map --every 1e-6", "exit 2 before flying (budget), < 30 s")
def _b1(f: Path) -> str | None:
    g = cli(["fault", "--map", "--every", "1e-6", "--out", "o"], f)
    return refused(g, "--every") or (None if g.seconds < 30 else f"{g.seconds:.1f} s")


@probe("fault --map --every 1e-12", "exit 2 (budget)")
def _b2(f: Path) -> str | None:
    return refused(cli(["fault", "--map", "--every", "1e-12", "--out", "o"], f), "--every")


@probe("fault --map --turbulence light --runs 10000000", "exit 2 before the calm map")
def _b3(f: Path) -> str | None:
    g = cli(["fault", "--map", "--turbulence", "light", "--runs", "10000000", "--out", "o"], f)
    return refused(g, "--runs") or (None if g.seconds < 30 else f"{g.seconds:.1f} s")


@probe("fault --map --turbulence light --runs 400 (~300k runs)", "exit 2 (budget)")
def _b4(f: Path) -> str | None:
    g = cli(["fault", "--map", "--turbulence", "light", "--runs", "400", "--out", "o"], f)
    return refused(g, "--runs")


@probe("fault --map --every 0", "exit 2")
def _b5(f: Path) -> str | None:
    return refused(cli(["fault", "--map", "--every", "0", "--out", "o"], f), "--every")


@probe("corridor 100000 x 100 cells", "exit 2 (work budget), < 10 s")
def _b6(f: Path) -> str | None:
    g = cli(
        [*("corridor", "--set", "corridor.speed_points=100000"), *BIG_TILTS],
        f,
    )
    return refused(g, "corridor.speed_points") or (None if g.seconds < 10 else f"{g.seconds:.1f}")


@probe("corridor 21000 x 2 (trims past the budget)", "exit 2 (work budget)")
def _b7(f: Path) -> str | None:
    args = ["corridor", "--set", "corridor.speed_points=21000", "--set", "corridor.tilt_points=2"]
    return refused(cli([*args, "--out", "o"], f), "corridor.speed_points")


@probe("corridor 2000 x 1000 (2e6 cells, at the budget)", "exit 0 or 1")
def _b8(f: Path) -> str | None:
    args = ["corridor", "--set", "corridor.speed_points=2000", "--set", "corridor.tilt_points=1000"]
    return done(cli([*args, "--out", "o", "--quiet"], f, timeout=600))


@probe("simulate 2000 Hz x 100 substeps x 1000 s", "exit 2 (plant steps)")
def _b9(f: Path) -> str | None:
    args = ["simulate", "transition", "--set", "control.rate_hz=2000"]
    args += ["--set", "control.plant_substeps=100", "--set", "scenario.duration_s=1000"]
    return refused(cli([*args, "--out", "o"], f), "plant_substeps")


@probe("simulate 100 Hz x 100 substeps x 201 s", "exit 2 (just past 2e6 plant steps)")
def _b10(f: Path) -> str | None:
    args = ["simulate", "transition", "--set", "control.plant_substeps=100"]
    args += ["--set", "scenario.duration_s=201"]
    return refused(cli([*args, "--out", "o"], f), "plant_substeps")


@probe("simulate 100 Hz x 100 substeps x 60 s", "flies (6e5 plant steps)")
def _b11(f: Path) -> str | None:
    args = ["simulate", "transition", "--set", "control.plant_substeps=100", "--quiet"]
    return done(cli([*args, "--out", "o"], f, timeout=600), (0, 1, 3))


# -- C. resume abuse --------------------------------------------------------------------
def _partial_campaign(f: Path, runs: int = 200) -> Path:
    """A campaign interrupted by SIGINT once it has published a chunk."""
    out = f / "camp"
    args = ["gust", "--turbulence", "light", "--runs", str(runs), "--chunk-size", "10"]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    proc = spawn.start([*args, *SHORT, "--out", str(out), "-q", "--no-plot"], f, **quiet)

    def landed() -> bool:  # a chunk in the journal (not only its folder)
        folder = out / ".chunks"
        return folder.is_dir() and any(not p.name.startswith(".") for p in folder.iterdir())

    while not landed() and proc.poll() is None:
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    return out


def _resume_probe(name: str, edit: Callable[[Path], object], *words: str) -> None:
    def run(f: Path) -> str | None:
        out = _partial_campaign(f)
        edit(out)
        before = sorted((p.name, p.stat().st_size) for p in out.rglob("*"))
        g = cli(["gust", "--resume", str(out), "-q"], f)
        after = sorted((p.name, p.stat().st_size) for p in out.rglob("*"))
        if g.code != 2 or "Traceback" in g.err or len(g.err.strip().splitlines()) != 1:
            return f"exit {g.code}: {g.err.strip()[-160:]}"
        missing = [w for w in words if w not in g.err]
        if missing:
            return f"line does not name {missing}: {g.err.strip()[:160]}"
        return None if before == after else "the run directory was changed"

    PROBES.append((f"kill -9, then {name}, then --resume", "exit 2, one line, unchanged", run))


def _chunk(out: Path) -> Path:
    return next(p for p in sorted((out / ".chunks").iterdir()) if not p.name.startswith("."))


_resume_probe(
    "a journal chunk cut short",
    lambda o: _chunk(o).write_bytes(_chunk(o).read_bytes()[:50]),
    "not a chunk",
)
_resume_probe(
    "a journal chunk with an edited value",
    lambda o: _chunk(o).write_text(_chunk(o).read_text().replace('"run":', '"run":1', 1)),
    ".chunks",
)
_resume_probe("a journal chunk that is JSON but no list", lambda o: _chunk(o).write_text("{}"))
_resume_probe(
    "a journal chunk duplicating runs.csv with other numbers",
    lambda o: (_chunk(o).with_name("chunk-000000000.json")).write_text(
        json.dumps([{"run": 0, "seed": 1}])
    ),
    "not a chunk",
)
_resume_probe(
    "config.toml edited", lambda o: (o / "config.toml").write_text("seed = 1\n"), "config"
)
_resume_probe(
    "runs.csv truncated", lambda o: (o / "runs.csv").write_text("run,seed\n0"), "runs.csv"
)


@probe("kill -9, a stale .partial folder of the dead process, --resume", "finishes, folder gone")
def _c7(f: Path) -> str | None:
    out = _partial_campaign(f, 100)
    stale = f / ".camp.999999-0123abcd.partial"
    stale.mkdir()
    (stale / "runs.csv").write_text("x")
    g = cli(["gust", "--resume", str(out), "-q", "--no-plot"], f)
    return done(g) or ("stale folder kept" if stale.exists() else None)


@probe("a .partial folder of a live process (pid 1), --resume", "finishes, folder kept")
def _c8(f: Path) -> str | None:
    out = _partial_campaign(f, 100)
    live = f / ".camp.1-0123abcd.partial"
    live.mkdir()
    g = cli(["gust", "--resume", str(out), "-q", "--no-plot"], f)
    return done(g) or (None if live.exists() else "a live process's folder was removed")


@probe("kill -9 twice, then --resume", "identical runs.csv to an uninterrupted run")
def _c9(f: Path) -> str | None:
    out = _partial_campaign(f, 150)
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    proc = spawn.start(["gust", "--resume", str(out), "-q", "--no-plot"], f, **quiet)
    time.sleep(3)
    proc.kill()
    proc.wait()
    g = cli(["gust", "--resume", str(out), "-q", "--no-plot"], f)
    if done(g):
        return done(g)
    ref = cli(
        [
            *("gust", "--turbulence", "light", "--runs", "150"),
            *SHORT,
            "-q",
            "--no-plot",
            "--out=ref",
        ],
        f,
    )
    same = (out / "runs.csv").read_bytes() == (f / "ref" / "runs.csv").read_bytes()
    return done(ref) or (None if same else "runs.csv differs")


@probe("--resume of a complete campaign", "exit 2, one line")
def _c10(f: Path) -> str | None:
    cli(["gust", "--amplitudes", "2,4", "--out", "c", "-q", "--no-plot"], f)
    g = cli(["gust", "--resume", "c", "-q"], f)
    return None if g.code == 2 and "complete" in g.err else f"exit {g.code}: {g.err[-120:]}"


@probe("--resume of a simulate run directory", "exit 2, one line")
def _c11(f: Path) -> str | None:
    cli(["simulate", "transition", "--out", "s", "-q"], f)
    g = cli(["gust", "--resume", "s", "-q"], f)
    return None if g.code == 2 and "nothing to resume" in g.err else f"exit {g.code}: {g.err}"


@probe("--resume with --runs", "exit 2, one line naming --runs")
def _c12(f: Path) -> str | None:
    out = _partial_campaign(f, 100)
    g = cli(["gust", "--resume", str(out), "--runs", "5"], f)
    return None if g.code == 2 and "--runs" in g.err else f"exit {g.code}: {g.err}"


# -- D. signals -------------------------------------------------------------------------
def _signal_probe(name: str, args: list[str], sig: int, after_s: float, code: int) -> None:
    PROBES.append(
        (
            f"{signal.Signals(sig).name} {after_s:g} s into: {name}",
            f"exit {code} within 1 s, nothing half-written",
            lambda f: interrupted(signalled([*args, "--out", "o", "-q"], f, sig, after_s), code),
        )
    )


CAMPAIGN = ["gust", "--turbulence", "light", "--runs", "3000", "--no-plot"]
for sig, code in ((signal.SIGINT, 130), (signal.SIGTERM, 143)):
    _signal_probe("gust --runs 3000", CAMPAIGN, sig, 7.0, code)
    _signal_probe(
        "gust --runs 3000 --chunk-size 1000", [*CAMPAIGN, "--chunk-size", "1000"], sig, 9, code
    )
    _signal_probe(
        "sweep tilt-rate --runs 1500", ["sweep", "tilt-rate", "--runs", "1500"], sig, 9, code
    )
    _signal_probe("fault --map --every 0.05", ["fault", "--map", "--every", "0.05"], sig, 12, code)
    _signal_probe(
        "fault --map --turbulence light --runs 20",
        ["fault", "--map", "--turbulence", "light", "--runs", "20"],
        sig,
        14,
        code,
    )
    _signal_probe(
        "corridor 2000 x 1000",
        ["corridor", "--set", "corridor.speed_points=2000", "--set", "corridor.tilt_points=1000"],
        sig,
        2,  # it takes 6-8 s here now: at 5 s it had often finished
        code,
    )


# -- E. sweep ---------------------------------------------------------------------------
for args, words in [
    (["--min", "0"], ("--min",)),
    (["--min", "-3"], ("--min",)),
    (["--min", "nan"], ("--min",)),
    (["--max", "inf"], ("--max",)),
    (["--min", "9", "--max", "3"], ("--min",)),
    (["--runs", "0"], ("--runs",)),
    (["--runs", "10001"], ("--runs",)),
    (["--min", "5", "--max", "5", "--runs", "3"], ("--runs",)),
    (["--runs", "1"], ("--runs",)),
]:
    PROBES.append(
        (
            f"sweep tilt-rate {' '.join(args)}",
            "exit 2, one line",
            lambda f, a=args, w=words: refused(  # type: ignore[misc]
                cli(["sweep", "tilt-rate", *a, "--out", "o"], f), *w
            ),
        )
    )


@probe("sweep tilt-rate --runs 40 (flown in parts)", "the rows of one engine call")
def _e10(f: Path) -> str | None:
    code = (
        "import numpy as np\n"
        "from tiltcli.config import load\n"
        "from tiltcli.sim.sweep import tilt_rate_sweep\n"
        "from tiltcli.app.sweep import fly_sweep\n"
        "cfg, scn = load(None, 'transition', [])\n"
        "r = np.linspace(2, 20, 40)\n"
        "print(tilt_rate_sweep(cfg, scn, r).rows == fly_sweep(cfg, scn, r).rows)\n"
    )
    g = py(code, f)
    return None if g.out.strip() == "True" else f"{g.out} {g.err[-200:]}"


# -- F. corridor ------------------------------------------------------------------------
for sets, words in [
    (["corridor.speed_points=1"], ("speed_points",)),
    (["corridor.tilt_points=100001"], ("tilt_points",)),
    (["corridor.speed_points=2.5"], ("speed_points",)),
    (["corridor.speed_points=20001", "corridor.tilt_points=2"], ("speed_points",)),
    (["corridor.speed_points=1500", "corridor.tilt_points=1500"], ("tilt_points",)),
]:
    args = [x for s in sets for x in ("--set", s)]
    PROBES.append(
        (
            f"corridor {' '.join(args)}",
            "exit 2, one line",
            lambda f, a=args, w=words: refused(cli(["corridor", *a, "--out", "o"], f), *w),  # type: ignore[misc]
        )
    )


# -- G. fault map -----------------------------------------------------------------------
for args, words in [
    (["--every", "-1"], ("--every",)),
    (["--every", "nan"], ("--every",)),
    (["--after", "-1"], ("--after",)),
    (["--units", "nope"], ("nope",)),
    (["--runs", "0", "--turbulence", "light"], ("--runs",)),
]:
    PROBES.append(
        (
            f"fault --map {' '.join(args)}",
            "exit 2, one line",
            lambda f, a=args, w=words: refused(cli(["fault", "--map", *a, "--out", "o"], f), *w),  # type: ignore[misc]
        )
    )


@probe("fault map flown in parts = one batch (every 2 s)", "identical rows")
def _g6(f: Path) -> str | None:
    code = (
        "from tiltcli.config import load\n"
        "from tiltcli.sim import faults as F\n"
        "cfg, scn = load(None, 'transition', ['scenario.duration_s=150'])\n"
        "from tiltcli.sim.fault_rows import SENSOR_UNITS, UNITS\n"
        "units = [u for u in UNITS if u not in SENSOR_UNITS]  # no estimator here\n"
        "rows, s = F.run_map(cfg, scn, F.Fault('wing-engine', 1.0), units, every_s=2.0)\n"
        "nom = F.nominal(cfg, scn)\n"
        "t = F.failure_times(nom['start_s'], nom['end_s'], 2.0, 5.0)\n"
        "one = F.fly_cases(cfg, scn, [*F.map_cases(t, units, F.Fault('wing-engine', 1.0)),"
        " F.Case(None)]).rows\n"
        "print(rows[0] == one[-1] and rows[1:len(one)] == one[:-1])\n"
    )
    g = py(code, f, timeout=900)
    return None if g.out.strip() == "True" else f"{g.out} {g.err[-300:]}"


# -- H. scheduler -----------------------------------------------------------------------
for addr in ["tcp://127.0.0.1:1", "tcp://", "http://127.0.0.1:8786", "tcp://127.0.0.1:99999"]:
    PROBES.append(
        (
            f"gust campaign --scheduler {addr}",
            "exit 2 within 10 s, one line, nothing written",
            lambda f, a=addr: refused(  # type: ignore[misc]
                cli(
                    [
                        *("gust", "--turbulence", "light", "--runs", "5"),
                        "--scheduler",
                        a,
                        "--out=o",
                    ],
                    f,
                    timeout=30,
                ),
                "--scheduler",
            ),
        )
    )


# -- I. the Python API ------------------------------------------------------------------
for call, exc in [
    ("tiltcli.campaign(chunk_size=0)", "ValueError"),
    ("tiltcli.campaign(workers=0)", "ValueError"),
    ("tiltcli.campaign(runs=5)", "ValueError"),
    ("tiltcli.campaign(amplitudes_m_s=[3, 3, 3])", "ValueError"),
    ("tiltcli.campaign(turbulence='light', runs=10**7)", "ValueError"),
    ("tiltcli.sweep(count=2.5)", "TypeError"),
    ("tiltcli.sweep(rate_min_deg_s=5, rate_max_deg_s=5, count=3)", "ValueError"),
    ("tiltcli.campaign(onsets_s=[1e9])", "ValueError"),
]:
    PROBES.append(
        (
            f"API {call}",
            f"{exc} subclass, one line",
            lambda f, c=call, e=exc: (  # type: ignore[misc]
                None
                if (
                    g := py(
                        f"import tiltcli\ntry:\n    {c}\nexcept {e} as x:\n"
                        "    print('REFUSED', str(x).count(chr(10)))\n",
                        f,
                    )
                ).out.strip()
                == "REFUSED 0"
                else f"{g.out.strip()[:100]} {g.err.strip()[-160:]}"
            ),
        )
    )


@probe("API campaign(amplitudes_m_s=[2, 4]): summary disturbance", "no template amplitude")
def _i9(f: Path) -> str | None:
    g = py(
        "import tiltcli\nr = tiltcli.campaign(amplitudes_m_s=[2.0, 4.0])\n"
        "print(r.summary['disturbance'])\n",
        f,
    )
    return None if "amplitude_m_s" not in g.out and "discrete" in g.out else g.out + g.err[-200:]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", default=None)
    args = ap.parse_args()
    print("| # | probe | expected | got |")
    print("|---|---|---|---|")
    bad = 0
    for k, (name, expected, fn) in enumerate(PROBES, 1):
        if args.only and args.only not in name:
            continue
        folder = Path(tempfile.mkdtemp(prefix="probe-"))
        try:
            why = fn(folder)
        except Exception as exc:  # a probe that broke is a finding too
            why = f"probe error: {exc.__class__.__name__}: {exc}"
        finally:
            shutil.rmtree(folder, ignore_errors=True)
        bad += why is not None
        got = "as expected" if why is None else f"**{why}**"
        print(f"| {k} | `{name}` | {expected} | {got.replace('|', '/')} |", flush=True)
    print(f"\n{len(PROBES) - bad} passed, {bad} failed")


if __name__ == "__main__":
    main()
