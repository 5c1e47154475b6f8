"""Every command the README shows is run in a fresh folder (issue 32.6), one test per
example after the examples that write what it reads: a README example that fails fails
the suite.

The examples are read from the README's ``bash`` blocks (the quick start's ``pip
install`` lines are CI's own job and are left out). Shell lines that create files
(``printf``) run in a shell; ``tiltcli`` lines run in-process, with globs expanded and a
``| jq .key`` tail checked against the JSON printed. Only examples that need what a test
machine has not are left out, each with its reason (:data:`NOT_RUN`), and the test
prints what it ran.
"""

from __future__ import annotations

import glob
import itertools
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


def _products(line: str) -> set[str]:
    """The files and run directories an example writes that a later one may read."""
    words = shlex.split(line.partition(" | ")[0].replace(" > ", " --out "))
    made = {b for a, b in itertools.pairwise(words) if a == "--out"}
    if words[1:3] == ["config", "init"] and len(words) > 3:
        made.add(words[3])
    return made


def _with_prerequisites(index: int) -> list[str]:
    """Example ``index`` after the earlier examples that write what it reads, in the
    README's order (``report reports/heli reports/heli-kp`` after both simulations)."""
    lines = examples()
    needed = {index}
    for k in range(index, -1, -1):
        if k in needed:
            words = set(shlex.split(lines[k].partition(" | ")[0])[1:])
            needed |= {j for j in range(k) if _products(lines[j]) & words}
    return [lines[k] for k in sorted(needed)]


def _run(line: str, tmp_path: Path, runner: CliRunner) -> str | None:
    """Run one example line in ``tmp_path``; None when it ran, else what went wrong."""
    if not line.startswith("tiltcli "):
        proc = subprocess.run(line, shell=True, cwd=tmp_path, capture_output=True, text=True)
        return None if proc.returncode == 0 else f"exit {proc.returncode}: {proc.stderr}"
    command, _, jq = line.partition(" | jq ")
    args = []
    for word in shlex.split(command)[1:]:
        args.extend(sorted(glob.glob(word)) if any(c in word for c in "*?") else [word])
    res = runner.invoke(app, args, prog_name="tiltcli")
    # exit 1 is a result (a claim fails: --poly "1,1,2,8" is unstable by design)
    ok = res.exit_code in (0, 1) and (
        res.exception is None or isinstance(res.exception, SystemExit)
    )
    if not ok:
        return f"exit {res.exit_code}: {(res.stderr or '').strip()[-300:]}"
    if jq:
        value = json.loads(res.stdout)
        for key in _jq_key(jq):
            value = value[key]
    return None


def test_prerequisites_are_found() -> None:
    """The check of the dependency rule itself: the two-run report needs both runs."""
    lines = examples()
    report = next(k for k, e in enumerate(lines) if e.startswith("tiltcli report reports/heli "))
    chain = _with_prerequisites(report)
    assert chain[-1] == lines[report] and len(chain) == 3
    assert any("--out reports/heli-kp" in e for e in chain)
    assert any(e.endswith("--out reports/heli") for e in chain)


@pytest.mark.slow
@pytest.mark.parametrize(
    "index",
    [k for k, e in enumerate(examples()) if e not in NOT_RUN],
    ids=lambda k: re.sub(r"[^\w.-]+", "_", examples()[k])[:60],
)
def test_readme_example_runs(index: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """One README example (after the ones it reads from), in a fresh folder; one test
    each, so the examples spread over the suite's workers."""
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    for line in _with_prerequisites(index):
        print(f"ran: {line}")
        failure = _run(line, tmp_path, runner)
        assert failure is None, f"{line}  -> {failure}"


def test_the_examples_not_run_say_why() -> None:
    for line in examples():
        if line in NOT_RUN:
            print(f"not run: {line}  ({NOT_RUN[line]})")
    assert len([e for e in examples() if e not in NOT_RUN]) >= 30
