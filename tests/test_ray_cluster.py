"""A real (two-node) Ray cluster on this machine: the same table as local processes.

Each node is its own `ray start` (own temp dir, own ports, 2 CPUs, started from its
own working directory), both on 127.0.0.1; the driver runs from a third directory, so
a run that wrote relative to the driver's working directory would be lost. Each run
reserves 2 CPUs (smoother + frontend process), so two runs at once cannot share a node.
"""

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from .conftest import run_cli
from .test_experiments import assert_same_tables, table, write_grid

pytest.importorskip("ray")
pytestmark = pytest.mark.slow

RAY = str(Path(sys.executable).with_name("ray"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _node_args(temp_dir: str) -> list[str]:
    ports = {
        "node-manager-port",
        "object-manager-port",
        "dashboard-agent-listen-port",
        "dashboard-agent-grpc-port",
        "metrics-export-port",
        "runtime-env-agent-port",
    }
    return [
        "--node-ip-address=127.0.0.1",
        "--num-cpus=2",
        "--object-store-memory=100000000",
        f"--temp-dir={temp_dir}",
        "--disable-usage-stats",
        "--block",  # stays in the foreground; SIGTERM stops this node's processes
        *(f"--{name}={_free_port()}" for name in sorted(ports)),
    ]


@pytest.fixture
def two_node_cluster(tmp_path, monkeypatch):
    # Ray >= 2.61 refuses a multi-node cluster without token authentication; the
    # nodes and the driver (subprocesses: they inherit the environment) share one
    # token. Older Rays ignore these variables.
    monkeypatch.setenv("RAY_AUTH_MODE", "token")
    monkeypatch.setenv("RAY_AUTH_TOKEN", secrets.token_hex(32))
    port = _free_port()
    procs, temp_dirs = [], []
    try:
        for i, extra in enumerate(
            (
                ["--head", f"--port={port}", "--include-dashboard=false"],
                [f"--address=127.0.0.1:{port}"],
            )
        ):
            # short temp dirs: Ray's Unix socket paths must stay under ~107 characters
            temp_dirs.append(tempfile.mkdtemp(prefix=f"mvray{i}_", dir="/tmp"))
            cwd = tmp_path / f"node{i}"
            cwd.mkdir()
            log = open(cwd / "ray.log", "w")  # noqa: SIM115 (closed with the process)
            procs.append(
                subprocess.Popen(
                    [RAY, "start", *extra, *_node_args(temp_dirs[-1])],
                    cwd=cwd,
                    stdout=log,
                    stderr=subprocess.STDOUT,
                    start_new_session=True,
                )
            )
            if i == 0:
                _wait_for_port(port, procs[0], cwd / "ray.log")
        _wait_for_nodes(f"127.0.0.1:{port}", 2)
        yield f"127.0.0.1:{port}"
    finally:
        for proc in reversed(procs):  # only the processes this fixture started
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in reversed(procs):
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        for d in temp_dirs:
            shutil.rmtree(d, ignore_errors=True)


def _wait_for_port(port: int, proc: subprocess.Popen, log: Path) -> None:
    deadline = time.time() + 90
    while time.time() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"ray head exited: {log.read_text()[-2000:]}")
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.5)
    pytest.fail("ray head did not open its port within 90 s")


def _wait_for_nodes(address: str, count: int) -> None:
    code = (
        "import ray, sys, time\n"
        f"ray.init(address={address!r}, log_to_driver=False)\n"
        "for _ in range(120):\n"
        "    if sum(n['Alive'] for n in ray.nodes()) >= %d: sys.exit(0)\n"
        "    time.sleep(0.5)\n"
        "sys.exit(1)\n" % count
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, f"cluster not up: {result.stderr[-2000:]}"


def test_two_node_cluster_equals_local_executor(two_node_cluster, tmp_path):
    """Fails if runs write relative to the driver's working directory (the nodes run
    elsewhere: result.json would be missing from the driver's folder), or if the
    cluster's numbers differ from local processes'. With 2 CPUs reserved per run and
    2 per node, runs in flight together sit on different nodes: both nodes are used."""
    exp = write_grid(tmp_path / "grid.yaml", seeds=(0,), grid="smoother.lag_s: [1, 3]")
    local = run_cli(
        "experiment", str(exp), "--out", str(tmp_path / "local"), "--jobs", "2"
    )
    assert local.returncode == 0, local.stderr
    driver = tmp_path / "driver"
    driver.mkdir()
    ray = run_cli(
        "experiment",
        str(exp),
        "--out",
        "out_ray",  # relative to the driver, which the nodes do not share
        "--executor",
        "ray",
        "--address",
        two_node_cluster,
        cwd=driver,
    )
    assert ray.returncode == 0, ray.stderr
    rows = table(driver / "out_ray")
    assert len(rows) == 2 and all(r["status"] == "done" for r in rows), rows
    assert_same_tables(rows, table(tmp_path / "local"))
    nodes = {
        json.loads(p.read_text())["executed_on"]
        for p in (driver / "out_ray" / "runs").glob("*/result.json")
    }
    assert len(nodes) == 2, nodes
