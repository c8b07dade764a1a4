"""The benchmark: every algorithm, many seeds, scored against the optimal-control bound.

    roller-racer benchmark                              (the whole grid, resuming)
    roller-racer benchmark --algos ppo,sac --seeds 0-4 --commit
    roller-racer benchmark --report-only                (docs/benchmark.md from the results)
    roller-racer benchmark --task RollerRacerGoal-v1    (the grid of the task's record:
                                                         roller_racer.lab.benchmark_task)

Each run trains one entry of ``GRID`` (an algorithm with its config of ``configs/``) with
one seed at the config's budget, evaluating the deterministic policy's steady speed in the
default env at the entry's interval of env steps (``roller-racer train``'s measurement) on an
evaluation seed apart from the training seeds (``EVAL_SEED_OFFSET + seed``). Score = steady
speed / the optimal-control bound of the default env (the family (5) optimum's ratio beside
it). A finished run leaves ``training/benchmark/<entry>/seed_<s>.json`` (the evaluations,
wall times, the steps and training seconds to 0.95 and 0.99 of the bound, the machine); a
run whose file exists is skipped, so a grid that was cut off resumes where it stopped, and
``--commit`` commits each file as it comes. Runs go one after another (``--jobs 2`` runs two
at a time, one per core: their wall times are then those of a shared machine, as the report
says).

The report (``--report`` path, default docs/benchmark.md, with plots in docs/benchmark/)
fills the page's marked sections with tables and plots; the prose around them is written by
people and kept. It aggregates with rliable: the IQM with a 95% stratified-bootstrap
interval, the median, the minimum and the fraction of seeds above 0.95; performance
profiles; IQM sample-efficiency curves over env steps and over training seconds; medians of
the time to 0.95 and 0.99.
Each run's best model is also driven on ``--robustness-vehicles`` vehicles (32) within
+-``ROBUSTNESS["spread"]`` (10%) of Table II (``roller_racer.lab.robustness``, each vehicle
against its own bound): the report's robustness column is the median over the seeds of each run's
median score and 10th percentile. ``--robustness-only`` adds these figures to finished runs
that lack them (their models must still be in ``--runs-dir``).
Needs the ``train`` and ``benchmark`` extras.
"""

from __future__ import annotations

import functools
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from roller_racer import files
from roller_racer.analysis import bound_of
from roller_racer.lab.cli import UserError, output_dir, output_file, parse_dataclass
from roller_racer.lab.grid import THRESHOLDS as THRESHOLDS  # (in grid, imported from here too)
from roller_racer.lab.grid import bootstrap_seed as _bootstrap_seed
from roller_racer.lab.grid import commit as _commit
from roller_racer.lab.grid import iqm, iqm_columns, machine, run_grid, time_to
from roller_racer.lab.grid import write_json as _write_json
from roller_racer.sections import fill_page
from roller_racer.tasks import EPISODE_SECONDS, TAIL_SECONDS

#: crossq.yaml's actor and BatchRenorm settings before they were changed: CrossQ's defaults
CROSSQ_V3 = "hyperparams.policy_delay=3,policy_kwargs.renorm_warmup_steps=100000"
#: a2c.yaml before its observations went to the policy as they are
A2C_V2 = "normalize.norm_obs=true"
#: crossq.yaml before its mirror actor on raw observations
CROSSQ_V4 = "policy=MlpPolicy,normalize.norm_obs=true"
#: tqc.yaml with SAC's tau (0.01, where tqc.yaml keeps SB3's 0.005) and 10 quantiles a critic,
#: the top one of each dropped (tqc.yaml: 25 and 2, sb3-contrib's defaults)
TQC_Q10 = (
    "hyperparams.tau=0.01,policy_kwargs.n_quantiles=10,hyperparams.top_quantiles_to_drop_per_net=1"
)
#: td3.yaml with the observations as they are (td3.yaml normalises them with VecNormalize)
TD3_RAWOBS = "normalize.norm_obs=false"
#: crossq.yaml's gradient compute a collection round in more, smaller steps: 128 gradient
#: steps on batches of 64 (crossq.yaml: 32 on batches of 256)
CROSSQ_GS128_B64 = "hyperparams.gradient_steps=128,hyperparams.batch_size=64"
#: the same with 8 envs of 32 steps a round (crossq.yaml: 4 of 64; 256 env steps a round
#: either way): half the policy's calls while collecting
CROSSQ_GS128_B64_E8 = CROSSQ_GS128_B64 + ",num_envs=8,hyperparams.train_freq=32"
#: ppo.yaml before it was tuned for wall time: 16 envs, 512-step rollouts, Gaussian noise
GRID_PPO_V1 = "num_envs=16,hyperparams.n_steps=512,hyperparams.use_sde=false,total_timesteps=600000"
#: The benchmark's entries: name -> (config file of configs/, number of seeds, evaluation
#: interval in env steps: the benchmark's own, the same for every seed of an entry[, config
#: overrides as train's --set]).
GRID: dict[str, tuple[Any, ...]] = {
    "ppo": ("ppo.yaml", 10, 25_000),
    # ppo.yaml before it was tuned for wall time (issue #16): the reference it is timed against
    "ppo-v1": ("ppo.yaml", 5, 25_000, GRID_PPO_V1),
    # Ray RLlib's PPO (issue #30): roller_racer.lab.rllib's shipped config and budget (ppo-v1's
    # settings with rewards normalised, 1.5M env steps), evaluated every 6 iterations
    "rllib-ppo": ("rllib", 5, 6 * 8192),
    "a2c": ("a2c.yaml", 5, 25_000),
    # a2c.yaml with its observations normalised by VecNormalize (issue #16's first setting)
    "a2c-v2": ("a2c.yaml", 5, 25_000, A2C_V2),
    # the mirror-equivariant policy (roller_racer.policies): pi(M s) = -pi(s)
    "a2c-mirror": ("a2c.yaml", 5, 25_000, "policy=roller_racer.policies.MirrorActorCriticPolicy"),
    # the first settings of A2C, SAC and TD3 (issue #16): white noise, normalised rewards, and
    # for the off-policy two gamma 0.995 and 4-step collection rounds; they learned nothing
    "a2c-v1": (
        "a2c.yaml",
        5,
        25_000,
        A2C_V2 + ",hyperparams.use_sde=false,hyperparams.learning_rate=0.0007",
    ),
    # A2C's circling and collapse under a2c-v2, one change at a time (issue #16): gSDE noise
    # redrawn every 4 steps instead of once per 64-step rollout; the reward's axis averaged
    # over 10 s of heading instead of 1 s (a training-env keyword: a 1 s axis turns with a
    # slow circle, so the reward pays circles as much as a straight line; the score is the
    # chord either way)
    "a2c-sf4": ("a2c.yaml", 5, 25_000, A2C_V2 + ",hyperparams.sde_sample_freq=4"),
    "a2c-tau10": ("a2c.yaml", 5, 25_000, A2C_V2 + ",env.heading_tau=10.0"),
    "a2c-sf4-tau10": (
        "a2c.yaml",
        5,
        25_000,
        A2C_V2 + ",hyperparams.sde_sample_freq=4,env.heading_tau=10.0",
    ),
    "sac": ("sac.yaml", 5, 10_000),
    # sac.yaml before n-step returns: gSDE, 1-step targets (SB3's default), 300k steps
    "sac-v2": (
        "sac.yaml",
        5,
        10_000,
        "hyperparams.use_sde=true,hyperparams.n_steps=1,total_timesteps=300000",
    ),
    "sac-v1": (
        "sac.yaml",
        5,
        10_000,
        "normalize.norm_reward=true,hyperparams.gamma=0.995,hyperparams.train_freq=4,"
        "hyperparams.gradient_steps=2,hyperparams.use_sde=false,"
        "total_timesteps=200000,hyperparams.n_steps=1",
    ),
    # sac-v2 with the gSDE actor's mean clipped to +-4 instead of SB3's +-2 (|a| <= 0.964)
    "sac-clip4": (
        "sac.yaml",
        2,
        10_000,
        "policy_kwargs.clip_mean=4.0,hyperparams.use_sde=true,hyperparams.n_steps=1,"
        "total_timesteps=300000",
    ),
    "td3": ("td3.yaml", 5, 10_000),
    # td3.yaml before n-step returns (1-step targets, SB3's default): it learned nothing
    "td3-v2": ("td3.yaml", 5, 10_000, "hyperparams.n_steps=1"),
    "td3-v1": (
        "td3.yaml",
        5,
        10_000,
        "normalize.norm_reward=true,hyperparams.gamma=0.995,hyperparams.train_freq=4,"
        "hyperparams.gradient_steps=2,total_timesteps=200000,hyperparams.n_steps=1",
    ),
    "td3-rawobs": ("td3.yaml", 5, 10_000, TD3_RAWOBS),
    "tqc": ("tqc.yaml", 5, 10_000),
    # tqc.yaml before n-step returns: gSDE, 1-step targets, 300k steps
    "tqc-v2": (
        "tqc.yaml",
        5,
        10_000,
        "hyperparams.use_sde=true,hyperparams.n_steps=1,total_timesteps=300000",
    ),
    "tqc-q10": ("tqc.yaml", 5, 10_000, TQC_Q10),
    "crossq": ("crossq.yaml", 5, 10_000),
    # crossq.yaml with CrossQ's own actor on raw observations, and on VecNormalize's (its
    # former setting)
    "crossq-rawobs": ("crossq.yaml", 5, 10_000, "policy=MlpPolicy"),
    "crossq-v4": ("crossq.yaml", 5, 10_000, CROSSQ_V4),
    "crossq-gs128-b64": ("crossq.yaml", 5, 10_000, CROSSQ_GS128_B64),
    "crossq-gs128-b64-e8": ("crossq.yaml", 5, 10_000, CROSSQ_GS128_B64_E8),
    # CrossQ's circling under crossq-v4: the reward's axis averaged over 10 s of heading
    "crossq-v4-tau10": ("crossq.yaml", 5, 10_000, CROSSQ_V4 + ",env.heading_tau=10.0"),
    # crossq.yaml before its actor and BatchRenorm settings: CrossQ's defaults of both
    "crossq-v3": ("crossq.yaml", 5, 10_000, CROSSQ_V4 + "," + CROSSQ_V3),
    "crossq-v3-tau10": (
        "crossq.yaml",
        5,
        10_000,
        CROSSQ_V4 + "," + CROSSQ_V3 + ",env.heading_tau=10.0",
    ),
    # crossq.yaml before n-step returns: gSDE, 1-step targets, 300k steps
    "crossq-v2": (
        "crossq.yaml",
        5,
        10_000,
        CROSSQ_V4 + ",hyperparams.use_sde=true,hyperparams.n_steps=1,total_timesteps=300000",
    ),
    # the same configs on the JAX backend (SBX, issue #31), each beside its SB3 entry. CrossQ's
    # mirror actor came to SBX later (roller_racer.jax_policies): until then CrossQ's pair was
    # crossq-v4 (CrossQ's own actor on normalised observations); crossq-sbx is crossq.yaml's
    # own. The default PPO config (gSDE, which the sbx backend ports to SBX's PPO:
    # roller_racer.jax_policies) and ppo-v1 (Gaussian noise, SBX's own PPO policy) both run
    "ppo-sbx": ("ppo.yaml", 10, 25_000, "backend=sbx"),
    # the same with JAX's compilation cache (the first runs fill it, the later ones load it)
    "ppo-sbx-cache": ("ppo.yaml", 10, 25_000, "backend=sbx,jax_cache=true"),
    # and with SB3's gradient clipping (one norm over both networks' gradients)
    "ppo-sbx-joint": ("ppo.yaml", 10, 25_000, "backend=sbx,jax_cache=true,grad_clip=joint"),
    "ppo-v1-sbx": ("ppo.yaml", 5, 25_000, GRID_PPO_V1 + ",backend=sbx"),
    # SBX's PPO initialises its action layer orthogonally at scale 0.01 only with ortho_init,
    # which SB3's PPO does by default (SBX's default: flax's own init everywhere)
    "ppo-v1-sbx-ortho": (
        "ppo.yaml",
        5,
        25_000,
        GRID_PPO_V1 + ",backend=sbx,policy_kwargs.ortho_init=true",
    ),
    "sac-sbx": ("sac.yaml", 5, 10_000, "backend=sbx"),
    "td3-sbx": ("td3.yaml", 5, 10_000, "backend=sbx"),
    "td3-rawobs-sbx": ("td3.yaml", 5, 10_000, TD3_RAWOBS + ",backend=sbx"),
    "tqc-sbx": ("tqc.yaml", 5, 10_000, "backend=sbx"),
    "tqc-q10-sbx": ("tqc.yaml", 5, 10_000, TQC_Q10 + ",backend=sbx"),
    "crossq-v4-sbx": ("crossq.yaml", 5, 10_000, CROSSQ_V4 + ",backend=sbx"),
    "crossq-sbx": ("crossq.yaml", 5, 10_000, "backend=sbx"),
    "crossq-gs128-b64-sbx": ("crossq.yaml", 5, 10_000, CROSSQ_GS128_B64 + ",backend=sbx"),
    "crossq-gs128-b64-e8-sbx": ("crossq.yaml", 5, 10_000, CROSSQ_GS128_B64_E8 + ",backend=sbx"),
    # the same with SB3's initialisation (init: torch, PyTorch's nn.Linear default) in place
    # of flax's, whose first actions are 3.5 times as large
    "sac-sbx-torchinit": ("sac.yaml", 5, 10_000, "backend=sbx,init=torch"),
    "td3-sbx-torchinit": ("td3.yaml", 5, 10_000, "backend=sbx,init=torch"),
    "td3-rawobs-sbx-torchinit": ("td3.yaml", 5, 10_000, TD3_RAWOBS + ",backend=sbx,init=torch"),
    "tqc-sbx-torchinit": ("tqc.yaml", 5, 10_000, "backend=sbx,init=torch"),
    "tqc-q10-sbx-torchinit": ("tqc.yaml", 5, 10_000, TQC_Q10 + ",backend=sbx,init=torch"),
    "crossq-v4-sbx-torchinit": ("crossq.yaml", 5, 10_000, CROSSQ_V4 + ",backend=sbx,init=torch"),
    "crossq-sbx-torchinit": ("crossq.yaml", 5, 10_000, "backend=sbx,init=torch"),
}
#: each SBX entry's SB3 counterpart: the same config and overrides on the other backend
SBX_PAIRS = {
    "ppo-sbx": "ppo",
    "ppo-v1-sbx": "ppo-v1",
    "sac-sbx": "sac",
    "td3-sbx": "td3",
    "td3-rawobs-sbx": "td3-rawobs",
    "tqc-sbx": "tqc",
    "tqc-q10-sbx": "tqc-q10",
    "crossq-v4-sbx": "crossq-v4",
    "crossq-sbx": "crossq",
    "crossq-gs128-b64-sbx": "crossq-gs128-b64",
    "crossq-gs128-b64-e8-sbx": "crossq-gs128-b64-e8",
}
#: SBX entries that change an SBX setting of their pair, and the SB3 entry they stand beside
SBX_VARIANTS = {
    "ppo-sbx-cache": "ppo",
    "ppo-sbx-joint": "ppo",
    "ppo-v1-sbx-ortho": "ppo-v1",
    "sac-sbx-torchinit": "sac",
    "td3-sbx-torchinit": "td3",
    "td3-rawobs-sbx-torchinit": "td3-rawobs",
    "tqc-sbx-torchinit": "tqc",
    "tqc-q10-sbx-torchinit": "tqc-q10",
    "crossq-v4-sbx-torchinit": "crossq-v4",
    "crossq-sbx-torchinit": "crossq",
}
#: The config column of an RLlib entry (``run_one_rllib``): RLlib's PPO as
#: ``roller_racer.lab.rllib`` ships it.
RLLIB = "rllib"
#: The evaluation env of training seed s is seeded with EVAL_SEED_OFFSET + s.
EVAL_SEED_OFFSET = 1_000_000
RESULTS = Path("training/benchmark")
#: A new report's page: its marked sections, for a person to write the prose around (the
#: report fills the sections of an existing page and leaves the rest as it is).
PAGE = """# Benchmark: SB3 algorithms against the optimal-control bound

<!-- benchmark-setup -->
<!-- /benchmark-setup -->

<!-- benchmark-table -->
<!-- /benchmark-table -->

<!-- benchmark-plots -->
<!-- /benchmark-plots -->

## Runs

<!-- benchmark-runs -->
<!-- /benchmark-runs -->
"""


def entry_config(entry: str, seed: int, overrides: str | None = None) -> dict[str, Any]:
    """The training config of a grid entry for one seed (``overrides`` as train's --set)."""
    from roller_racer.lab import agents

    if GRID[entry][0] == RLLIB:
        return rllib_entry_config(entry, overrides)
    from roller_racer.lab.train import Args as TrainArgs
    from roller_racer.lab.train import load_config

    config, _, every, *own_overrides = GRID[entry]
    cfg_path = agents.CONFIGS / config
    algo = agents.read_config("", str(cfg_path))["algo"]
    own = ",".join([f"eval.every={every}", *own_overrides] + ([overrides] if overrides else []))
    cfg = load_config(TrainArgs(algo=algo, config=str(cfg_path), seed=seed, set=own))
    cfg["config_file"] = f"roller_racer/configs/{config}"  # the package's, wherever it is
    return cfg


#: The robustness figures of every run: vehicles within +-spread, measured as the command does.
ROBUSTNESS: dict[str, Any] = {
    "spread": 0.1,
    "vehicles": 32,
    "seconds": EPISODE_SECONDS,
    "tail": TAIL_SECONDS,
}


def rllib_entry_config(entry: str, overrides: str | None = None) -> dict[str, Any]:
    """An RLlib entry's settings: the shipped config of ``roller_racer.lab.rllib`` and its
    budget, evaluated as ``train`` evaluates (200 s from rest, the last 60 s). Refuses what it
    cannot run: ``--set`` (the config is RLlib's, not a train config) and a missing extra."""
    if overrides:
        raise UserError(f"--set applies to SB3's configs, not to {entry} (RLlib's PPO)")
    try:
        from roller_racer.lab import rllib
    except ImportError as e:
        raise UserError(f"{entry} needs the rllib extra (ray[rllib]): {e}") from None
    every = GRID[entry][2]
    batch = 512 * 16  # a rollout: 16 envs x 512 steps
    return {
        "algo": "ppo",
        "backend": "rllib",
        "total_timesteps": rllib.Args.iterations * batch,
        "iterations": rllib.Args.iterations,
        "changes": list(rllib.SHIPPED),
        "eval": {"every": every, "every_iterations": every // batch, "seconds": 200.0},
        "config_file": "roller_racer.lab.rllib.ppo_config",
    }


def _measured(m: dict[str, Any], kx: float, history: list[dict[str, Any]]) -> dict[str, Any]:
    """A run's figures against the bound ``kx``: the final and best steady speeds and
    scores, the time to each threshold, its evaluations, where and beside how many runs."""
    return {
        "bound": kx,
        "final_steady_speed": m["final_steady_speed"],
        "final_score": m["final_steady_speed"] / kx,
        "best_steady_speed": m["best_steady_speed"],
        "best_score": m["best_steady_speed"] / kx,
        "time_to": time_to(history, kx),
        "train_seconds": m["train_seconds"],
        "evaluations": history,
        "machine": machine(),
        "jobs": int(os.environ.get("ROLLER_RACER_BENCHMARK_JOBS", "1")),
    }


def run_one_rllib(entry: str, seed: int, results: str, runs_dir: str) -> Path:
    """Trains one seed of an RLlib entry on a local Ray of its own (two CPUs: the learner
    here, one env runner) and writes its result file as ``run_one`` does; the models of the
    best evaluation and of the end are RLlib checkpoints in the run directory."""
    import ray

    from roller_racer.lab import rllib
    from roller_racer.lab.grid import init_ray

    cfg = rllib_entry_config(entry)
    kx = bound_of({})  # the default env's bound, which the evaluation drives
    run_dir = Path(runs_dir) / entry / f"seed_{seed}"
    run_dir.mkdir(parents=True, exist_ok=True)
    init_ray(num_cpus=2)  # on loopback only
    try:
        config = rllib.ppo_config(seed=seed, eval_seconds=cfg["eval"]["seconds"])
        algo = config.build_algo()
        m = rllib.train_evaluated(
            algo, cfg["iterations"], cfg["eval"]["every_iterations"], run_dir / "best"
        )
        algo.save(str((run_dir / "final").resolve()))
        algo.stop()
    finally:
        ray.shutdown()
    history = [{**e, "score": e["steady_speed"] / kx} for e in m["evaluations"]]
    training = {k: config.to_dict()[k] for k in ("gamma", "lambda", "lr", "clip_param")}
    result = {
        "env": "RollerRacer-v0",
        "backend": "rllib",
        "entry": entry,
        "algo": "ppo",
        "config": RLLIB,
        "changes": cfg["changes"],
        "overrides": None,
        "entry_overrides": None,
        "seed": seed,
        "eval_seed": None,  # RLlib's own: the evaluation runner's env, seeded from `seed`
        "budget": int(cfg["total_timesteps"]),
        **_measured(m, kx, history),
        "eval_seconds": m["eval_seconds"],
        "run_dir": str(run_dir),
        "hyperparams": training,
        "robustness": None,  # (the robustness drive takes SB3 policies)
    }
    path = Path(results) / entry / f"seed_{seed}.json"
    _write_json(path, result)  # a file is there only once the run has finished
    return path


def robustness_of(run_dir: Path, vehicles: int = ROBUSTNESS["vehicles"]) -> dict[str, Any] | None:
    """The robustness figures of a run's best model (``roller_racer.lab.robustness``), on
    ``vehicles`` vehicles (none: None)."""
    from roller_racer.lab import robustness

    if vehicles < 1:
        return None
    res, _ = robustness.evaluate_agent(
        run_dir,
        "best",
        gaits=False,
        spread=ROBUSTNESS["spread"],
        vehicles=vehicles,
        seconds=ROBUSTNESS["seconds"],
        tail=ROBUSTNESS["tail"],
    )
    return {k: res[k] for k in ("spread", "vehicles", "seed", "min_bound", "no_forward")} | {
        "summary": res["summary"]["agent"]
    }


def run_one(
    entry: str,
    seed: int,
    results: str,
    runs_dir: str,
    overrides: str | None = None,
    robustness_vehicles: int = ROBUSTNESS["vehicles"],
) -> Path:
    """Trains one (entry, seed) of the grid and writes its result file; returns the path."""
    if GRID[entry][0] == RLLIB:
        return run_one_rllib(entry, seed, results, runs_dir)
    import torch

    from roller_racer.lab.train import _check_config, train

    torch.set_num_threads(1)
    config = GRID[entry][0]
    cfg = entry_config(entry, seed, overrides)
    algo = cfg["algo"]
    env_kwargs = _check_config(cfg)
    kx = bound_of(env_kwargs)
    run_dir = Path(runs_dir) / entry / f"seed_{seed}"
    from roller_racer.lab import resume

    point = resume.cut_off(run_dir, cfg)  # a run a kill cut off resumes from its last point
    m = train(cfg, env_kwargs, run_dir, seed, eval_seed=EVAL_SEED_OFFSET + seed, resume_from=point)
    scored = [{**e, "score": e["steady_speed"] / kx} for e in m["evaluations"]]
    history = scored[:-1]  # the last is the final evaluation of the last model
    result = {
        "env": "RollerRacer-v0",
        "backend": m["backend"],
        "entry": entry,
        "algo": algo,
        "config": config,
        "overrides": overrides,
        "entry_overrides": ",".join(GRID[entry][3:]) or None,
        "seed": seed,
        "eval_seed": EVAL_SEED_OFFSET + seed,
        "budget": int(cfg["total_timesteps"]),
        **_measured(m, kx, history),
        # the last model's evaluation: a run shorter than eval.every has no other
        "final_evaluation": scored[-1],
        "eval_seconds": m["timing"]["eval_seconds"],
        # where the training seconds went: the env, the learner (its gradient steps), the
        # evaluations; the rest is the policy's actions in collection and SB3's own work
        "timing": m["timing"],
        "run_dir": str(run_dir),
        "hyperparams": cfg.get("hyperparams"),
        "robustness": robustness_of(run_dir, robustness_vehicles),
    }
    path = Path(results) / entry / f"seed_{seed}.json"
    _write_json(path, result)  # a file is there only once the run has finished
    return path


def load_results(results: Path, grid: Any = None) -> dict[str, list[dict[str, Any]]]:
    """The finished runs, by entry (in the order of ``grid``, default GRID), each list by
    seed."""
    from roller_racer.lab import grid as g

    return g.load_results(results, GRID if grid is None else grid)


def summarise(runs: list[dict[str, Any]], reps: int = 2000) -> dict[str, Any]:
    """The aggregate figures of one entry's runs (scores of the best checkpoint)."""
    from rliable import library as rly

    scores = np.array([[r["best_score"] for r in runs]]).T  # (n_runs, 1 task)
    with _bootstrap_seed():
        est, ci = rly.get_interval_estimates(
            {"x": scores},
            lambda s: np.array([iqm(s)]),
            reps=reps,
        )

    def median_of(key: str, field: str) -> float | None:
        vals = [r["time_to"][key][field] for r in runs if r["time_to"][key] is not None]
        return float(np.median(vals)) if len(vals) > len(runs) / 2 else None

    return {
        "seeds": len(runs),
        "budget": runs[0]["budget"],
        "iqm": float(est["x"][0]),
        "ci": [float(ci["x"][0][0]), float(ci["x"][1][0])],
        "median": float(np.median(scores)),
        "min": float(np.min(scores)),
        "max": float(np.max(scores)),
        "above_0.95": float(np.mean(scores >= 0.95)),
        "reached": {k: sum(r["time_to"][k] is not None for r in runs) for k in ("0.95", "0.99")},
        "median_seconds_to": {k: median_of(k, "seconds") for k in ("0.95", "0.99")},
        "median_steps_to": {k: median_of(k, "steps") for k in ("0.95", "0.99")},
        "median_train_seconds": float(np.median([r["train_seconds"] for r in runs])),
        "robustness": _robustness_summary(runs),
        "reward_median": float(np.median([reward_score(r) for r in runs])),
    }


def reward_score(run: dict[str, Any]) -> float:
    """A run's best reward rate (the mean reward per step over an evaluation's tail, the
    env's own objective) / the bound. Beside the score it tells a run that did not optimise
    its reward from one whose reward does not ask for straight lines: the default reward
    axis, a 1 s moving average of the heading, pays a slowly circling full stroke as much
    as the straight one, while the steady speed (the chord) counts what the circle gains."""
    return max(e["reward_rate"] for e in evaluations_of(run)) / run["bound"]


def evaluations_of(run: dict[str, Any]) -> list[dict[str, Any]]:
    """A run's evaluations during training; for a run that had none (a budget below
    eval.every), its last model's evaluation (``final_evaluation``). A file that has
    neither is refused by name."""
    if run["evaluations"]:
        return list(run["evaluations"])
    if run.get("final_evaluation"):
        return [run["final_evaluation"]]
    raise UserError(
        f"{run.get('entry', '?')} seed {run.get('seed', '?')}: its result file has no "
        "evaluation (neither evaluations nor final_evaluation)"
    )


def _robustness_summary(runs: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The medians over the runs of their robustness median and 10th percentile (of the runs
    that have the figures; None where none has)."""
    rob = [r["robustness"] for r in runs if r.get("robustness")]
    if not rob:
        return None
    return {
        "runs": len(rob),
        "spread": rob[0]["spread"],
        "vehicles": rob[0]["vehicles"],
        "median": float(np.median([x["summary"]["median"] for x in rob])),
        "p10": float(np.median([x["summary"]["p10"] for x in rob])),
    }


def _curves(runs: list[dict[str, Any]], key: str, grid: np.ndarray) -> np.ndarray:
    """Scores of every run on a common grid of ``key`` (timesteps or train_seconds), which
    starts at or after every run's first evaluation: the score of the latest evaluation at or
    before each point (the best-so-far is not used)."""
    out = np.empty((len(runs), len(grid)))
    for i, r in enumerate(runs):
        evals = evaluations_of(r)
        xs = np.array([e[key] for e in evals])
        ys = np.array([e["score"] for e in evals])
        idx = np.searchsorted(xs, grid, side="right") - 1
        if (idx < 0).any():
            raise ValueError(f"the grid starts before run {r['seed']}'s first evaluation")
        out[i] = ys[idx]
    return out


def write_report(results: Path, report: Path) -> dict[str, Any]:
    """The tables and plots of docs/benchmark.md from the result files, into its marked
    sections (the prose around them is written by people; a new page is ``PAGE``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import library as rly

    data = load_results(results)
    if not data:
        raise UserError(f"no results under {results}")
    figs = report.with_suffix("")
    figs.mkdir(parents=True, exist_ok=True)
    summary = {entry: summarise(runs) for entry, runs in data.items()}
    any_run = next(iter(data.values()))[0]
    bound = any_run["bound"]

    # performance profiles: the fraction of runs above each score
    taus = np.linspace(0.0, 1.05, 106)
    scores = {e: np.array([[r["best_score"] for r in runs]]).T for e, runs in data.items()}
    with _bootstrap_seed():
        prof, prof_ci = rly.create_performance_profile(scores, taus, reps=500)
    fig, ax = plt.subplots(figsize=(6, 4))
    for e in data:
        ax.plot(taus, prof[e], label=e)
        ax.fill_between(taus, prof_ci[e][0], prof_ci[e][1], alpha=0.2)
    ax.set_xlabel("score tau (steady speed / optimal-control bound)")
    ax.set_ylabel("fraction of runs with score > tau")
    ax.legend()
    fig.tight_layout()
    files.save(figs / "profiles.png", lambda p: fig.savefig(p, dpi=110))
    plt.close(fig)

    # IQM sample-efficiency curves, over env steps and over training seconds
    for key, label, name in (
        ("timesteps", "env steps", "steps.png"),
        ("train_seconds", "training seconds (evaluations excluded)", "seconds.png"),
    ):
        fig, ax = plt.subplots(figsize=(6, 4))
        for e, runs in data.items():
            _iqm_curve(ax, runs, key, e)
        ax.axhline(0.95, color="gray", lw=0.8, ls="--")
        ax.axhline(0.99, color="gray", lw=0.8, ls=":")
        ax.set_xlabel(label)
        ax.set_ylabel("IQM score")
        ax.legend()
        fig.tight_layout()
        files.save(figs / name, functools.partial(fig.savefig, dpi=110))
        plt.close(fig)

    # entries grouped by the machine their runs were measured on (wall times compare within one)
    by_machine: dict[str, list[str]] = {}
    for e, runs in data.items():
        for m in sorted({f"{r['machine']['cpu']}, {r['machine']['cores']} cores" for r in runs}):
            by_machine.setdefault(m, []).append(e)
    jobs = sorted({r.get("jobs", 1) for runs in data.values() for r in runs})

    def fmt(v: float | None, spec: str) -> str:
        return "not reached" if v is None else format(v, spec)

    setup = [
        "| the bound (m/s) | runs at a time | IQM's 95% interval |",
        "|---:|---:|---|",
        f"| {bound:.4f} | {', '.join(map(str, jobs))} | rliable, stratified bootstrap, "
        "2000 resamples |",
        "",
        "| machine (wall times compare within one) | entries |",
        "|---|---|",
        *(f"| {m} | {', '.join(es)} |" for m, es in by_machine.items()),
    ]
    table = [
        "| algorithm | seeds | budget (steps) | IQM score [95% CI] | median | min | best |"
        " seeds >= 0.95 | median time to 0.95 (s; steps) | median time to 0.99 (s; steps) |"
        " robustness: median; 10th percentile | median best reward rate / bound |",
        "|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for e, s in summary.items():
        t95, t99 = s["median_seconds_to"]["0.95"], s["median_seconds_to"]["0.99"]
        n95, n99 = s["median_steps_to"]["0.95"], s["median_steps_to"]["0.99"]
        table.append(
            f"| {e} | {s['seeds']} | {s['budget']:,} | {s['iqm']:.3f} "
            f"[{s['ci'][0]:.3f}, {s['ci'][1]:.3f}] | {s['median']:.3f} | {s['min']:.3f} | "
            f"{s['max']:.3f} | {100 * s['above_0.95']:.0f}% | {fmt(t95, '.0f')}; "
            f"{fmt(n95, ',.0f')} | {fmt(t99, '.0f')}; {fmt(n99, ',.0f')} | "
            + (
                "not measured |"
                if s["robustness"] is None
                else f"{s['robustness']['median']:.3f}; {s['robustness']['p10']:.3f} |"
            )
            + f" {s['reward_median']:.3f} |"
        )
    name = figs.name
    plots = [
        f"![performance profiles]({name}/profiles.png)",
        "",
        f"![IQM score over env steps]({name}/steps.png)",
        "",
        f"![IQM score over training seconds]({name}/seconds.png)",
    ]
    runs_table = [
        "| algorithm | seed | best score | final score | best reward rate / bound |"
        " training s | steps to 0.95 | steps to 0.99 |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for e, runs in data.items():
        for r in runs:
            t = r["time_to"]
            runs_table.append(
                f"| {e} | {r['seed']} | {r['best_score']:.4f} | {r['final_score']:.4f} | "
                f"{reward_score(r):.4f} | {r['train_seconds']:.0f} | "
                f"{fmt(t['0.95'] and t['0.95']['steps'], ',.0f')} | "
                f"{fmt(t['0.99'] and t['0.99']['steps'], ',.0f')} |"
            )
    if not report.is_file():
        files.write_text(report, PAGE)
    bodies = {
        "benchmark-setup": "\n".join(setup),
        "benchmark-table": "\n".join(table),
        "benchmark-plots": "\n".join(plots),
        "benchmark-runs": "\n".join(runs_table),
    }
    if "<!-- benchmark-backends -->" in report.read_text():  # (a page that asks for it)
        bodies["benchmark-backends"] = "\n".join(backends_table(data, summary))
        if backends_figure(data, figs / "pairs.png"):
            bodies["benchmark-backends-plot"] = (
                f"![each SBX entry beside its SB3 pair, over training seconds]({name}/pairs.png)"
            )
    fill_page(report, bodies)
    print(f"wrote {report} and {figs}/*.png")
    return summary


def _iqm_curve(ax: Any, runs: list[dict[str, Any]], key: str, label: str) -> None:
    """One entry's IQM score over ``key`` (timesteps or train_seconds) on ``ax``, with its
    95% interval, from where every run has its first evaluation to where all have their
    last."""
    from rliable import library as rly

    first = max(evaluations_of(r)[0][key] for r in runs)
    top = min(evaluations_of(r)[-1][key] for r in runs)
    grid = np.linspace(first, max(first, top), 40)
    with _bootstrap_seed():
        est, ci = rly.get_interval_estimates(
            {label: _curves(runs, key, grid)}, iqm_columns, reps=300
        )
    ax.plot(grid, est[label], label=label)
    ax.fill_between(grid, ci[label][0], ci[label][1], alpha=0.2)


def backends_figure(data: dict[str, list[dict[str, Any]]], path: Path) -> bool:
    """One panel per pair of ``SBX_PAIRS`` and ``SBX_VARIANTS`` with runs on both sides: each
    entry's IQM score over training seconds (evaluations excluded), with its 95% interval,
    as the report's other curves. False where there is no pair to draw."""
    import matplotlib.pyplot as plt

    pairs = [(b, a) for a, b in (SBX_PAIRS | SBX_VARIANTS).items() if a in data and b in data]
    if not pairs:
        return False
    cols = min(3, len(pairs))
    rows = -(-len(pairs) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3 * rows), squeeze=False)
    for ax in axes.flat[len(pairs) :]:
        ax.set_visible(False)
    for ax, (sb3, sbx) in zip(axes.flat, pairs, strict=False):
        for e in (sb3, sbx):
            label = f"{e} ({data[e][0].get('backend', 'sb3')})"
            _iqm_curve(ax, data[e], "train_seconds", label)
        ax.axhline(0.95, color="gray", lw=0.8, ls="--")
        ax.set_ylim(-0.02, 1.05)
        ax.set_xlabel("training seconds")
        ax.legend(fontsize=7, loc="lower right")
    for row in axes:
        row[0].set_ylabel("IQM score")
    fig.tight_layout()
    files.save(path, lambda p: fig.savefig(p, dpi=110))
    plt.close(fig)
    return True


def backends_table(
    data: dict[str, list[dict[str, Any]]], summary: dict[str, dict[str, Any]]
) -> list[str]:
    """Each SBX entry beside its SB3 counterpart (``SBX_PAIRS``, ``SBX_VARIANTS``; the SB3
    entry once), where both have runs: the IQM, the median training seconds to 0.95 and
    0.99 of the bound, and where the training seconds went (medians over the seeds): the
    env, the learner and its gradient steps per second, the evaluations, and the rest (the
    policy's actions while collecting, the buffers, SB3's loop and logging)."""

    def med(values: list[float]) -> float:
        return float(np.median(values))

    def fmt(v: float | None) -> str:
        return "not reached" if v is None else f"{v:.0f}"

    rows = [
        "| entry | backend | seeds | IQM score [95% CI] | median s to 0.95 | median s to 0.99 |"
        " training s | env s | learner s | gradient steps/s | evaluations s | rest s |",
        "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    shown: set[str] = set()
    for sbx, sb3 in (SBX_PAIRS | SBX_VARIANTS).items():
        if sbx not in data or sb3 not in data:
            continue
        for e in (sb3, sbx):
            if e in shown:
                continue
            shown.add(e)
            runs = [r for r in data[e] if "timing" in r]
            if not runs:
                rows.append(f"| {e} | | | (no timing in its result files) |||||||||")
                continue
            s = summary[e]
            t = [r["timing"] for r in runs]
            train = med([r["train_seconds"] for r in runs])
            keys = ("env_seconds", "learner_seconds", "gradient_steps_per_second", "eval_seconds")
            env, learner, rate, ev = (med([x[k] for x in t]) for k in keys)
            rest = med(
                [
                    r["train_seconds"] - x["env_seconds"] - x["learner_seconds"] - x["eval_seconds"]
                    for r, x in zip(runs, t, strict=True)
                ]
            )
            rows.append(
                f"| {e} | {runs[0].get('backend', 'sb3')} | {len(runs)} | {s['iqm']:.3f} "
                f"[{s['ci'][0]:.3f}, {s['ci'][1]:.3f}] | {fmt(s['median_seconds_to']['0.95'])} "
                f"| {fmt(s['median_seconds_to']['0.99'])} | {train:.0f} | {env:.1f} | "
                f"{learner:.0f} | {rate:.0f} | {ev:.0f} | {rest:.0f} |"
            )
    return rows


def _seeds(text: str) -> list[int]:
    """Seeds as ``0-4`` or ``0,2,5``."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        lo, sep, hi = part.partition("-")
        try:
            out += list(range(int(lo), int(hi) + 1)) if sep else [int(part)]
        except ValueError:
            raise UserError(f"--seeds: expected seeds like 0-4 or 0,2,5, got {text!r}") from None
    if any(s < 0 for s in out):
        raise UserError(f"--seeds must be >= 0, got {text!r}")
    return out


@dataclass
class Args:
    task: str = "RollerRacer-v0"
    """the task: RollerRacer-v0 (this module's grid), or a task whose record has a grid
    (``roller_racer.lab.benchmark_task``: the randomised, prototype and goal tasks, scored on
    their held-out vehicles, episodes and goals)"""
    algos: str | None = None
    """comma-separated entries of the task's grid (default: all of them)"""
    seeds: str | None = None
    """seeds like 0-4 or 0,2,5 (default: each entry's own count from 0)"""
    jobs: int = 1
    """runs at a time (one core each)"""
    ray_address: str | None = None
    """a Ray cluster (ADDRESS as `ray start` printed it, or auto): each run a Ray task with one
    CPU, as many at once as the cluster has CPUs (--jobs is then the cluster's); this
    process writes and commits the result files as they come"""
    results: str | None = None
    """where the result files go (<results>/<entry>/seed_<s>.json; default:
    training/benchmark, and training/benchmark/<task> for another task)"""
    runs_dir: str | None = None
    """where the runs (models, logs) go (default: runs/benchmark, runs/benchmark/<task>)"""
    report: str | None = None
    """the report written at the end (default: docs/benchmark.md;
    docs/benchmark-<name>[-v<version>].md for a record's grid: docs/benchmark-goal.md)"""
    report_only: bool = False
    """only write the report from the result files"""
    commit: bool = False
    """git-commit each result file as it is written"""
    set: str | None = None
    """override config entries of every run, as train's --set (recorded in the results)"""
    robustness_vehicles: int = ROBUSTNESS["vehicles"]
    """vehicles of each run's robustness figures (0: none; RollerRacer-v0 only)"""
    robustness_only: bool = False
    """only add the robustness figures to finished runs that lack them (models in runs_dir;
    RollerRacer-v0 only)"""
    references: bool = True
    """measure the reference rows that have no result file (the other two tasks)"""


#: the task whose benchmark is this module's; every task whose record has a ``grid`` runs
#: through ``roller_racer.lab.benchmark_task``
TASKS = ("RollerRacer-v0",)
#: the tasks whose benchmarks are history (their results and reports are kept as they
#: were) -> where a user goes instead
ARCHIVED = {
    "RollerRacerRandom-v0": (
        "docs/benchmark-random.md; its per-step entries run on "
        "RollerRacerRandomSteadyAxis-v0 and its teacher entries on RollerRacerRandom-v1"
    ),
}


def benchmarked() -> list[str]:
    """Every task ``--task`` takes: TASKS, then each record with a grid."""
    from roller_racer import tasks

    return [*TASKS, *(t.id for t in tasks.all() if t.grid and t.id not in TASKS)]


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_dataclass(Args, argv, __doc__, command="benchmark")
    if args.task in ARCHIVED:
        raise UserError(
            f"{args.task}'s benchmark is history, kept as it was: {ARCHIVED[args.task]}"
        )
    if args.task not in benchmarked():
        raise UserError(f"--task must be one of {', '.join(benchmarked())}, got {args.task!r}")
    return _main_nominal(args) if args.task == TASKS[0] else _main_task(args)


def _held(results: Path) -> files.FolderLock:
    """The results folder held while a grid runs (after every check of the arguments): one
    benchmark at a time writes a results folder (its result files, its commits)."""
    return files.FolderLock(results, "the benchmark's results folder")


def _main_nominal(args: Args) -> dict[str, Any]:
    """The benchmark on RollerRacer-v0 (this module's grid)."""
    args.results = args.results or str(RESULTS)
    args.runs_dir = args.runs_dir or "runs/benchmark"
    args.report = args.report or "docs/benchmark.md"
    entries = [a.strip() for a in (args.algos or ",".join(GRID)).split(",") if a.strip()]
    unknown = [e for e in entries if e not in GRID]
    if unknown:
        raise UserError(f"--algos: unknown {', '.join(unknown)} (the grid: {', '.join(GRID)})")
    if args.algos is None and not args.report_only:  # the whole grid: RLlib's where Ray is
        import importlib.util

        if importlib.util.find_spec("ray") is None:
            skipped = [e for e in entries if GRID[e][0] == RLLIB]
            print(f"{', '.join(skipped)}: skipped (the rllib extra is not here)", flush=True)
            entries = [e for e in entries if e not in skipped]
        if importlib.util.find_spec("sbx") is None:
            skipped = [e for e in entries if e in SBX_PAIRS or e in SBX_VARIANTS]
            print(f"{', '.join(skipped)}: skipped (the sbx extra is not here)", flush=True)
            entries = [e for e in entries if e not in skipped]
    chosen = _seeds(args.seeds) if args.seeds else None
    results = Path(args.results)
    if not args.report_only:  # the runs write their results, models and the report
        output_dir(results, "--results")
        output_dir(args.runs_dir, "--runs-dir")
    output_file(args.report, "--report")
    from roller_racer.lab.train import _check_config

    if args.ray_address and not args.report_only:
        from roller_racer.lab.grid import check_ray_address

        check_ray_address(args.ray_address)
    rllib_entries = [e for e in entries if GRID[e][0] == RLLIB]
    if rllib_entries and args.ray_address and not args.report_only:
        raise UserError(
            f"{', '.join(rllib_entries)}: an RLlib run starts a Ray of its own, not a task "
            "on --ray-address; run it without the flag"
        )
    backends = {}  # each SB3 entry's backend
    for e in entries:  # every config loads, before any run starts
        if e in rllib_entries:
            rllib_entry_config(e, args.set)
        else:
            cfg = entry_config(e, 0, args.set)
            _check_config(cfg)
            backends[e] = cfg["backend"]
    if args.robustness_only:
        for e in entries:
            for done_file in sorted((results / e).glob("seed_*.json")):
                r = json.loads(done_file.read_text())
                if r.get("robustness"):
                    continue
                run_dir = Path(args.runs_dir) / e / f"seed_{r['seed']}"
                if not (run_dir / "best_model.zip").is_file():
                    print(f"{e} seed {r['seed']}: no model in {run_dir}, skipped", flush=True)
                    continue
                r["robustness"] = robustness_of(run_dir, args.robustness_vehicles)
                if r["robustness"] is None:
                    continue
                _write_json(done_file, r)
                s = r["robustness"]["summary"]
                print(f"{e} seed {r['seed']}: median {s['median']:.3f}, p10 {s['p10']:.3f}")
                if args.commit:
                    _commit(done_file, f"benchmark: {e} seed {r['seed']}: robustness")
    elif not args.report_only:
        todo = []
        for e in entries:
            seeds = chosen if chosen is not None else list(range(GRID[e][1]))
            done = [s for s in seeds if (results / e / f"seed_{s}.json").is_file()]
            todo += [(e, s) for s in seeds if s not in done]
            print(f"{e}: {len(done)} of {len(seeds)} seeds done", flush=True)
        os.environ["ROLLER_RACER_BENCHMARK_JOBS"] = str(args.jobs)
        t0 = time.perf_counter()

        def finished(e: str, s: int, path: Path) -> None:
            print(f"[benchmark] {e} seed {s} done -> {path}", flush=True)
            if args.commit:
                _commit(path, f"benchmark: {e} seed {s}")

        # (forked: nothing has run in this process yet, and a run sees what a test patched;
        # but JAX, which the check of an SBX entry started here, does not survive a fork:
        # a grid with SBX runs starts its runs afresh)
        rest = (args.runs_dir, args.set, args.robustness_vehicles)
        context = None
        if any(backends.get(e) == "sbx" for e, _ in todo):
            import multiprocessing

            context = multiprocessing.get_context("spawn")
        with _held(results):
            run_grid(
                todo, run_one, rest, results, args.jobs, finished, args.ray_address, None, context
            )
        print(f"{len(todo)} runs in {time.perf_counter() - t0:.0f} s", flush=True)
    return write_report(results, Path(args.report))


def _main_task(args: Args) -> dict[str, Any]:
    """The benchmark on a task whose record has a grid (``roller_racer.lab.benchmark_task``)."""
    from roller_racer.lab import benchmark_task as bt

    task = args.task
    grid = bt.record(task).grid

    if args.ray_address and not args.report_only:
        from roller_racer.lab.grid import check_ray_address

        check_ray_address(args.ray_address)
    if args.robustness_only or args.robustness_vehicles != ROBUSTNESS["vehicles"]:
        raise UserError(
            f"--robustness-only and --robustness-vehicles are RollerRacer-v0's: {args.task} "
            "scores every run on its held-out vehicles"
        )
    entries = [a.strip() for a in (args.algos or ",".join(grid)).split(",") if a.strip()]
    unknown = [e for e in entries if e not in grid]
    if unknown:
        raise UserError(
            f"--algos: unknown {', '.join(unknown)} (the grid of {task}: {', '.join(grid)})"
        )
    chosen = _seeds(args.seeds) if args.seeds else None
    results = Path(args.results or bt.results_dir(task))
    runs_dir = args.runs_dir or f"runs/benchmark/{task}"
    report = Path(args.report or bt.report_path(task))
    if not args.report_only:
        output_dir(results, "--results")
        output_dir(runs_dir, "--runs-dir")
    output_file(report, "--report")
    if args.report_only:
        return bt.write_report(task, results, report)
    bt.check_entries(task, entries, args.set)
    with _held(results):
        if args.references:
            for path in bt.measure_references(task, results):
                if args.commit:
                    _commit(path, f"benchmark {task}: reference {path.stem}")
        bt.run_grid(
            task, entries, chosen, results, runs_dir, args.set, args.commit, args.jobs,
            args.ray_address,
        )  # fmt: skip
    return bt.write_report(task, results, report)
