"""What the stuck TD3 runs' actors do (issue #31, docs/benchmark-backends.md).

Loads the 50k-step checkpoints of the benchmark's ``td3-sbx-torchinit`` runs (as
``roller-racer benchmark --algos td3-sbx-torchinit --seeds 0-9 --runs-dir
runs/benchmark/backends`` leaves them) and prints, for each stuck seed, the deterministic
actions on two sets of states: the vehicle's own from rest, and a moving vehicle's (seed
0's gait, steps 500-999), with the share of normalised inputs that VecNormalize clips.

    python training/experiments/td3_stuck_probe.py
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import roller_racer  # noqa: F401  (registers the env)


@dataclass
class Args:
    runs: Path = Path("runs/benchmark/backends/td3-sbx-torchinit")
    good_seed: int = 0
    stuck_seeds: list[int] = field(default_factory=lambda: [4, 8, 9])
    steps: int = 50_000


def load(args: Args, seed: int) -> tuple[Any, dict[str, Any]]:
    """A run's checkpoint as the measurements load an agent (``roller_racer.sb3.load_policy``:
    its VecNormalize statistics frozen), and the env keywords it is measured in."""
    from roller_racer.lab import agents
    from roller_racer.sb3 import load_policy

    run = args.runs / f"seed_{seed}"
    cfg = agents.read_agent_config(run / "config.yaml")
    env_kwargs = agents.measured_env_kwargs(cfg)
    d = run / "checkpoints"
    policy = load_policy(
        str(d / f"td3_{args.steps}_steps.zip"),
        str(d / f"td3_vecnormalize_{args.steps}_steps.pkl"),
        cfg["algo"],
        env_kwargs,
        backend=agents.backend_of(cfg),
    )
    return policy, env_kwargs


def states(policy: Any, env_kwargs: dict[str, Any], steps: int = 1000) -> np.ndarray:
    """The observations of ``steps`` steps from rest under the policy's deterministic actions."""
    env = gym.make("RollerRacer-v0", **env_kwargs)
    obs, _ = env.reset(seed=1)
    out = []
    for _ in range(steps):
        out.append(obs)
        action, _ = policy.predict(obs, deterministic=True)
        obs, *_ = env.step(action)
    return np.array(out)


def main(args: Args) -> None:
    moving = states(*load(args, args.good_seed))[500:]
    print(f"seed {args.good_seed}'s gait: v1 {moving[:, 2].min():.2f}-{moving[:, 2].max():.2f} m/s")
    for seed in args.stuck_seeds:
        policy, env_kwargs = load(args, seed)
        own = states(policy, env_kwargs, 500)
        vn = policy.vecnormalize
        for name, s in (("its own states", own), ("a moving vehicle's", moving)):
            a, _ = policy.predict(s, deterministic=True)
            clipped = np.mean(np.abs(vn.normalize_obs(s)) >= vn.clip_obs)
            print(
                f"seed {seed} at {args.steps} steps, {name}: actions {a.min():+.3f} to "
                f"{a.max():+.3f}, inputs clipped {clipped:.0%}, "
                f"spread of v1 {np.sqrt(vn.obs_rms.var[2]):.3f} m/s, last phi {own[-1, 0]:+.3f}"
            )


if __name__ == "__main__":
    main(Args())
