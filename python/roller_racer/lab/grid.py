"""What the benchmark (``roller_racer.lab.benchmark``) needs beside a task's record: the
machine a run was measured on, result files committed one by one, the runs' scheduling
(local processes or Ray tasks, ``run_grid``), and rliable's IQM with a seeded bootstrap."""

from __future__ import annotations

import contextlib
import json
import os
import platform
import subprocess
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from roller_racer import files
from roller_racer.lab.cli import UserError

#: where the committed agents are, in rl-zoo3's layout (``<algo>/<env id>_<n>``)
AGENTS = Path("training/agents")


def references(task: str) -> dict[str, str]:
    """The reference rows of the task's record (``roller_racer.tasks``): row name -> a gait
    of ``tasks.REFERENCE_GAITS``, or the folder of a committed agent under ``AGENTS``."""
    from roller_racer import tasks

    return {
        name: ref if ref in tasks.REFERENCE_GAITS else str(AGENTS / ref)
        for name, ref in tasks.get(task).references.items()
    }


def machine() -> dict[str, Any]:
    """The machine a run was measured on: its CPU's name and, where /proc/cpuinfo tells,
    its family and model and whether it has AVX-512 (a virtual CPU's name can be the same
    for CPUs generations apart, as "AMD EPYC" was for a Zen 1 and a Zen 5 here), its cores
    and Python."""
    model = platform.processor() or ""
    fields: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            key = key.strip()
            if key in ("model name", "cpu family", "model", "flags") and key not in fields:
                fields[key] = value.strip()
            if len(fields) == 4:
                break
    except OSError:
        pass
    model = fields.get("model name", model)
    out: dict[str, Any] = {"cpu": model, "cores": os.cpu_count()}
    if "cpu family" in fields and "model" in fields:
        out["cpu_id"] = f"family {fields['cpu family']} model {fields['model']}"
    if "flags" in fields:
        out["avx512"] = "avx512f" in fields["flags"].split()
    return out | {"python": platform.python_version()}


def load_results(results: Path, grid: Iterable[str]) -> dict[str, list[dict[str, Any]]]:
    """The finished runs under ``results``, by entry (in the order of ``grid``), each list by
    seed."""
    out: dict[str, list[dict[str, Any]]] = {}
    for entry in grid:
        paths = sorted((results / entry).glob("seed_*.json"))
        runs = [json.loads(f.read_text()) for f in paths]
        if runs:
            out[entry] = sorted(runs, key=lambda r: r["seed"])
    return out


def reference_path(results: Path, name: str) -> Path:
    """The result file of the reference row ``name`` under ``results``."""
    slug = "".join(c if c.isalnum() else "_" for c in name).strip("_").lower()
    return results / "references" / f"{slug}.json"


def load_references(results: Path, names: Iterable[str]) -> list[dict[str, Any]]:
    """The measured reference rows of ``names`` under ``results``, in that order."""
    out = []
    for name in names:
        path = reference_path(results, name)
        if path.is_file():
            out.append(json.loads(path.read_text()))
    return out


def iqm(x: np.ndarray) -> float:
    """rliable's interquartile mean of scores (n_runs, n_tasks)."""
    from rliable import metrics

    return float(metrics.aggregate_iqm(x))


@contextlib.contextmanager
def bootstrap_seed(seed: int = 0) -> Iterator[None]:
    """numpy's global random state seeded for a block, and put back after it. rliable's
    StratifiedBootstrap draws its resamples with ``np.random.choice`` (its
    ``update_indices``) and never reads a ``random_state`` it is given, so without this an
    interval depends on whatever drew from the global state before."""
    state = np.random.get_state()  # noqa: NPY002 (the legacy global state rliable draws from)
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def commit(path: Path, message: str, tries: int = 10) -> None:
    """Commits one result file (only it). Another git command holding the index's lock at
    that moment is waited for: the grid runs for hours beside other work in the clone."""
    for k in range(tries):
        add = subprocess.run(["git", "add", str(path)], capture_output=True, text=True)
        done = add.returncode == 0 and (
            subprocess.run(
                ["git", "commit", "-q", "-m", message, "--", str(path)],
                capture_output=True,
                text=True,
            ).returncode
            == 0
        )
        if done:
            return
        if k == tries - 1:
            raise UserError(f"could not commit {path}: {add.stderr.strip()}")
        time.sleep(3.0)


#: a run of a grid: (entry, seed)
Run = tuple[str, int]
#: how many times Ray starts a run again whose worker or node died (not a run that raised)
RAY_RETRIES = 3


def check_ray_address(address: str, flag: str = "--ray-address") -> None:
    """A one-line error for an address where no Ray head listens: ``ray.init`` would wait
    minutes before it fails. ``auto`` (the cluster ``ray start`` left its address for) is
    Ray's to resolve, and it fails at once where there is none."""
    import socket

    if address == "auto":
        return
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit() or not host:
        raise UserError(
            f"{flag}: expected HOST:PORT (as `ray start --head` prints it) or auto, got {address!r}"
        )
    import importlib.util

    if importlib.util.find_spec("ray") is None:
        raise UserError(f"{flag} needs Ray: install the rllib extra (ray[rllib])")
    try:
        socket.create_connection((host, int(port)), timeout=5.0).close()
    except OSError as e:
        raise UserError(
            f"{flag} {address}: no Ray head answers there ({e.strerror or e}); start one with "
            "`ray start --head`"
        ) from None


#: Ray's switch for clusters of more than one node (``ray_constants.ENABLE_RAY_CLUSTER``). Off,
#: a node takes the loopback address as its own; on, as it is on Linux by default, it takes
#: the address of the interface its traffic leaves by, and its GCS and raylet listen on every
#: interface. ``--node-ip-address 127.0.0.1`` and ``ray.init(_node_ip_address="127.0.0.1")``
#: do not keep a node on loopback: Ray replaces a loopback address given there by that
#: interface's address (``services.resolve_ip_for_localhost``).
RAY_CLUSTER_SWITCH = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def init_ray(address: str | None = None, **kwargs: Any) -> None:
    """``ray.init``: joins the cluster at ``address``; or, with None or ``"local"``, starts a
    Ray of its own on this machine (never joining a cluster that runs here) on loopback
    only. Its node, its workers and this driver take 127.0.0.1 as their address, and its
    servers listen on it alone: the switch ``RAY_CLUSTER_SWITCH`` is off while Ray starts,
    in this process and in the processes Ray starts (which inherit it), and is put back
    after, so that a later ``ray.init`` of a real cluster in this process finds its
    machine's address as before. ``kwargs`` go to ``ray.init`` (``log_to_driver`` is off
    unless given)."""
    import ray

    kwargs.setdefault("log_to_driver", False)
    if address not in (None, "local"):
        ray.init(address=address, **kwargs)
        return
    from ray._private import ray_constants

    kwargs.setdefault("include_dashboard", False)
    before_env, before = os.environ.get(RAY_CLUSTER_SWITCH), ray_constants.ENABLE_RAY_CLUSTER
    os.environ[RAY_CLUSTER_SWITCH] = "0"
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        ray.init(address="local", **kwargs)
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = before
        if before_env is None:
            del os.environ[RAY_CLUSTER_SWITCH]
        else:
            os.environ[RAY_CLUSTER_SWITCH] = before_env


def _ray_run(run_one: Callable[..., Path], entry: str, seed: int, rest: Sequence[Any]) -> dict:
    """One run of a grid as a Ray task: ``run_one(entry, seed, <a scratch dir>, *rest)``
    trains it on this node, and its result comes back to the driver, which writes it (the
    node's disk may not be the driver's). The result's ``machine`` names the node. A run
    that Ray starts again after its node died starts over: its run directory (under
    ``rest[0]``) is emptied first. The run directory's ``node.json`` names the node."""
    import shutil
    import tempfile

    import ray

    node = ray.get_runtime_context().get_node_id()
    cpus = next((n["Resources"].get("CPU", 1) for n in ray.nodes() if n["NodeID"] == node), 1)
    os.environ["ROLLER_RACER_BENCHMARK_JOBS"] = str(int(cpus))  # the runs at once on this node
    run_dir = Path(rest[0]) / entry / f"seed_{seed}"
    shutil.rmtree(run_dir, ignore_errors=True)
    here = {"node": node, "node_ip": ray.util.get_node_ip_address()}
    files.write_json(run_dir / "node.json", here)  # where the run's models are
    with tempfile.TemporaryDirectory() as scratch:
        data = json.loads(Path(run_one(entry, seed, scratch, *rest)).read_text())
    data["machine"] = {**data["machine"], **here}
    return data


def run_grid(
    todo: list[Run],
    run_one: Callable[..., Path],
    rest: Sequence[Any],
    results: Path,
    jobs: int,
    done: Callable[[str, int, Path], None],
    ray_address: str | None = None,
) -> None:
    """Runs ``todo``, each as ``run_one(entry, seed, results, *rest)`` (which writes
    ``results/<entry>/seed_<seed>.json`` and returns its path), and calls ``done(entry,
    seed, path)`` as each one finishes, in the order they finish.

    Without ``ray_address`` the runs are local processes, ``jobs`` at a time, spawned, not
    forked: the parent has measured the references by then, and a child forked from a
    process whose torch and kernel threads ran hangs on their locks. With it they are Ray
    tasks on that cluster (one CPU each, as many at once as it has CPUs; a run whose node
    died is retried, ``RAY_RETRIES`` times): the driver writes each result file as it comes
    back, so that a grid on a cluster resumes as a local one does, and no file is written
    twice. The runs' directories (``rest[0]``) are on the node that ran them, under the
    same path."""
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor
    from concurrent.futures import wait as wait_futures

    pending = list(todo)
    running: dict[Any, Run] = {}
    if ray_address is None:
        spawn = multiprocessing.get_context("spawn")
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=spawn)

        def submit(e: str, s: int) -> Any:
            return pool.submit(run_one, e, s, str(results), *rest)

        def finished() -> list[Any]:
            return list(wait_futures(running, return_when=FIRST_COMPLETED)[0])

        def path_of(handle: Any, e: str, s: int) -> Path:
            return Path(handle.result())

        slots = jobs
    else:
        import ray

        init_ray(ray_address)
        # the run directories by their full path: a Ray worker's working directory is not ours
        rest = (str(Path(rest[0]).resolve()), *rest[1:])
        task = ray.remote(num_cpus=1, max_retries=RAY_RETRIES, retry_exceptions=False)(_ray_run)

        def submit(e: str, s: int) -> Any:
            return task.remote(run_one, e, s, list(rest))

        def finished() -> list[Any]:
            return list(ray.wait(list(running), num_returns=1)[0])

        def path_of(handle: Any, e: str, s: int) -> Path:
            path = results / e / f"seed_{s}.json"
            files.write_json(path, ray.get(handle))
            return path

        slots = len(todo)
    try:
        while pending or running:
            while pending and len(running) < slots:
                e, s = pending.pop(0)
                running[submit(e, s)] = (e, s)
            for handle in finished():
                e, s = running.pop(handle)
                done(e, s, path_of(handle, e, s))
    finally:
        if ray_address is None:
            pool.shutdown(cancel_futures=True)
        else:
            ray.shutdown()
