"""Run directories: written whole or not at all, and never over what tiltcli did not write.

The writer (:class:`tiltcli.outputs.rundir.RunDir`) directly, a two-process race on the
same target, and every command that writes a run directory through the CLI.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tiltcli.cli.main import app
from tiltcli.outputs import rundir
from tiltcli.outputs.rundir import (
    MARKER_KEY,
    RunDir,
    RunDirError,
    is_run_dir,
    read_run_dir,
)

runner = CliRunner()
ENV = {"COLUMNS": "200"}


def invoke(*args: str):
    return runner.invoke(app, list(args), prog_name="tiltcli", env=ENV)


def leftovers(folder: Path) -> list[str]:
    """Partial folders (ours are hidden: ``.<name>.<pid>-<hex>.partial``)."""
    return sorted(p.name for p in folder.iterdir() if "partial" in p.name)


def write_run(path: Path | None, tag: str, overwrite: bool = False) -> Path:
    with RunDir(path, overwrite=overwrite, command="test") as rd:
        rd.write_json("run.json", {"tag": tag})
        rd.write_text("config.toml", f"tag = {tag!r}\n")
        rd.write_json("metrics.json", {"tag": tag})
    return rd.path


def user_folder(path: Path) -> Path:
    """A user's folder: a file, a .git folder and a subfolder."""
    path.mkdir(parents=True)
    (path / "notes.txt").write_text("mine\n")
    (path / ".git").mkdir()
    (path / ".git" / "HEAD").write_text("ref: refs/heads/main\n")
    (path / "data").mkdir()
    (path / "data" / "x.csv").write_text("1,2\n")
    return path


def assert_user_folder_intact(path: Path) -> None:
    assert (path / "notes.txt").read_text() == "mine\n"
    assert (path / ".git" / "HEAD").read_text() == "ref: refs/heads/main\n"
    assert (path / "data" / "x.csv").read_text() == "1,2\n"
    assert sorted(p.name for p in path.iterdir()) == [".git", "data", "notes.txt"]


# ----------------------------------------------------------------------------- the writer


def test_publishes_whole_and_marks_run_json(tmp_path: Path) -> None:
    path = write_run(tmp_path / "a" / "b" / "run", "one")
    meta = json.loads((path / "run.json").read_text())
    assert meta == {"tag": "one", MARKER_KEY: 1}
    assert is_run_dir(path) and read_run_dir(path).meta["tag"] == "one"
    assert leftovers(path.parent) == []


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_failure_inside_leaves_nothing(tmp_path: Path, error: type[BaseException]) -> None:
    target = tmp_path / "new" / "deeper" / "run"
    with pytest.raises(error), RunDir(target) as rd:
        rd.write_text("config.toml", "x = 1\n")
        assert rd.tmp.parent == target.parent and str(os.getpid()) in rd.tmp.name
        raise error()
    assert not (tmp_path / "new").exists()  # the parents it created are gone too
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("name", "needle"),
    [
        ("..", "name a new folder"),
        (".", "name a new folder"),
        ("~", "'~' is not expanded"),
        ("~/runs", "'~' is not expanded"),
        ("x" * 240, "too long"),
    ],
)
def test_refused_names(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str, needle: str):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(RunDirError, match=needle):
        RunDir(Path(name))
    assert list(tmp_path.iterdir()) == []


def test_refused_places(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("f")
    (tmp_path / "link").symlink_to(tmp_path)
    (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    cases = {
        tmp_path / "link": "symbolic link",
        tmp_path / "dangling": "symbolic link",
        tmp_path / "file": "not a folder",
        tmp_path / "file" / "run": "is not a folder",
        Path("/dev/null"): "not a folder",
        Path("/"): "name a new folder",
        Path.home(): "name a new folder",
    }
    for target, needle in cases.items():
        with pytest.raises(RunDirError, match=needle):
            RunDir(target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling", "file", "link"]
    assert not (tmp_path / "nowhere").exists()


def test_unwritable_place(tmp_path: Path) -> None:
    if os.path.isdir("/sys") and os.geteuid() == 0:
        target = Path("/sys/tiltcli-run")  # root may write anywhere but here
    else:
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        target = locked / "run"
    with pytest.raises(RunDirError, match="cannot create"):
        RunDir(target)
    assert not target.exists()


def test_a_users_folder_is_refused_even_with_overwrite(tmp_path: Path) -> None:
    folder = user_folder(tmp_path / "mine")
    for overwrite in (False, True):
        with pytest.raises(RunDirError, match="not a tiltcli run directory"):
            write_run(folder, "x", overwrite=overwrite)
        assert_user_folder_intact(folder)
    assert leftovers(tmp_path) == []
    # a forged marker-less run.json is no tiltcli run directory either
    (folder / "run.json").write_text('{"kind": "transition"}')
    with pytest.raises(RunDirError, match="not a tiltcli run directory"):
        write_run(folder, "x", overwrite=True)


def test_an_empty_folder_is_used(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    assert write_run(tmp_path / "empty", "one") == tmp_path / "empty"
    assert json.loads((tmp_path / "empty" / "run.json").read_text())["tag"] == "one"


def test_overwrite_replaces_only_tiltcli_files(tmp_path: Path) -> None:
    path = write_run(tmp_path / "run", "one")
    (path / "run.rrd").write_bytes(b"old recording")  # tiltcli's, from the first run
    (path / "rerun").mkdir()
    (path / "rerun" / "run-00001.rrd").write_bytes(b"old")
    (path / "rerun" / "mine.txt").write_text("keep")
    (path / "notes.txt").write_text("mine\n")
    (path / "sub").mkdir()
    with pytest.raises(RunDirError, match="add --overwrite"):
        write_run(path, "two")
    assert json.loads((path / "run.json").read_text())["tag"] == "one"
    write_run(path, "two", overwrite=True)
    assert json.loads((path / "run.json").read_text())["tag"] == "two"
    assert json.loads((path / "metrics.json").read_text())["tag"] == "two"
    assert not (path / "run.rrd").exists()  # stale: the second run wrote none
    assert not (path / "rerun" / "run-00001.rrd").exists()
    assert (path / "rerun" / "mine.txt").read_text() == "keep"
    assert (path / "notes.txt").read_text() == "mine\n" and (path / "sub").is_dir()
    assert leftovers(tmp_path) == []


def test_overwrite_of_a_folder_it_may_not_write_is_refused_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``chmod 555 run1`` then ``--overwrite`` (issue 31): refused before anything moves,
    one line; a replacement that fails part-way says so. (os.access is patched: the suite
    may run as root, whom permissions do not stop.)"""
    path = write_run(tmp_path / "run", "one")
    real_access = os.access
    monkeypatch.setattr(
        rundir.os, "access", lambda p, mode: Path(p) != path and real_access(p, mode)
    )
    with pytest.raises(RunDirError, match="permission denied; nothing was replaced"):
        write_run(path, "two", overwrite=True)
    assert json.loads((path / "run.json").read_text())["tag"] == "one"
    assert leftovers(tmp_path) == []
    monkeypatch.undo()
    real_replace, moved = os.replace, list[object]()

    def replace(src, dst):
        if moved:
            raise PermissionError(13, "Permission denied")
        moved.append(dst)
        real_replace(src, dst)

    monkeypatch.setattr(rundir.os, "replace", replace)
    with pytest.raises(RunDirError, match=r"failed part-way .*may mix old and new files"):
        write_run(path, "two", overwrite=True)
    assert leftovers(tmp_path) == []


def test_default_names_never_collide(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    paths = {write_run(None, str(k)) for k in range(3)}  # under ./reports, same second
    assert len(paths) == 3
    # the same random suffix twice in the same second: the second run draws again
    suffixes = iter(["aaaaaa", "aaaaaa", "bbbbbb"])
    monkeypatch.setattr(rundir, "_suffix", lambda: next(suffixes))
    first, second = write_run(None, "one"), write_run(None, "two")
    assert first.name.endswith("-aaaaaa") and second.name.endswith("-bbbbbb")
    assert json.loads((first / "run.json").read_text())["tag"] == "one"
    assert leftovers(tmp_path / "reports") == []


def _racer(args: tuple[str, str, int]) -> str:
    target, tag, files = args
    try:
        with RunDir(Path(target)) as rd:
            rd.write_json("run.json", {"tag": tag})
            for k in range(files):
                rd.write_text(f"part-{k}.txt", tag)
        return "won"
    except RunDirError:
        return "refused"


def test_two_processes_one_target_never_mix(tmp_path: Path) -> None:
    ctx = multiprocessing.get_context("fork" if sys.platform == "linux" else "spawn")
    with ctx.Pool(2) as pool:
        for rep in range(20):
            target = tmp_path / f"race-{rep}"
            results = pool.map(_racer, [(str(target), "A", 30), (str(target), "B", 30)])
            assert sorted(results) == ["refused", "won"], results
            tag = json.loads((target / "run.json").read_text())["tag"]
            assert {(target / f"part-{k}.txt").read_text() for k in range(30)} == {tag}
            assert leftovers(tmp_path) == []


# ----------------------------------------------------------------------------- the CLI

QUICK = ["--set", "scenario.duration_s=4"]
WRITERS = [
    ["simulate", "helicopter", *QUICK],
    ["simulate", "fixed-wing", *QUICK],
    ["simulate", "transition"],
    ["gust", "--scenario", "helicopter", "--onset", "1", *QUICK],
    ["gust", "--scenario", "helicopter", "--onset", "1", "--runs", "2", "--turbulence", "light"],
    ["gust", "--scenario", "helicopter", "--max-gust"],
    ["sweep", "tilt-rate", "--runs", "2"],
    ["corridor"],
    ["tune-check"],
]


@pytest.mark.parametrize("args", WRITERS, ids=lambda a: "-".join(a[:2]))
def test_every_writer_refuses_a_users_folder(tmp_path: Path, args: list[str]) -> None:
    folder = user_folder(tmp_path / "mine")
    for extra in ([], ["--overwrite"]) if args[0] != "tune-check" else ([],):
        res = invoke(*args, "--out", str(folder), *extra)
        assert res.exit_code == 2, (res.stdout, res.stderr)
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
        assert "not a tiltcli run directory" in lines[0]
        assert "Traceback" not in res.stderr
        assert_user_folder_intact(folder)
        assert leftovers(tmp_path) == []


@pytest.mark.parametrize("out", ["..", ".", "~", "/dev/null", "FILE/run", "LINK", "DANGLING"])
def test_bad_out_one_line_nothing_left(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, out: str):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "FILE").write_text("f")
    (tmp_path / "LINK").symlink_to(tmp_path)
    (tmp_path / "DANGLING").symlink_to(tmp_path / "nowhere")
    before = sorted(p.name for p in tmp_path.iterdir())
    res = invoke("simulate", "helicopter", "--out", out, *QUICK)
    assert res.exit_code == 2, (res.stdout, res.stderr)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_cli_overwrite_keeps_the_users_extra_file(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert invoke("corridor", "--out", str(out)).exit_code == 0
    (out / "notes.txt").write_text("mine\n")
    res = invoke("corridor", "--out", str(out), "--altitude-m", "1000")
    assert res.exit_code == 2 and "--overwrite" in res.stderr
    res = invoke("corridor", "--out", str(out), "--altitude-m", "1000", "--overwrite")
    assert res.exit_code == 0, res.stderr
    data = json.loads((out / "corridor.json").read_text())
    assert data["parameters"]["altitude_m"] == 1000.0
    assert (out / "notes.txt").read_text() == "mine\n"


def test_cli_race_on_one_out(tmp_path: Path) -> None:
    """Two real processes publish the same --out: one wins, the other exits 2, and the
    directory is the winner's alone (its corridor altitude matches its command)."""
    env = {**os.environ, "COLUMNS": "200"}
    ALTITUDES = ("0", "2000")
    for rep in range(2):
        out = tmp_path / f"race-{rep}"
        procs = [
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "tiltcli",
                    "corridor",
                    "--out",
                    str(out),
                    "--altitude-m",
                    alt,
                ],
                env=env,
                cwd=tmp_path,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
            )
            for alt in ALTITUDES
        ]
        codes = [p.wait(timeout=120) for p in procs]
        # one is refused (2); the winner exits with its own verdict: at 0 m the schedule
        # stays inside the corridor (0), at 2000 m it leaves it (1: done, claim fails)
        assert sorted(codes).count(2) == 1, [p.stderr.read() for p in procs if p.stderr]
        winner = next(k for k, c in enumerate(codes) if c != 2)
        assert codes[winner] == (0 if ALTITUDES[winner] == "0" else 1), codes
        meta = json.loads((out / "run.json").read_text())
        altitude = json.loads((out / "corridor.json").read_text())["parameters"]["altitude_m"]
        assert f"--altitude-m {altitude:g}" in meta["command"]
        assert altitude == float(ALTITUDES[winner])
        assert leftovers(tmp_path) == []
        for p in procs:
            assert p.stderr is not None
            p.stderr.close()


def test_report_refuses_to_overwrite_a_file_of_its_run(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert invoke("corridor", "--out", str(out)).exit_code == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    for name in ("run.json", "corridor.json", "config.toml", "corridor.png"):
        res = invoke("report", str(out), "--html", str(out / name))
        assert res.exit_code == 2 and res.stderr.startswith("error: "), res.stderr
        assert "not replaced" in res.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert invoke("report", str(out), "--html", str(out / "report.html")).exit_code == 0
