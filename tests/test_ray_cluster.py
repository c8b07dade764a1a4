"""The benchmark grid on a real two-node Ray cluster on this machine (issue #30, item 3): a
head and a second node, one CPU each, each started by ``ray start --block`` in a session of
its own and stopped (or killed) by the test. Needs the ``rllib`` extra and the ``train`` one
(``make test`` runs this file in .venv-rllib).

The cluster, its drivers and the PostgreSQL server the tune workers share run in a network
namespace whose one interface is loopback (issue #59; ``loopback.namespace``): on Linux Ray
gives a node the address of the interface its traffic leaves by, replaces a loopback
``--node-ip-address`` by that address, and listens on every interface, so that nothing but
a machine without another interface keeps a cluster of two nodes on loopback. The test
checks that every node, driver and worker reports a loopback address and that nothing of the
cluster listens on another."""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import loopback  # noqa: E402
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
    # the cluster's own token, for every node and driver (Ray's token authentication, on by
    # default in Ray 2.61, refuses to start a node without one)
    RAY_AUTH_TOKEN=secrets.token_hex(32),
)
#: PPO runs of a few seconds: 2048 steps, evaluations of 20 s
SMALL = "total_timesteps=2048,num_envs=2,eval.every=1024,eval.seconds=20,eval.tail=10"
#: the grid's task: RollerRacer-v1's record with 20 s episodes scored from 10 s, two held-out
#: episodes and one to select on, which the driver registers (and each run, in its worker)
SMALL_TASK = "RollerRacerClusterSmall-v0"
#: the driver: registers SMALL_TASK, then runs the command line on its arguments
DRIVER = f"""
import sys
sys.path.insert(0, {str(Path(__file__).resolve().parent)!r})
from small_tasks import small_nominal
from roller_racer import tasks
from roller_racer.lab import cli
tasks.register(small_nominal("{SMALL_TASK}", dict(tasks.get("RollerRacer-v1").grid)))
sys.exit(cli.main(sys.argv[1:]))
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Cluster:
    """A head node and a second node of one CPU each, in the network namespace ``netns``
    (its command prefix); ``procs``: node id -> its process."""

    def __init__(self, netns: list[str]) -> None:
        self.netns = netns
        self.address = f"127.0.0.1:{_free_port()}"
        self.procs: dict[str, subprocess.Popen[bytes]] = {}

    def _start(self, args: list[str], before: set[str]) -> str:
        log = tempfile.TemporaryFile(mode="w+")  # what ray start says, for a failure
        proc = subprocess.Popen(
            [*self.netns, RAY, "start", "--num-cpus", "1", "--block", *args],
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
            new = set(self.nodes()["nodes"]) - before
            if new:
                (node,) = new
                self.procs[node] = proc
                return node
            time.sleep(1.0)
        raise AssertionError(f"ray start {args}: no new node within 180 s")

    def nodes(self) -> dict[str, Any]:
        """What a driver (a process of its own in the namespace) sees: the live nodes' ids
        (``nodes``) and addresses (``addresses``), and its own address (``driver``)."""
        out = subprocess.run(
            [*self.netns, sys.executable, "-c", _LIST_NODES, self.address],
            capture_output=True,
            text=True,
            timeout=120,
            env=ENV,
        )
        if out.returncode != 0:
            return {"nodes": [], "addresses": [], "driver": None}
        return dict(json.loads(out.stdout.strip().splitlines()[-1]))

    def pids(self) -> list[int]:
        """Every process of every node: each one's ``ray start`` session."""
        return [pid for proc in self.procs.values() for pid in _session(proc)]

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


def _session(proc: subprocess.Popen[bytes]) -> list[int]:
    """The processes of the session that ``proc`` leads (``start_new_session``)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            with contextlib.suppress(ProcessLookupError, PermissionError):
                if os.getsid(int(d.name)) == proc.pid:
                    out.append(int(d.name))
    return out


def _kill_session(proc: subprocess.Popen[bytes]) -> None:
    """SIGKILL to every process of the session that ``proc`` leads, whatever its process
    group; then reaps ``proc``."""
    for _ in range(3):  # (a process being started as the others die)
        for pid in _session(proc):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
    proc.wait(timeout=30)


#: prints the ids and addresses of the cluster's live nodes and its own address (in a
#: process of its own: a driver)
_LIST_NODES = """
import json, sys, ray
ray.init(address=sys.argv[1], log_to_driver=False)
alive = [n for n in ray.nodes() if n["Alive"]]
print(json.dumps({"nodes": [n["NodeID"] for n in alive],
    "addresses": [n["NodeManagerAddress"] for n in alive],
    "driver": ray.util.get_node_ip_address()}))
"""


def test_an_address_where_no_head_listens_is_a_one_line_error_at_once():
    """``ray.init`` waits minutes on an address where nothing listens; the check refuses it
    with the reason (a refused connection), without Ray."""
    from roller_racer.lab.cli import UserError
    from roller_racer.lab.grid import check_ray_address

    with pytest.raises(UserError, match="no Ray head answers there .*refused"):
        check_ray_address(f"127.0.0.1:{_free_port()}")


@pytest.fixture(scope="module")
def netns() -> Iterator[list[str]]:
    with loopback.namespace() as prefix:
        yield prefix


@pytest.fixture(scope="module")
def cluster(netns: list[str]) -> Iterator[tuple[Cluster, str, str]]:
    c = Cluster(netns)
    try:
        head, worker = c.start()
        yield c, head, worker
    finally:
        c.stop()


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(repo), *args], capture_output=True, text=True, check=True
    ).stdout


def _grid(c: Cluster, tmp_path: Path, seeds: str) -> tuple[list[str], subprocess.Popen[str]]:
    """Starts ``roller-racer benchmark --ray-address`` (the driver) on small PPO runs of
    ``seeds`` of ``SMALL_TASK``'s grid, committing into a git repository at ``tmp_path``."""
    _git(tmp_path, "init", "-q")
    for k, v in (("user.email", "t@t"), ("user.name", "t")):
        _git(tmp_path, "config", k, v)
    cmd = [sys.executable, "-c", DRIVER, "benchmark", "--task", SMALL_TASK, "--algos", "ppo"]
    cmd += ["--seeds", seeds, "--set", SMALL, "--commit"]
    cmd += ["--results", "results", "--runs-dir", "runs", "--report", "benchmark.md"]
    cmd += ["--ray-address", c.address]
    driver = subprocess.Popen(
        [*c.netns, *cmd],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=ENV,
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
        assert log.splitlines() == [f"benchmark {SMALL_TASK}: ppo {f.stem.replace('_', ' ')}"]
        assert out.count(f"ppo {f.stem.replace('_', ' ')} done") == 1
        r = json.loads(f.read_text())
        assert r["seed"] == int(f.stem[5:]) and len(r["evaluations"]) == 2
        assert r["jobs"] == 1  # one CPU per node
        # the worker that ran it, on loopback
        assert not loopback.not_loopback([r["machine"]["node_ip"]]), r["machine"]
        nodes[r["seed"]] = r["machine"]["node"]
    return nodes


def test_the_grid_spreads_its_runs_over_both_nodes(tmp_path, cluster):
    """Two runs on two nodes of one CPU each, submitted at once: one runs on each node, and
    each result file names the node that ran it (Ray's id, as ``ray.nodes()`` lists it)."""
    c, head, worker = cluster
    cmd, driver = _grid(c, tmp_path, "0-1")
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
    run = subprocess.run([*c.netns, *cmd], capture_output=True, text=True, timeout=600, env=ENV)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    m = json.loads((tmp_path / "0" / "metrics.json").read_text())
    assert m["env_steps"] == 2 * 512 * 4 and m["env_steps_per_second"] > 0
    assert np.isfinite(m["steady_speed"])
    assert (tmp_path / "0" / "checkpoint").is_dir()


def test_tune_workers_on_both_nodes_share_one_postgresql_study(tmp_path, cluster):
    """``roller-racer tune --ray-address --workers 2``: two workers as Ray tasks, one per
    node, on one study in a PostgreSQL server started here (in the cluster's namespace, on
    its loopback); four trials of two each, none lost or run twice, each naming its node;
    the driver exports the best one."""
    need("optuna")
    need("psycopg")

    import pg  # (tests/pg.py)

    c, head, worker = cluster
    with pg.server(netns=c.netns) as url:
        ports = loopback.listening(pg.pids(url))
        assert ports and not loopback.not_loopback(a for _, a, _ in ports), ports
        cmd = [sys.executable, "-m", "roller_racer.lab.cli", "tune", "--algo", "ppo"]
        cmd += ["--n-trials", "2", "--total-timesteps", "2048", "--study-name", "s"]
        cmd += ["--set", "num_envs=2,eval.every=1024,eval.seconds=20,eval.tail=10"]
        cmd += ["--storage", url, "--runs-dir", "runs", "--export-config", "best.yaml"]
        cmd += ["--ray-address", c.address, "--workers", "2"]
        run = subprocess.run(
            [*c.netns, *cmd], cwd=tmp_path, capture_output=True, text=True, timeout=600, env=ENV
        )
        assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
        # the study, read where the server is reached: in the namespace
        read = subprocess.run(
            [*c.netns, sys.executable, "-c", _READ_STUDY, url],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert read.returncode == 0, read.stderr[-3000:]
        trials = json.loads(read.stdout.strip().splitlines()[-1])
    assert sorted(t["number"] for t in trials) == [0, 1, 2, 3]
    assert all(t["state"] == "COMPLETE" for t in trials)
    nodes = sorted(t["node"] for t in trials)
    assert nodes == sorted([head, head, worker, worker])
    for t in trials:  # each trial's run, under the driver's --runs-dir by its full path
        assert Path(t["run_dir"]) == tmp_path / "runs" / "s" / f"trial_{t['number']}"
    assert (tmp_path / "best.yaml").is_file() and "best trial" in run.stdout


#: prints the trials of the study ``s`` at the storage argv[1]: number, state, node, run_dir
_READ_STUDY = """
import json, sys, optuna
from roller_racer.lab import tune
storage = tune.storage_url(tune.Args(storage=sys.argv[1]), "s")
trials = optuna.load_study(study_name="s", storage=storage).trials
print(json.dumps([{"number": t.number, "state": t.state.name, "node": t.user_attrs["node"],
    "run_dir": t.user_attrs["run_dir"]} for t in trials]))
"""


def test_every_node_driver_and_process_of_the_cluster_is_on_loopback(cluster):
    """Both nodes and a driver report loopback addresses; every process of both nodes is in
    the namespace, and none of them listens on an address that is not loopback (the GCS,
    the raylets, the workers and agents they started)."""
    c, head, worker = cluster
    seen = c.nodes()
    assert sorted(seen["nodes"]) == sorted([head, worker])
    assert seen["addresses"] and not loopback.not_loopback(seen["addresses"]), seen
    assert not loopback.not_loopback([seen["driver"]]), seen
    pids = c.pids()
    holder = int(c.netns[c.netns.index("--target") + 1])
    ns = os.readlink(f"/proc/{holder}/ns/net")
    outside = [p for p in pids if _netns_of(p) not in (ns, None)]
    assert not outside, f"processes of the cluster outside its namespace: {outside}"
    ports = loopback.listening(pids)
    names = {p: Path(f"/proc/{p}/comm").read_text().strip() for p, _, _ in ports}
    assert len({names[p] for p, _, _ in ports} & {"gcs_server", "raylet"}) == 2, names
    wrong = [(names[p], a, port) for p, a, port in ports if loopback.not_loopback([a])]
    assert not wrong, f"listening on addresses that are not loopback: {wrong}"


def _netns_of(pid: int) -> str | None:
    """The network namespace of a process (None: gone)."""
    try:
        return os.readlink(f"/proc/{pid}/ns/net")
    except OSError:
        return None


def test_a_run_whose_node_is_killed_is_run_again_and_nothing_is_lost(tmp_path, cluster):
    """The same two runs; once the second node has its run in hand, it is killed (its whole
    session: ``ray start``, the raylet, the worker running the run). Ray runs that run
    again on the head: both result files are there, written and committed once, and both
    name the head. (Last in this file: the cluster has one node after it.)"""
    c, head, worker = cluster
    cmd, driver = _grid(c, tmp_path, "0-1")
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
