"""A first probe of SAC with HER on the goal-reaching task (issue #29, item 3): the sparse
reward, HER's "future" relabelling, on the task's SB3 VecEnv, then the deterministic policy
on the reference controller's 200 held-out goals (reset seeds 100000-100199, 60 s each).

Not the item's agents: one config, no tuning, one seed and budget per run. One JSON file per
seed and budget in ``training/experiments/goal-her-probe/``
(``seed_<seed>_<budget in thousands>k.json``).

    python training/goal_her_probe.py --seed 0 --total-timesteps 300000
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "training" / "experiments" / "goal-her-probe"


@dataclass
class Args:
    seed: int = 0
    total_timesteps: int = 300_000
    num_envs: int = 4
    learning_starts: int = 15_000  # beyond the first episodes: 4 envs x 3000 steps
    batch_size: int = 256
    gamma: float = 0.99
    n_sampled_goal: int = 4
    gradient_steps: int = 1
    goals: int = 200
    report_every: int = 50_000
    #: "multi": SB3's MultiInputPolicy; "frame": the goal seen from the vehicle
    #: (roller_racer.goal_policies.GoalSACPolicy)
    policy: str = "multi"
    #: the env's phase_clock (s; 0: none)
    phase_clock: float = 0.0
    #: the result file's name ("": from the seed, the budget and the options)
    name: str = ""


def main(argv: list[str] | None = None) -> dict[str, Any]:
    import torch
    from goal_ppo_probe import finish, held_out, learn_in_chunks, parse
    from stable_baselines3 import SAC, HerReplayBuffer
    from stable_baselines3.common.vec_env import VecMonitor

    from roller_racer.goal_policies import GoalSACPolicy
    from roller_racer.lab.grid import machine
    from roller_racer.sb3 import RollerRacerGoalVecEnv

    args = parse(Args, argv, __doc__.splitlines()[0])
    torch.set_num_threads(1)
    env_kwargs = {"phase_clock": args.phase_clock} if args.phase_clock else {}
    venv = VecMonitor(
        RollerRacerGoalVecEnv(args.num_envs, seed=args.seed, goal_reward="sparse", **env_kwargs),
        info_keywords=("is_success", "time_score"),
    )
    model = SAC(
        GoalSACPolicy if args.policy == "frame" else "MultiInputPolicy",
        venv,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={
            "n_sampled_goal": args.n_sampled_goal,
            "goal_selection_strategy": "future",
        },
        learning_starts=args.learning_starts,
        batch_size=args.batch_size,
        gamma=args.gamma,
        gradient_steps=args.gradient_steps,
        seed=args.seed,
    )
    t0 = time.perf_counter()
    history = learn_in_chunks(model, args.total_timesteps, args.report_every, "goal-her")

    class Identity:  # held_out normalises observations; SAC here has no VecNormalize
        @staticmethod
        def normalize_obs(obs: Any) -> Any:
            return obs

    result: dict[str, Any] = {
        "env": "RollerRacerGoal-v0",
        "backend": "sb3",
        "algo": "sac+her",
        "args": asdict(args),
        "history": history,
        "train_seconds": time.perf_counter() - t0,
        "held_out": held_out(model, Identity(), args.goals, **env_kwargs),
        "machine": machine(),
    }
    tag = "" if args.policy == "multi" else f"_{args.policy}"
    tag += f"_clock{args.phase_clock:g}" if args.phase_clock else ""
    name = args.name or f"seed_{args.seed}_{args.total_timesteps // 1000}k{tag}.json"
    return finish(result, RESULTS / name, "goal-her")


if __name__ == "__main__":
    main()
