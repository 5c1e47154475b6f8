"""A real Dask cluster (issue 31): a ``dask scheduler`` process and two ``dask worker``
processes on 127.0.0.1, started here as a user starts them on a cluster (each its own
interpreter, imports and environment: not a ``LocalCluster`` inside the test process),
and ``tiltcli gust --scheduler tcp://127.0.0.1:PORT`` run against them as a separate
process:

* the campaign's files are byte-identical to the same campaign flown locally;
* a worker SIGKILLed mid-campaign (its whole process group: nanny and worker) loses
  nothing: its chunks are flown again on the other worker, the files still identical;
* a scheduler that is not there is exit 2, one line, within 10 s.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

distributed = pytest.importorskip(
    "distributed", reason="the cluster extra: pip install '.[cluster]' (.ci/run installs it)"
)

CAMPAIGN = (
    "gust",
    "--turbulence",
    "light",
    "--seed",
    "5",
    "--set",
    "scenario.duration_s=20",
    "--no-plot",
    "--quiet",
    "--chunk-size",
    "10",
)
BYTE_FILES = ("runs.csv", "summary.json", "metrics.json", "config.toml")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def tiltcli(*args: str, timeout: float = 900) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "tiltcli", *args], capture_output=True, text=True, timeout=timeout
    )


class Cluster:
    """A scheduler and two workers, each a process group of its own."""

    def __init__(self, folder: Path):
        self.port = free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        env = {**os.environ, "NUMBA_NUM_THREADS": "1"}  # one core per worker
        self.logs = folder
        self.scheduler = self._start(
            ["scheduler", "--host", "127.0.0.1", "--port", str(self.port), "--no-dashboard"],
            env,
            "scheduler",
        )
        self._wait_for_port()
        self.workers = [
            self._start(
                [
                    "worker",
                    self.address,
                    "--nthreads",
                    "1",
                    "--nworkers",
                    "1",
                    "--no-dashboard",
                    "--name",
                    f"w{k}",
                ],
                env,
                f"worker{k}",
            )
            for k in range(2)
        ]
        with distributed.Client(self.address, timeout=60) as client:
            client.wait_for_workers(2, timeout=180)

    def _start(self, args: list[str], env: dict[str, str], name: str) -> subprocess.Popen[bytes]:
        log = open(self.logs / f"{name}.log", "wb")  # noqa: SIM115  (closed with the process)
        return subprocess.Popen(
            [sys.executable, "-m", "dask", *args],
            stdout=log,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
        )

    def _wait_for_port(self) -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=1):
                    return
            except OSError:
                time.sleep(0.2)
        raise AssertionError((self.logs / "scheduler.log").read_text())

    def workers_alive(self) -> int:
        with distributed.Client(self.address, timeout=30) as client:
            return len(client.scheduler_info()["workers"])

    def stop(self) -> None:
        for proc in [*self.workers, self.scheduler]:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in [*self.workers, self.scheduler]:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    c = Cluster(tmp_path_factory.mktemp("cluster"))
    try:
        yield c
    finally:
        c.stop()


@pytest.fixture(scope="module")
def local(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The campaign flown here, without a cluster."""
    out = tmp_path_factory.mktemp("local") / "run"
    res = tiltcli(*CAMPAIGN, "--runs", "400", "--out", str(out))
    assert res.returncode in (0, 1), res.stderr
    return out


def same_bytes(out: Path, ref: Path) -> None:
    for name in BYTE_FILES:
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name


@pytest.mark.slow
def test_cluster_campaign_is_byte_identical_to_local(cluster: Cluster, local: Path, tmp_path):
    out = tmp_path / "run"
    res = tiltcli(*CAMPAIGN, "--runs", "400", "--scheduler", cluster.address, "--out", str(out))
    assert res.returncode in (0, 1), res.stderr
    assert json.loads((out / "summary.json").read_text())["complete"] is True
    same_bytes(out, local)


@pytest.mark.slow
def test_worker_killed_mid_campaign_loses_nothing(cluster: Cluster, local: Path, tmp_path):
    out = tmp_path / "run"
    args = [*CAMPAIGN, "--runs", "400", "--scheduler", cluster.address, "--out", str(out)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "tiltcli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 300
    while not (out / "summary.json").exists() and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.02)  # the first chunk landed: the campaign is under way
    assert proc.poll() is None, proc.communicate()
    victim = cluster.workers[0]
    os.killpg(victim.pid, signal.SIGKILL)  # nanny and worker: the worker is gone for good
    victim.wait()
    before = json.loads((out / "summary.json").read_text())
    _stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode in (0, 1), stderr
    assert "Traceback" not in stderr
    assert before["complete"] is False and before["runs"] < 400  # killed mid-campaign
    assert cluster.workers_alive() == 1
    assert json.loads((out / "summary.json").read_text())["complete"] is True
    same_bytes(out, local)


def test_unreachable_scheduler_is_exit_2_within_10_s(tmp_path: Path):
    address = f"tcp://127.0.0.1:{free_port()}"  # nothing listens there
    t0 = time.monotonic()
    res = tiltcli(*CAMPAIGN, "--runs", "20", "--scheduler", address, "--out", str(tmp_path / "r"))
    took = time.monotonic() - t0
    assert res.returncode == 2, res.stderr
    assert res.stderr.count("\n") == 1 and "no Dask scheduler answers" in res.stderr
    assert took < 10, took
    assert not (tmp_path / "r").exists()
