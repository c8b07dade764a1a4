"""A first probe of RL on the goal-reaching task (issue #29, item 3): SB3's PPO with gSDE,
the dense reward, on the task's SB3 VecEnv, then the deterministic policy on the reference
controller's 200 held-out goals (reset seeds 100000-100199, 60 s each).

Not the item's agents (those are ``roller-racer benchmark --task RollerRacerGoal-v0``'s):
a few configs, a few seeds, to find what PPO needs. ``--policy frame`` gives it the goal in
platform 1's frame (``roller_racer.goal_policies``, on the raw Dict), ``--phase-clock T``
the env's phase clock. One JSON file per run in ``training/experiments/goal-ppo-probe/``
(``seed_<seed>_<budget in thousands>k[_<policy>][_clock<T>].json``; docs/tasks.md has the
table).

    python training/goal_ppo_probe.py --report              (the table of docs/tasks.md)
    python training/goal_ppo_probe.py --seed 0 --total-timesteps 2000000
    python training/goal_ppo_probe.py --seed 0 --total-timesteps 1000000 --policy frame \
        --gamma 0.999 --gae-lambda 0.98 --log-std-init 0 --phase-clock 0.4867
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "training" / "experiments" / "goal-ppo-probe"
FIRST_HELD_OUT = 100_000


@dataclass
class Args:
    seed: int = 0
    total_timesteps: int = 2_000_000
    num_envs: int = 32
    n_steps: int = 256
    batch_size: int = 512
    gamma: float = 0.995
    gae_lambda: float = 0.95
    learning_rate: float = 3e-4
    log_std_init: float = -2.0
    goals: int = 200
    report_every: int = 200_000
    #: "multi": SB3's MultiInputPolicy on the normalised Dict; "frame": the goal seen from
    #: the vehicle (roller_racer.goal_policies), on the raw Dict
    policy: str = "multi"
    use_sde: bool = True
    net: int = 64
    #: where to save the model and its VecNormalize ("": not saved)
    save: str = ""
    #: the env's phase_clock (s; 0: none): sin and cos of 2 pi t / T in the observation
    phase_clock: float = 0.0
    #: the result file's name ("": from the seed, the budget and the options)
    name: str = ""


def held_out(model: Any, norm: Any, goals: int, **env_kwargs: Any) -> dict[str, Any]:
    """The deterministic policy on ``goals`` held-out goals: success, time score, seconds."""
    from roller_racer import RollerRacerGoalVectorEnv
    from roller_racer.tasks import GOAL_TASKS

    steps = GOAL_TASKS["RollerRacerGoal-v0"].max_episode_steps
    envs = RollerRacerGoalVectorEnv(num_envs=goals, max_episode_steps=steps, **env_kwargs)
    seeds: list[int | None] = [FIRST_HELD_OUT + i for i in range(goals)]
    obs, _ = envs.reset(seed=seeds)
    goal = obs["desired_goal"].copy()
    won, done, score = np.zeros(goals, bool), np.zeros(goals, bool), np.zeros(goals)
    for _ in range(steps):
        o = norm.normalize_obs({k: v.astype(np.float32) for k, v in obs.items()})
        a, _ = model.predict(o, deterministic=True)
        obs, _, term, trunc, info = envs.step(np.asarray(a, dtype=np.float32))
        new = (term | trunc) & ~done
        if new.any():  # (time_score is in the info only at a step where an episode ends)
            won[new] = info["is_success"][new]
            score[new] = info["time_score"][new]
            done |= new
        if done.all():
            break
    bearing = np.degrees(np.arctan2(goal[:, 1], goal[:, 0]))
    return {
        "success": float(won.mean()),
        "median_time_score": float(np.median(score)),
        "success_behind": float(won[np.abs(bearing) >= 135].mean()),
        "time_score": score.tolist(),
    }


def parse(defaults: Any, argv: list[str] | None, description: str) -> Any:
    """A probe's ``Args`` dataclass from the command line (one flag per field)."""
    import argparse

    ap = argparse.ArgumentParser(description=description)
    for name, default in asdict(defaults()).items():
        kind = (
            (lambda v: v.lower() in ("1", "true", "yes"))
            if isinstance(default, bool)
            else type(default)
        )
        ap.add_argument(f"--{name.replace('_', '-')}", type=kind, default=default)
    return defaults(**vars(ap.parse_args(argv)))


def learn_in_chunks(model: Any, total: int, every: int, tag: str) -> list[dict[str, Any]]:
    """Trains ``model`` for ``total`` steps, ``every`` at a time, each chunk reporting the
    share of the recent training episodes that reached their goal and their median time
    score (SB3's episode buffer, from VecMonitor's info keywords)."""
    t0, done = time.perf_counter(), 0
    history: list[dict[str, Any]] = []
    while done < total:
        model.learn(every, reset_num_timesteps=False)
        done += every
        eps = list(model.ep_info_buffer or [])
        row = {
            "timesteps": done,
            "seconds": time.perf_counter() - t0,
            "success": float(np.mean([e["is_success"] for e in eps])) if eps else None,
            "time_score": float(np.median([e.get("time_score", 0.0) for e in eps]))
            if eps
            else None,
        }
        history.append(row)
        print(f"[{tag}] {row}", flush=True)
    return history


def finish(result: dict[str, Any], path: Path, tag: str) -> dict[str, Any]:
    """Writes a probe's result file and prints its held-out figures."""
    from roller_racer.files import write_json

    write_json(path, result)
    h: dict[str, Any] = result["held_out"]
    print(
        f"[{tag}] held out: success {h['success']:.3f} (behind {h['success_behind']:.3f}), "
        f"median time score {h['median_time_score']:.3f}",
        flush=True,
    )
    return result


def main(argv: list[str] | None = None) -> dict[str, Any]:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from roller_racer.lab.grid import machine
    from roller_racer.sb3 import RollerRacerGoalVecEnv

    args = parse(Args, argv, __doc__.splitlines()[0])
    torch.set_num_threads(1)
    env_kwargs = {"phase_clock": args.phase_clock} if args.phase_clock else {}
    venv = VecMonitor(
        RollerRacerGoalVecEnv(args.num_envs, seed=args.seed, **env_kwargs),
        info_keywords=("is_success", "time_score"),
    )
    frame = args.policy == "frame"
    norm = VecNormalize(venv, norm_obs=not frame, norm_reward=True, gamma=args.gamma)
    from roller_racer.goal_policies import GoalActorCriticPolicy

    model = PPO(
        GoalActorCriticPolicy if frame else "MultiInputPolicy",
        norm,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        gamma=args.gamma,
        gae_lambda=args.gae_lambda,
        learning_rate=args.learning_rate,
        use_sde=args.use_sde,
        sde_sample_freq=4 if args.use_sde else -1,
        policy_kwargs={"log_std_init": args.log_std_init, "net_arch": [args.net, args.net]},
        seed=args.seed,
    )
    t0 = time.perf_counter()
    history = learn_in_chunks(model, args.total_timesteps, args.report_every, "goal-ppo")
    norm.training = False
    if args.save:
        Path(args.save).mkdir(parents=True, exist_ok=True)
        model.save(Path(args.save) / "model.zip")
        norm.save(str(Path(args.save) / "vecnormalize.pkl"))
    result: dict[str, Any] = {
        "env": "RollerRacerGoal-v0",
        "backend": "sb3",
        "algo": "ppo",
        "args": asdict(args),
        "history": history,
        "train_seconds": time.perf_counter() - t0,
        "held_out": held_out(model, norm, args.goals, **env_kwargs),
        "machine": machine(),
    }
    tag = "" if args.policy == "multi" else f"_{args.policy}"
    tag += f"_clock{args.phase_clock:g}" if args.phase_clock else ""
    name = args.name or f"seed_{args.seed}_{args.total_timesteps // 1000}k{tag}.json"
    return finish(result, RESULTS / name, "goal-ppo")


def report() -> None:
    """The probes' table (every result file of RESULTS) into docs/tasks.md's section
    ``goal-probes``."""
    import json

    from roller_racer.sections import fill_page

    rows = []
    for path in sorted(RESULTS.glob("seed_*.json")):
        r = json.loads(path.read_text())
        a, h = r["args"], r["held_out"]
        policy = a.get("policy", "multi")
        what = "goal from the vehicle" if policy == "frame" else "MultiInputPolicy, normalised Dict"
        if a.get("phase_clock"):
            what += ", phase clock"
        what += f", gamma {a['gamma']:g}, log-std {a['log_std_init']:g}"
        key = (policy == "frame", bool(a.get("phase_clock")), a["total_timesteps"], a["seed"])
        rows.append(
            (
                key,
                f"| {what} | {a['total_timesteps']:,} | {a['seed']} | "
                f"{h['success']:.3f} | {h['median_time_score']:.3f} |",
            )
        )
    body = "\n".join(row for _, row in sorted(rows))
    fill_page(ROOT / "docs" / "tasks.md", {"goal-probes": body})
    print(f"wrote the goal-probes table of docs/tasks.md ({len(rows)} probes)")


if __name__ == "__main__":
    import sys

    if sys.argv[1:] == ["--report"]:
        report()
    else:
        main()
