"""Every command the README shows is run, in order, in a fresh folder (issue 32.6): a
README example that fails fails the suite.

The examples are read from the README's ``bash`` blocks (the quick start's ``pip
install`` lines are CI's own job and are left out). Shell lines that create files
(``printf``) run in a shell; ``tiltcli`` lines run in-process, with globs expanded and a
``| jq .key`` tail checked against the JSON printed. Only examples that need what a test
machine has not are left out, each with its reason (:data:`NOT_RUN`), and the test
prints what it ran.
"""

from __future__ import annotations

import glob
import json
import re
import shlex
import subprocess
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tiltcli.cli.main import app

README = Path(__file__).resolve().parents[1] / "README.md"

#: example -> why it is not run here
NOT_RUN = {
    "tiltcli optimize --direction back": (
        "minutes of IPOPT on two cores (test_optimize.py solves the back problem)"
    ),
    "tiltcli optimize --pareto": "about 20 solves (test_optimize.py flies a front)",
    "tiltcli simulate transition --rerun spawn": "opens the rerun viewer's window",
    "tiltcli gust --turbulence severe --runs 5000 --scheduler tcp://scheduler:8786": (
        "needs a Dask cluster at host 'scheduler' (a real local cluster flies a campaign "
        "in tests/test_dask_cluster.py)"
    ),
}


def examples() -> list[str]:
    """The command lines of the README's bash blocks, comments cut, in order."""
    lines, inside = [], False
    for line in README.read_text(encoding="utf-8").splitlines():
        if line.startswith("```"):
            inside = line.strip() == "```bash"
            continue
        text = line.strip()
        if not inside or not text or text.startswith(("pip ", "python ", "ruff ", "#")):
            continue
        if "python " in text or "benchmarks/" in text:  # developer commands, not examples
            continue
        lines.append(re.sub(r"\s+#\s.*$", "", text).strip())
    return lines


def _jq_key(tail: str) -> list[str]:
    """``.metrics`` or ``'.parameters'`` -> the key path."""
    return [k for k in tail.strip().strip("'\"").split(".") if k]


def test_readme_examples_are_found() -> None:
    found = examples()
    assert len(found) >= 30
    assert "tiltcli simulate transition" in " ".join(found)
    assert all(not e.startswith("pip") for e in found)
    for skipped in NOT_RUN:
        assert skipped in found, f"NOT_RUN names an example the README no longer has: {skipped}"


@pytest.mark.slow
def test_every_readme_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    ran: list[str] = []
    failed: list[str] = []
    for line in examples():
        if line in NOT_RUN:
            print(f"not run: {line}  ({NOT_RUN[line]})")
            continue
        if not line.startswith("tiltcli "):
            proc = subprocess.run(line, shell=True, cwd=tmp_path, capture_output=True, text=True)
            (ran if proc.returncode == 0 else failed).append(f"{line}  -> {proc.returncode}")
            continue
        command, _, jq = line.partition(" | jq ")
        args = []
        for word in shlex.split(command)[1:]:
            args.extend(sorted(glob.glob(word)) if any(c in word for c in "*?") else [word])
        res = runner.invoke(app, args, prog_name="tiltcli")
        # exit 1 is a result (a claim fails: --poly "1,1,2,8" is unstable by design)
        ok = res.exit_code in (0, 1) and (
            res.exception is None or isinstance(res.exception, SystemExit)
        )
        if ok and jq:
            value = json.loads(res.stdout)
            for key in _jq_key(jq):
                value = value[key]
        (ran if ok else failed).append(f"{line}  -> exit {res.exit_code}")
        if not ok:
            failed[-1] += f": {(res.stderr or '').strip()[-300:]}"
    print("ran:\n  " + "\n  ".join(ran))
    assert not failed, "\n".join(failed)
    assert len(ran) >= 30
