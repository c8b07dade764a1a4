"""Hyper-parameter search with Optuna: TPE, pruned on the steady-speed evaluations.

    roller-racer tune --algo sac --n-trials 20 --total-timesteps 200000
    roller-racer tune --algo ppo --storage postgresql://user@host/db --study-name ppo-a
    roller-racer tune --algo ppo --n-trials 0 --export-config best.yaml --export-zoo best.yml
    roller-racer tune --algo ppo --storage postgresql://... --ray-address HOST:6379 --workers 4

Each trial is a ``roller-racer train`` run of the algorithm's config (or --config, with
--set applied) with the hyper-parameters TPE samples from the algorithm's search space
(``SPACES``), into runs/tune/<study>/trial_<n>. The trial's value is its best steady speed;
after every evaluation it is reported to the median pruner, which stops trials that fall
behind the median of earlier trials at the same step (after the first third of the
budget). Every trial keeps its metrics (final and best speed, the evaluations, the wall
time, the worker) and its full config as user attributes.

The default storage is embedded: a SQLite file, runs/tune/<study>.db, no server needed.
With ``--storage postgresql://...`` (psycopg 3; the ``tune`` extra) any number of worker
processes, on one machine or several, run trials of one study at the same time. Each worker
runs ``--n-trials`` trials. Workers send a heartbeat (``--heartbeat`` seconds): a trial whose
worker died (killed, lost machine) is marked failed by the next worker that starts a trial
after two missed heartbeats, and the study goes on without it. Workers that start together
on an empty database take turns creating Optuna's tables (a PostgreSQL advisory lock):
left alone, PostgreSQL lets two ``CREATE TABLE`` of the same table both start, and the
second fails with a duplicate key.

With ``--ray-address`` the workers are Ray tasks on that cluster (``--workers`` of them, one
CPU each, wherever the cluster has one), each the worker above with the same arguments, on
a PostgreSQL storage that every node reaches; this process waits for them and exports. A
trial records the Ray node that ran it (``node``). A worker whose node died is started
again by Ray (``grid.RAY_RETRIES`` times); the trial it had in hand is failed by the heartbeat,
as for any dead worker.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import optuna
import yaml

from roller_racer import files
from roller_racer.lab import agents
from roller_racer.lab.cli import UserError, output_dir, output_file, parse_dataclass
from roller_racer.lab.train import Args as TrainArgs
from roller_racer.lab.train import SteadySpeedEval, _check_config, load_config
from roller_racer.lab.train import train as train_run


def _ppo(trial: optuna.Trial, cfg: dict[str, Any]) -> None:
    h = cfg["hyperparams"]
    h["learning_rate"] = trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True)
    h["n_steps"] = trial.suggest_categorical("n_steps", [128, 256, 512, 1024])
    h["batch_size"] = trial.suggest_categorical("batch_size", [64, 128, 256, 512, 1024])
    h["n_epochs"] = trial.suggest_categorical("n_epochs", [3, 5, 10, 20])
    h["gamma"] = trial.suggest_categorical("gamma", [0.99, 0.995, 0.999, 0.9995])
    h["gae_lambda"] = trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98, 0.99])
    h["clip_range"] = trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3])
    h["ent_coef"] = trial.suggest_float("ent_coef", 1e-8, 1e-2, log=True)
    rollout = h["n_steps"] * cfg["num_envs"]
    if h["batch_size"] > rollout:  # a minibatch cannot be larger than the rollout
        h["batch_size"] = rollout


def _off_policy(trial: optuna.Trial, cfg: dict[str, Any]) -> None:
    h = cfg["hyperparams"]
    h["learning_rate"] = trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True)
    h["gamma"] = trial.suggest_categorical("gamma", [0.98, 0.99, 0.995, 0.999])
    h["batch_size"] = trial.suggest_categorical("batch_size", [128, 256, 512])
    h["tau"] = trial.suggest_categorical("tau", [0.005, 0.01, 0.02])
    h["train_freq"] = trial.suggest_categorical("train_freq", [1, 4, 8])
    h["gradient_steps"] = trial.suggest_categorical("gradient_steps", [1, 2, 4])
    h["learning_starts"] = trial.suggest_categorical("learning_starts", [1000, 5000, 10000])
    # n-step returns (the configs' 16 made SAC and TD3 learn: docs/benchmark.md)
    h["n_steps"] = trial.suggest_categorical("n_steps", [1, 4, 16, 32])
    if cfg["algo"] == "sac":
        h["use_sde"] = trial.suggest_categorical("use_sde", [False, True])
    else:
        h["action_noise_sigma"] = trial.suggest_categorical("action_noise_sigma", [0.1, 0.3, 0.5])


def _net(trial: optuna.Trial, cfg: dict[str, Any]) -> None:
    width = trial.suggest_categorical("net_width", [64, 128, 256])
    cfg["policy_kwargs"] = {**(cfg.get("policy_kwargs") or {}), "net_arch": [width, width]}


#: The search space of each algorithm: functions that sample into a config.
SPACES = {"ppo": (_ppo, _net), "sac": (_off_policy, _net), "td3": (_off_policy, _net)}


@dataclass
class Args:
    algo: str = "ppo"
    """the algorithm to tune: ppo, sac or td3"""
    config: str | None = None
    """the base config (default: the package's configs/<algo>.yaml)"""
    set: str | None = None
    """override base-config entries, as for train: eval.every=20000,num_envs=8"""
    n_trials: int = 10
    """trials this worker runs (0: only export)"""
    total_timesteps: int | None = None
    """each trial's budget (default: the config's total_timesteps)"""
    study_name: str | None = None
    """the study (default: <algo>-RollerRacer-v0)"""
    storage: str | None = None
    """an Optuna storage URL: postgresql://..., sqlite:///... (default: runs_dir/<study>.db)"""
    heartbeat: int = 60
    """seconds between a worker's heartbeats; a trial is failed after two missed ones"""
    seed: int = 0
    """the training seed of every trial"""
    runs_dir: str = "runs/tune"
    """where the trials' runs (and the default storage) are written"""
    torch_threads: int = 1
    """torch threads of each trial"""
    export_config: str | None = None
    """write the best trial's config here (for roller-racer train --config)"""
    export_zoo: str | None = None
    """write the best trial's config as an rl-zoo3 hyper-parameter file here"""
    ray_address: str | None = None
    """a Ray cluster (ADDRESS as `ray start` printed it, or auto): run --workers workers there
    as Ray tasks, on the shared --storage postgresql://..."""
    workers: int = 2
    """workers to run on the Ray cluster (--ray-address), each running --n-trials trials"""


def storage_url(args: Args, study: str) -> str:
    """The storage URL: postgresql:// goes through psycopg 3 (SQLAlchemy's own default
    for the scheme is psycopg2)."""
    url = args.storage or f"sqlite:///{Path(args.runs_dir).resolve() / (study + '.db')}"
    if url.startswith(("postgresql://", "postgres://")):
        url = "postgresql+psycopg://" + url.split("://", 1)[1]
    return url


# the advisory lock's key: any 64-bit number, the same in every worker ("rrtune")
SCHEMA_LOCK = 0x727274756E65


@contextlib.contextmanager
def schema_lock(url: str) -> Iterator[None]:
    """Holds a PostgreSQL session-level advisory lock while the block runs (nothing for
    other databases). Optuna's RDBStorage creates its tables and Alembic's version table
    with check-then-create, which is not atomic: two workers starting together on an
    empty database both issue the CREATE TABLE, and the loser fails with a UniqueViolation
    on ``pg_type_typname_nsp_index``. Under the lock the second worker finds the schema."""
    if not url.startswith("postgresql"):
        yield
        return
    import sqlalchemy

    engine = sqlalchemy.create_engine(url, poolclass=sqlalchemy.pool.NullPool)
    try:
        with engine.connect() as conn:
            conn.execute(sqlalchemy.text("SELECT pg_advisory_lock(:k)"), {"k": SCHEMA_LOCK})
            conn.commit()
            try:
                yield
            finally:
                conn.execute(sqlalchemy.text("SELECT pg_advisory_unlock(:k)"), {"k": SCHEMA_LOCK})
                conn.commit()
    finally:
        engine.dispose()


def open_study(args: Args) -> optuna.Study:
    name = args.study_name or f"{args.algo}-RollerRacer-v0"
    url = storage_url(args, name)
    if url.startswith("sqlite:///"):
        output_file(url.removeprefix("sqlite:///"), "--storage").parent.mkdir(
            parents=True, exist_ok=True
        )
    # the heartbeat is marked experimental (since Optuna 2.9); it is what fails dead trials
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    try:
        with schema_lock(url):
            storage = optuna.storages.RDBStorage(
                url,
                heartbeat_interval=args.heartbeat,
                grace_period=2 * args.heartbeat,
                engine_kwargs={"pool_pre_ping": True},
            )
            return optuna.create_study(
                study_name=name,
                storage=storage,
                load_if_exists=True,
                direction="maximize",
                sampler=optuna.samplers.TPESampler(n_startup_trials=5, multivariate=True),
                pruner=optuna.pruners.MedianPruner(n_startup_trials=5, n_warmup_steps=0),
            )
    except Exception as e:  # SQLAlchemy's and the drivers' errors share no base class
        raise UserError(f"--storage {args.storage or url}: {type(e).__name__}: {e}") from None


def base_config(args: Args) -> dict[str, Any]:
    train_args = TrainArgs(
        algo=args.algo,
        config=args.config,
        seed=args.seed,
        total_timesteps=args.total_timesteps,
        set=args.set,
    )
    cfg = load_config(train_args)
    cfg.setdefault("hyperparams", {})
    _check_config(cfg)
    return cfg


class Objective:
    """One trial: sample, check, train with pruning, record."""

    def __init__(self, args: Args, base: dict[str, Any], study: str) -> None:
        self.args, self.base, self.study = args, base, study

    def __call__(self, trial: optuna.Trial) -> float:
        cfg = json.loads(json.dumps(self.base))  # a deep copy
        for sample in SPACES[cfg["algo"]]:
            sample(trial, cfg)
        cfg["tune"] = {"study": self.study, "trial": trial.number}
        try:
            env_kwargs = _check_config(cfg)
        except UserError as e:  # a sampled combination the algorithm refuses
            trial.set_user_attr("refused", str(e))
            raise optuna.TrialPruned(f"refused: {e}") from None
        trial.set_user_attr("config", cfg)
        trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
        trial.set_user_attr("node", _ray_node())
        run_dir = Path(self.args.runs_dir) / self.study / f"trial_{trial.number}"
        trial.set_user_attr("run_dir", str(run_dir))
        warmup = cfg["total_timesteps"] // 3

        def report(ev: SteadySpeedEval) -> bool:
            last = ev.history[-1]
            trial.report(last["steady_speed"], int(last["timesteps"]))
            return not (last["timesteps"] >= warmup and trial.should_prune())

        t0 = time.perf_counter()
        m = train_run(cfg, env_kwargs, run_dir, self.args.seed, on_evaluation=report)
        for key in ("final_steady_speed", "best_steady_speed", "total_timesteps"):
            trial.set_user_attr(key, m[key])
        trial.set_user_attr("wall_seconds", time.perf_counter() - t0)
        trial.set_user_attr("evaluations", m["evaluations"])
        if m["stopped_early"]:
            raise optuna.TrialPruned(f"pruned at {m['evaluations'][-2]['timesteps']} steps")
        return float(m["best_steady_speed"])


def export(study: optuna.Study, args: Args) -> dict[str, Any] | None:
    """Writes the best trial's config (and zoo file) where asked; returns that config."""
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not done:
        if args.export_config or args.export_zoo:
            raise UserError(f"study {study.study_name} has no complete trial to export")
        return None
    best = study.best_trial
    cfg = dict(best.user_attrs["config"])
    cfg.pop("tune", None)
    print(
        f"best trial: #{best.number}, best steady speed {best.value:.4f} m/s, params {best.params}",
        flush=True,
    )
    if args.export_config:
        files.write_text(
            args.export_config,
            f"# the best trial (#{best.number}, {best.value:.4f} m/s) of the study "
            f"{study.study_name}, exported by roller-racer tune\n"
            + yaml.safe_dump(cfg, sort_keys=False),
        )
        print(f"wrote {args.export_config}")
    if args.export_zoo:
        src = f"trial {best.number} of the study {study.study_name}"
        files.write_text(args.export_zoo, agents.zoo_file(cfg, src))
        print(f"wrote {args.export_zoo}")
    return cfg


def _ray_node() -> str | None:
    """The id of the Ray node this process runs on, if it is a Ray worker."""
    try:
        import ray
    except ImportError:
        return None
    return ray.get_runtime_context().get_node_id() if ray.is_initialized() else None


def _ray_worker(args: Args) -> dict[str, Any]:
    """One worker as a Ray task: ``run(args)`` on this node; what it ran."""
    study = run(args)
    node = _ray_node()
    mine = [t.number for t in study.trials if t.user_attrs.get("node") == node]
    return {"node": node, "trials": mine}


def check_cluster_args(args: Args) -> None:
    """What ``--ray-address`` needs: a storage every node reaches, workers, a Ray head."""
    from roller_racer.lab.grid import check_ray_address

    if not (args.storage or "").startswith(("postgresql://", "postgres://")):
        raise UserError(
            "--ray-address: the workers share one study through a server all nodes reach: "
            "give --storage postgresql://..."
        )
    if args.workers < 1:
        raise UserError(f"--workers must be >= 1, got {args.workers}")
    check_ray_address(args.ray_address or "")


def on_ray(args: Args) -> list[dict[str, Any]]:
    """Runs ``args.workers`` workers as Ray tasks on the cluster at ``args.ray_address``,
    each ``run`` of ``args`` without the Ray flags and the exports; returns what each ran."""
    import dataclasses

    import ray

    worker = dataclasses.replace(
        args,
        ray_address=None,
        export_config=None,
        export_zoo=None,
        # by its full path: a Ray worker's working directory is not this one's
        runs_dir=str(Path(args.runs_dir).resolve()),
    )
    # (the grid's retries: the same failures)
    from roller_racer.lab.grid import RAY_RETRIES, init_ray

    init_ray(args.ray_address)
    try:
        task = ray.remote(num_cpus=1, max_retries=RAY_RETRIES, retry_exceptions=False)
        done = ray.get([task(_ray_worker).remote(worker) for _ in range(args.workers)])
    finally:
        ray.shutdown()
    for d in done:
        print(f"worker on node {d['node']}: trials {d['trials']}", flush=True)
    return done


def main(argv: list[str] | None = None) -> optuna.Study:
    args = parse_dataclass(Args, argv, __doc__)
    if args.algo not in SPACES:
        raise UserError(f"--algo must be one of {', '.join(SPACES)}, got {args.algo!r}")
    if args.ray_address:
        import dataclasses

        check_cluster_args(args)
        if args.n_trials > 0:  # a bad config is an error here, before the cluster is asked
            base_config(args)
        exports = (("--export-config", args.export_config), ("--export-zoo", args.export_zoo))
        for flag, path in exports:
            if path:
                output_file(path, flag)
        on_ray(args)
        return run(dataclasses.replace(args, ray_address=None, n_trials=0))
    return run(args)


def run(args: Args) -> optuna.Study:
    """A worker of ``args``: its trials, then the exports."""
    base = base_config(args) if args.n_trials > 0 else {}
    output_dir(args.runs_dir, "--runs-dir")
    for flag, path in (("--export-config", args.export_config), ("--export-zoo", args.export_zoo)):
        if path:
            output_file(path, flag)
    study = open_study(args)
    import torch

    torch.set_num_threads(args.torch_threads)
    if args.n_trials > 0:
        print(
            f"study {study.study_name} ({len(study.trials)} trials so far): "
            f"{args.n_trials} more trials of {base['total_timesteps']} steps",
            flush=True,
        )
        study.optimize(Objective(args, base, study.study_name), n_trials=args.n_trials)
    export(study, args)
    return study
