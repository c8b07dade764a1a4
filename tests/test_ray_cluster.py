"""The benchmark grid on a real two-node Ray cluster on this machine (issue #30, item 3): a
head and a second node, one CPU each, each started by ``ray start --block`` in a session of
its own and stopped (or killed) by the test. Needs the ``rllib`` extra and the ``train`` one
(``make test`` runs this file in .venv-rllib)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from extras import need  # noqa: E402, I001

ray = need("ray")
need("stable_baselines3")

RAY = str(Path(sys.executable).parent / "ray")
ENV = dict(
    os.environ,
    RAY_USAGE_STATS_ENABLED="0",
    # a node registers within 60 s by default: on two cores beside the other lane, not always
    RAY_raylet_start_wait_time_s="180",
    PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
)
#: PPO runs of a few seconds: 2048 steps, evaluations of 20 s
SMALL = "total_timesteps=2048,num_envs=2,eval.every=1024,eval.seconds=20,eval.tail=10"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Cluster:
    """A head node and a second node of one CPU each; ``nodes``: node id -> its process."""

    def __init__(self) -> None:
        self.address = f"127.0.0.1:{_free_port()}"
        self.procs: dict[str, subprocess.Popen[bytes]] = {}

    def _start(self, args: list[str], before: set[str]) -> str:
        log = tempfile.TemporaryFile(mode="w+")  # what ray start says, for a failure
        proc = subprocess.Popen(
            [RAY, "start", "--num-cpus", "1", "--block", *args],
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # its own session: the node's processes are killed with it
            env=ENV,
        )
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                log.seek(0)
                raise AssertionError(f"ray start {args} exited ({proc.returncode}):\n{log.read()}")
            new = set(self._alive()) - before
            if new:
                (node,) = new
                self.procs[node] = proc
                return node
            time.sleep(1.0)
        raise AssertionError(f"ray start {args}: no new node within 180 s")

    def _alive(self) -> list[str]:
        out = subprocess.run(
            [sys.executable, "-c", _LIST_NODES, self.address],
            capture_output=True,
            text=True,
            timeout=120,
            env=ENV,
        )
        return json.loads(out.stdout.strip().splitlines()[-1]) if out.returncode == 0 else []

    def start(self) -> tuple[str, str]:
        port = self.address.rsplit(":", 1)[1]
        head = self._start(["--head", "--port", port, "--include-dashboard", "false"], set())
        return head, self._start(["--address", self.address], {head})

    def kill(self, node: str) -> None:
        """Kills the node: its ``ray start`` and every process of its session (the raylet,
        and the workers, which the raylet starts each in a process group of its own: killing
        only the group of ``ray start`` leaves the worker running a run alive until it
        notices its raylet is gone, and a run can finish in that time)."""
        _kill_session(self.procs.pop(node))

    def stop(self) -> None:
        for proc in self.procs.values():  # (nothing of a test's cluster is worth a wait)
            _kill_session(proc)
        self.procs.clear()


def _kill_session(proc: subprocess.Popen[bytes]) -> None:
    """SIGKILL to every process of the session that ``proc`` leads (``start_new_session``),
    whatever its process group; then reaps ``proc``."""
    for _ in range(3):  # (a process being started as the others die)
        for d in Path("/proc").iterdir():
            if d.name.isdigit():
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    if os.getsid(int(d.name)) == proc.pid:
                        os.kill(int(d.name), signal.SIGKILL)
    proc.wait(timeout=30)


#: prints the ids of the cluster's live nodes (in a process of its own: a driver)
_LIST_NODES = """
import json, sys, ray
ray.init(address=sys.argv[1], log_to_driver=False)
print(json.dumps([n["NodeID"] for n in ray.nodes() if n["Alive"]]))
"""


def test_an_address_where_no_head_listens_is_a_one_line_error_at_once():
    """``ray.init`` waits minutes on an address where nothing listens; the check refuses it
    with the reason (a refused connection), without Ray."""
    from roller_racer.lab.cli import UserError
    from roller_racer.lab.grid import check_ray_address

    with pytest.raises(UserError, match="no Ray head answers there .*refused"):
        check_ray_address(f"127.0.0.1:{_free_port()}")


@pytest.fixture(scope="module")
def cluster() -> Iterator[tuple[Cluster, str, str]]:
    c = Cluster()
    try:
        head, worker = c.start()
        yield c, head, worker
    finally:
        c.stop()


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(repo), *args], capture_output=True, text=True, check=True
    ).stdout


def _grid(tmp_path: Path, address: str, seeds: str) -> tuple[list[str], subprocess.Popen[str]]:
    """Starts ``roller-racer benchmark --ray-address`` (the driver) on small PPO runs of
    ``seeds``, committing into a git repository at ``tmp_path``."""
    _git(tmp_path, "init", "-q")
    for k, v in (("user.email", "t@t"), ("user.name", "t")):
        _git(tmp_path, "config", k, v)
    cmd = [sys.executable, "-m", "roller_racer.lab.cli", "benchmark", "--algos", "ppo"]
    cmd += ["--seeds", seeds, "--set", SMALL, "--robustness-vehicles", "0", "--commit"]
    cmd += ["--results", "results", "--runs-dir", "runs", "--report", "benchmark.md"]
    cmd += ["--ray-address", address]
    driver = subprocess.Popen(
        cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ENV
    )
    return cmd, driver


def _check_results(tmp_path: Path, out: str, seeds: list[int]) -> dict[int, str]:
    """Every run's result file is there, written and committed once, reported done once;
    returns the node each one names."""
    files = sorted((tmp_path / "results" / "ppo").glob("seed_*.json"))
    assert [f.name for f in files] == [f"seed_{s}.json" for s in seeds], out
    nodes = {}
    for f in files:
        log = _git(tmp_path, "log", "--format=%s", "--", str(f.relative_to(tmp_path)))
        assert log.splitlines() == [f"benchmark: ppo {f.stem.replace('_', ' ')}"]
        assert out.count(f"ppo {f.stem.replace('_', ' ')} done") == 1
        r = json.loads(f.read_text())
        assert r["seed"] == int(f.stem[5:]) and len(r["evaluations"]) == 2
        assert r["machine"]["node_ip"] and r["jobs"] == 1  # one CPU per node
        nodes[r["seed"]] = r["machine"]["node"]
    return nodes


def test_the_grid_spreads_its_runs_over_both_nodes(tmp_path, cluster):
    """Two runs on two nodes of one CPU each, submitted at once: one runs on each node, and
    each result file names the node that ran it (Ray's id, as ``ray.nodes()`` lists it)."""
    c, head, worker = cluster
    cmd, driver = _grid(tmp_path, c.address, "0-1")
    out, _ = driver.communicate(timeout=600)
    assert driver.returncode == 0, out[-4000:]
    nodes = _check_results(tmp_path, out, [0, 1])
    assert sorted(nodes.values()) == sorted([head, worker])
    for s, node in nodes.items():  # the run directory says where its models are
        assert json.loads((tmp_path / f"runs/ppo/seed_{s}/node.json").read_text())["node"] == node


def test_the_rllib_command_on_the_cluster(tmp_path, cluster):
    """``roller-racer rllib --address``: RLlib's PPO with its env runner on the cluster."""
    need("ray.rllib")
    c, head, worker = cluster
    cmd = [sys.executable, "-m", "roller_racer.lab.cli", "rllib", "--address", c.address]
    cmd += ["--iterations", "2", "--num-envs-per-env-runner", "4", "--eval-seconds", "70"]
    cmd += ["--out", str(tmp_path)]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=ENV)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    m = json.loads((tmp_path / "0" / "metrics.json").read_text())
    assert m["env_steps"] == 2 * 512 * 4 and m["env_steps_per_second"] > 0
    assert np.isfinite(m["steady_speed"])
    assert (tmp_path / "0" / "checkpoint").is_dir()


def test_tune_workers_on_both_nodes_share_one_postgresql_study(tmp_path, cluster):
    """``roller-racer tune --ray-address --workers 2``: two workers as Ray tasks, one per
    node, on one study in a PostgreSQL server started here; four trials of two each, none
    lost or run twice, each naming its node; the driver exports the best one."""
    optuna = need("optuna")
    need("psycopg")
    from roller_racer.lab import tune

    import pg  # (tests/pg.py)

    c, head, worker = cluster
    with pg.server() as url:
        cmd = [sys.executable, "-m", "roller_racer.lab.cli", "tune", "--algo", "ppo"]
        cmd += ["--n-trials", "2", "--total-timesteps", "2048", "--study-name", "s"]
        cmd += ["--set", "num_envs=2,eval.every=1024,eval.seconds=20,eval.tail=10"]
        cmd += ["--storage", url, "--runs-dir", "runs", "--export-config", "best.yaml"]
        cmd += ["--ray-address", c.address, "--workers", "2"]
        run = subprocess.run(
            cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600, env=ENV
        )
        assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
        storage = tune.storage_url(tune.Args(storage=url), "s")
        trials = optuna.load_study(study_name="s", storage=storage).trials
    assert sorted(t.number for t in trials) == [0, 1, 2, 3]
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
    nodes = sorted(t.user_attrs["node"] for t in trials)
    assert nodes == sorted([head, head, worker, worker])
    for t in trials:  # each trial's run, under the driver's --runs-dir by its full path
        assert Path(t.user_attrs["run_dir"]) == tmp_path / "runs" / "s" / f"trial_{t.number}"
    assert (tmp_path / "best.yaml").is_file() and "best trial" in run.stdout


def test_a_run_whose_node_is_killed_is_run_again_and_nothing_is_lost(tmp_path, cluster):
    """The same two runs; once the second node has its run in hand, it is killed (its whole
    session: ``ray start``, the raylet, the worker running the run). Ray runs that run
    again on the head: both result files are there, written and committed once, and both
    name the head. (Last in this file: the cluster has one node after it.)"""
    c, head, worker = cluster
    cmd, driver = _grid(tmp_path, c.address, "0-1")
    killed, was_done = None, False
    deadline = time.monotonic() + 600
    try:
        while killed is None and driver.poll() is None and time.monotonic() < deadline:
            for p in (tmp_path / "runs").glob("ppo/seed_*/node.json"):
                with contextlib.suppress(ValueError, OSError):  # (being written)
                    if json.loads(p.read_text())["node"] == worker:
                        c.kill(worker)
                        killed = int(p.parent.name[5:])
                        was_done = (tmp_path / f"results/ppo/seed_{killed}.json").exists()
            time.sleep(0.1)
        out, _ = driver.communicate(timeout=max(deadline - time.monotonic(), 1))
    finally:
        if driver.poll() is None:
            driver.kill()
    assert driver.returncode == 0, out[-4000:]
    assert killed is not None, "the second node never had a run:\n" + out
    assert not was_done, f"seed {killed} had finished before its node was killed"
    nodes = _check_results(tmp_path, out, [0, 1])
    assert nodes == {0: head, 1: head}, (killed, nodes)
