"""roller-racer tune: Optuna studies in the embedded default storage and on a real
PostgreSQL server shared by worker processes, one of them killed. Needs the ``tune`` extra."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from extras import need  # noqa: E402, I001

optuna = need("optuna")
need("psycopg")

import loopback  # noqa: E402

from roller_racer.lab import tune  # noqa: E402
from roller_racer.lab.train import Args as TrainArgs  # noqa: E402
from roller_racer.lab.train import load_config  # noqa: E402

import pg  # noqa: E402

# small trials: 4 envs, 4096 steps, an evaluation every 2048 steps of 20 s
SMALL = [
    "--total-timesteps",
    "4096",
    "--set",
    "num_envs=4,eval.every=2048,eval.seconds=20,eval.tail=10",
]
States = optuna.trial.TrialState


def worker(storage: str, runs: Path, *flags: str) -> list[str]:
    """A ``roller-racer tune`` worker process on the study ``s``."""
    return [
        sys.executable,
        "-m",
        "roller_racer.lab.cli",
        "tune",
        "--algo",
        "ppo",
        "--study-name",
        "s",
        "--storage",
        storage,
        "--runs-dir",
        str(runs),
        *flags,
    ]


def test_the_default_storage_is_a_local_file_and_the_best_trial_exports(tmp_path):
    study = tune.main(
        ["--algo", "ppo", "--n-trials", "2", *SMALL, "--runs-dir", str(tmp_path)]
        + ["--export-config", str(tmp_path / "best.yaml")]
        + ["--export-zoo", str(tmp_path / "best.yml")]
    )
    assert (tmp_path / "ppo-RollerRacer-v0.db").is_file()
    # a second process opens the same study from the file
    again = optuna.load_study(
        study_name="ppo-RollerRacer-v0", storage=f"sqlite:///{tmp_path / 'ppo-RollerRacer-v0.db'}"
    )
    trials = again.trials
    assert [t.number for t in trials] == [0, 1]
    assert all(t.state == States.COMPLETE for t in trials)
    for t in trials:
        assert t.value == t.user_attrs["best_steady_speed"]
        assert t.user_attrs["total_timesteps"] >= 4096
        assert len(t.user_attrs["evaluations"]) == 3  # 2048, 4096 and the final one
        assert (Path(t.user_attrs["run_dir"]) / "metrics.json").is_file()
    best = max(trials, key=lambda t: t.value)
    assert study.best_trial.number == best.number
    # the exported config is the best trial's, and train reads it
    cfg = load_config(TrainArgs(algo="ppo", config=str(tmp_path / "best.yaml")))
    for k in ("learning_rate", "n_epochs", "gamma", "gae_lambda", "clip_range", "ent_coef"):
        assert cfg["hyperparams"][k] == best.params[k], k
    assert cfg["policy_kwargs"]["net_arch"] == [best.params["net_width"]] * 2
    zoo = yaml.safe_load((tmp_path / "best.yml").read_text())["RollerRacer-v0"]
    assert zoo["learning_rate"] == best.params["learning_rate"] and zoo["n_envs"] == 4


def test_a_trial_behind_the_pruner_stops_at_its_evaluation(tmp_path):
    args = tune.Args(algo="ppo", runs_dir=str(tmp_path), total_timesteps=8192)
    args.set = "num_envs=4,eval.every=2048,eval.seconds=20,eval.tail=10"
    base = tune.base_config(args)
    # a pruner that prunes every trial at its first report after the warm-up third
    study = optuna.create_study(direction="maximize", pruner=optuna.pruners.ThresholdPruner(10.0))
    study.optimize(tune.Objective(args, base, "p"), n_trials=1)
    (t,) = study.trials
    assert t.state == States.PRUNED
    steps = [e["timesteps"] for e in t.user_attrs["evaluations"]]
    # evaluations at 2048 (before the warm-up third of 8192: not pruned) and 4096 (pruned),
    # then the final one of the stopped run
    assert steps[:2] == [2048, 4096] and len(steps) == 3
    assert t.user_attrs["total_timesteps"] < 8192


def test_bad_storage_and_algorithm_are_user_errors(tmp_path, capsys):
    from roller_racer.lab import cli

    assert cli.main(["tune", "--algo", "a2c"]) == 2
    assert "--algo must be one of" in capsys.readouterr().err
    bad = "postgresql://nobody@127.0.0.1:1/none"
    assert cli.main(["tune", "--n-trials", "0", "--storage", bad]) == 2
    assert "--storage" in capsys.readouterr().err


def test_workers_share_a_study_on_postgresql_and_a_killed_workers_trial_fails(tmp_path):
    with pg.server() as url:
        # the server listens on loopback alone (listen_addresses), and on something there
        ports = loopback.listening(pg.pids(url))
        assert ports and not loopback.not_loopback(a for _, a, _ in ports), ports
        runs = tmp_path / "runs"
        # two workers at once, two trials each
        procs = [
            subprocess.Popen(
                worker(url, runs, "--n-trials", "2", "--heartbeat", "1", *SMALL),
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
            for _ in range(2)
        ]
        outs = [p.communicate(timeout=600)[0] for p in procs]
        # the whole output of a failed worker (a list's repr would be cut short)
        failed = "\n".join(o for p, o in zip(procs, outs, strict=True) if p.returncode)
        assert [p.returncode for p in procs] == [0, 0], failed
        study = optuna.load_study(
            study_name="s", storage=tune.storage_url(tune.Args(storage=url), "s")
        )
        trials = study.trials
        assert sorted(t.number for t in trials) == [0, 1, 2, 3]  # none lost, none twice
        assert all(t.state == States.COMPLETE for t in trials)
        workers = sorted({t.user_attrs["worker"] for t in trials})
        assert len(workers) == 2
        assert all(sum(t.user_attrs["worker"] == w for t in trials) == 2 for w in workers)
        assert len({Path(t.user_attrs["run_dir"]) for t in trials}) == 4

        # a worker killed in the middle of a long trial
        long = ["--total-timesteps", "10000000", "--set", "num_envs=4"]
        victim = subprocess.Popen(
            worker(url, runs, "--n-trials", "1", "--heartbeat", "1", *long),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            running = [
                t for t in study.get_trials(states=(States.RUNNING,)) if "worker" in t.user_attrs
            ]
            if running:
                break
            time.sleep(0.5)
        assert running, "the worker never started its trial"
        (killed,) = running
        assert killed.user_attrs["worker"].endswith(f":{victim.pid}")
        time.sleep(2.0)  # into training, heartbeats sent
        os.kill(victim.pid, signal.SIGKILL)
        victim.wait(timeout=30)
        time.sleep(3.0)  # more than the grace period (two heartbeats)
        survivor = subprocess.run(
            worker(url, runs, "--n-trials", "1", "--heartbeat", "1", *SMALL),
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert survivor.returncode == 0, survivor.stdout + survivor.stderr
        states = {t.number: t.state for t in study.get_trials()}
        assert states[killed.number] == States.FAIL
        assert sorted(states) == [0, 1, 2, 3, 4, 5]
        assert [n for n, s in states.items() if s == States.COMPLETE] == [0, 1, 2, 3, 5]


def test_a_worker_waits_for_the_schema_lock_before_creating_the_tables():
    # Workers starting together on an empty database raced on CREATE TABLE alembic_version
    # (a UniqueViolation in one of them). While another session holds the schema lock, a
    # worker opening the study must wait and create nothing; once it is released, it goes on.
    import threading

    import sqlalchemy

    with pg.server() as url:
        sa_url = tune.storage_url(tune.Args(storage=url), "s")
        engine = sqlalchemy.create_engine(sa_url, poolclass=sqlalchemy.pool.NullPool)

        def tables() -> set[str]:
            return set(sqlalchemy.inspect(engine).get_table_names())

        opened: list[optuna.Study] = []
        with engine.connect() as holder:
            holder.execute(sqlalchemy.text("SELECT pg_advisory_lock(:k)"), {"k": tune.SCHEMA_LOCK})
            t = threading.Thread(
                target=lambda: opened.append(
                    tune.open_study(tune.Args(storage=url, study_name="s"))
                )
            )
            t.start()
            t.join(timeout=3.0)
            assert t.is_alive() and not opened, "open_study did not wait for the lock"
            assert tables() == set(), "tables were created under another session's lock"
            holder.execute(
                sqlalchemy.text("SELECT pg_advisory_unlock(:k)"), {"k": tune.SCHEMA_LOCK}
            )
            t.join(timeout=120)
        assert not t.is_alive() and [s.study_name for s in opened] == ["s"]
        assert {"studies", "trials", "alembic_version"} <= tables()
        engine.dispose()


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_the_off_policy_space_samples_n_step_returns_into_the_config(algo):
    """A trial's parameters land in the config train runs, n-step returns among them, over
    the algorithm's own config (the rest of it unchanged)."""
    fixed = {
        "learning_rate": 1e-3,
        "gamma": 0.99,
        "batch_size": 128,
        "tau": 0.02,
        "train_freq": 8,
        "gradient_steps": 4,
        "learning_starts": 1000,
        "n_steps": 4,
        "net_width": 64,
    }
    fixed |= {"use_sde": True} if algo == "sac" else {"action_noise_sigma": 0.5}
    base = load_config(TrainArgs(algo=algo))
    cfg = load_config(TrainArgs(algo=algo))
    for sample in tune.SPACES[algo]:
        sample(optuna.trial.FixedTrial(fixed), cfg)
    width = fixed.pop("net_width")
    assert cfg["hyperparams"] == base["hyperparams"] | fixed
    assert base["hyperparams"]["n_steps"] == 16 and cfg["hyperparams"]["n_steps"] == 4
    assert cfg["policy_kwargs"] == (base["policy_kwargs"] or {}) | {"net_arch": [width, width]}
