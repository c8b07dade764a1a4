"""A Ray Tune seed sweep of RLlib's PPO on RollerRacer-v0 (the native vector env in every
env runner): one trial per seed, each evaluated at its last iteration (the deterministic
policy's steady speed, 200 s from rest).

    python training/rllib_seeds.py --seeds 0,1,2 --iterations 75
    python training/rllib_seeds.py --address auto ...     (a cluster `ray start --head` started)

Needs the ``rllib`` extra. Trials run side by side as far as the cluster's CPUs allow (each
takes one CPU for its learner and one per env runner).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import ray
from ray import tune

from roller_racer.lab.cli import parse_dataclass
from roller_racer.lab.grid import init_ray
from roller_racer.lab.rllib import ppo_config


@dataclass
class Args:
    seeds: str = "0,1,2"
    """comma-separated seeds, one trial each"""
    iterations: int = 75
    """training iterations of each trial"""
    num_env_runners: int = 1
    """env runners of each trial"""
    num_envs_per_env_runner: int = 16
    """envs of each runner's native vector env"""
    eval_seconds: float = 200.0
    """length of the final evaluation episode (s); the speed is over its last 60 s"""
    address: str | None = None
    """a running Ray cluster (auto: the one `ray start --head` started); default: a local one"""
    storage: str = "runs/rllib-seeds"
    """Ray Tune's results folder"""


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    args = parse_dataclass(Args, argv, __doc__, command="rllib-seeds")
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    # default: a Ray of its own; ray.init() would join any cluster running on the machine
    init_ray(args.address or None)  # (none: on loopback)
    try:
        config = ppo_config(
            args.num_env_runners, args.num_envs_per_env_runner, eval_seconds=args.eval_seconds
        )
        config = config.evaluation(evaluation_interval=args.iterations).debugging(
            seed=tune.grid_search(seeds)
        )
        tuner = tune.Tuner(
            config.algo_class,  # the class: the name "PPO" would import every algorithm
            param_space=config,
            run_config=tune.RunConfig(
                name="seeds",
                storage_path=str(Path(args.storage).resolve()),
                stop={"training_iteration": args.iterations},
                verbose=1,
            ),
        )
        rows = []
        for result in tuner.fit():
            m = result.metrics or {}
            rows.append(
                {
                    "seed": result.config["seed"],
                    "env_steps": m["env_runners"]["num_env_steps_sampled_lifetime"],
                    "steady_speed": m["evaluation"]["env_runners"]["steady_speed"],
                }
            )
        rows.sort(key=lambda r: r["seed"])
        for r in rows:
            print(
                f"seed {r['seed']}: {r['env_steps']:.0f} env steps, steady speed "
                f"{r['steady_speed']:.3f} m/s"
            )
        print(json.dumps(rows))
        return rows
    finally:
        ray.shutdown()


if __name__ == "__main__":
    main()
