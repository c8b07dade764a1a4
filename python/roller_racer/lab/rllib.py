"""Ray RLlib (the new API stack) on the native vector env.

    roller-racer rllib                                      (a local Ray of its own)
    ray start --head --num-cpus 2 && roller-racer rllib --address auto
    python training/rllib_seeds.py --seeds 0 1 2            (a Ray Tune seed sweep)

RLlib's env runners are actor processes: they build their envs with
``gymnasium.make_vec(ENV, num_envs, vectorization_mode="vector_entry_point")``, which is one
``RollerRacerVectorEnv`` per runner. The env id carries its module (``roller_racer:``):
Gymnasium imports the package in each runner before it looks the id up; the plain id is
registered only in a process that imported ``roller_racer`` (the driver), not in a runner.

The config (``ppo_config``) follows the earlier ``configs/ppo.yaml`` (the ppo-v1 entry of
RollerRacer-v0's benchmark, docs/benchmark.md, without gSDE): 16 envs per runner, 100 s
episodes, rollouts of 512 steps per env, 10 epochs of minibatches of 256, gamma 0.999, GAE
lambda 0.98, learning rate 3e-4, a [64, 64] network; observations are normalised by RLlib's
MeanStdFilter connector, and rewards (which RLlib leaves as they are) by Gymnasium's vector
NormalizeReward (``SHIPPED``; the ablation of docs/scale-out.md found that to be what RLlib
lacked). 183 iterations: 1.5M env steps. ``evaluate`` drives the deterministic policy in the
evaluation runner (the driver's own, on the default env) for ``eval_seconds`` from rest and
reports the steady speed, measured as ``roller-racer train`` measures it (the net
displacement of P over the last ``tail`` seconds), through an RLlib callback
(``SteadySpeed``).

Needs the ``rllib`` extra (``ray[rllib]``, which pins gymnasium 1.2.2).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.callbacks.callbacks import RLlibCallback
from ray.rllib.connectors.env_to_module import MeanStdFilter

from roller_racer import files
from roller_racer.analysis import tail_speed
from roller_racer.lab.cli import UserError, output_dir, parse_dataclass
from roller_racer.lab.grid import init_ray

#: The env id for RLlib: with its module, so that every env runner imports the package.
ENV = "roller_racer:RollerRacer-v0"
#: The same env with its rewards normalised (``rllib_env``), for the change
#: ``normalize_reward``; the module prefix registers it in every env runner.
ENV_NORMALIZED = "roller_racer.lab.rllib_env:RollerRacerNormalizedReward-v0"
#: What RLlib's PPO does otherwise than SB3's (issue #30), each a change ``ppo_config`` can
#: make to the shipped config, for the ablation of ``training/rllib_ablation.py``.
CHANGES: dict[str, str] = {
    "normalize_reward": "rewards over the running spread of the discounted return (SB3's "
    "VecNormalize; Gymnasium's vector NormalizeReward, gamma 0.999)",
    "no_kl": "no KL loss (RLlib: use_kl_loss with kl_coeff 0.2; SB3 has none)",
    "free_log_std": "the log-std a free parameter per action (SB3's), not a network output",
    "grad_clip": "gradients clipped to a global norm of 0.5 (SB3's max_grad_norm)",
    "vf_coeff": "a value-loss weight of 0.5 (SB3's vf_coef; RLlib: 1)",
    "clip_0.2": "a clip range of 0.2 (SB3's; RLlib: 0.3)",
}


#: the changes the shipped config makes (``roller-racer rllib`` with no ``--changes``): the
#: ablation of ``training/rllib_ablation.py`` found the reward's scale to be what mattered
SHIPPED: tuple[str, ...] = ("normalize_reward",)

#: an evaluation interval, in iterations, that no run reaches
NEVER = 2**31 - 1


class SteadySpeed(RLlibCallback):
    """Logs ``steady_speed``: an episode's net displacement of P over its last ``tail``
    seconds, over that time, and ``reward_rate``: its mean reward per step over that tail;
    episodes shorter than the tail log nothing."""

    tail = 60.0

    def on_episode_end(  # type: ignore[override]
        self, *, episode: Any, metrics_logger: Any = None, env: Any = None, **kwargs: Any
    ) -> None:
        infos = episode.get_infos()
        dt = float(env.unwrapped.dt)
        k = int(round(self.tail / dt))
        if len(infos) <= k:
            return
        run = {
            "t": np.arange(len(infos)) * dt,
            "x": np.array([i["x"] for i in infos]),
            "y": np.array([i["y"] for i in infos]),
        }
        if metrics_logger is not None:  # the measurements of roller-racer train
            # window=1: this episode's figure. RLlib's default is an exponential average
            # over every value ever logged (coefficient 0.01): the second evaluation of a run
            # reported 0.99 of the first and 0.01 of its own.
            rewards = np.asarray(episode.get_rewards(), dtype=float)
            for key, value in (
                ("steady_speed", tail_speed(run, self.tail)),
                ("reward_rate", float(np.mean(rewards[-k:]))),
            ):
                metrics_logger.log_value(key, value, reduce="mean", window=1)


def ppo_config(
    num_env_runners: int = 1,
    num_envs_per_env_runner: int = 16,
    max_episode_steps: int = 5000,
    seed: int = 0,
    env_config: dict[str, Any] | None = None,
    eval_seconds: float = 200.0,
    changes: tuple[str, ...] | None = None,
) -> PPOConfig:
    """RLlib's PPO on RollerRacer-v0 with the native vector env in every env runner, with
    ``changes`` (names of ``CHANGES``; default ``SHIPPED``) made to RLlib's defaults."""
    changes = SHIPPED if changes is None else changes
    unknown = [c for c in changes if c not in CHANGES]
    if unknown:
        raise ValueError(
            f"unknown change(s) {', '.join(unknown)}; the changes: {', '.join(CHANGES)}"
        )
    env_config = {"max_episode_steps": max_episode_steps, **(env_config or {})}
    rollout = 512 * num_envs_per_env_runner * max(1, num_env_runners)
    eval_steps = int(round(eval_seconds / float(env_config.get("dt", 0.02))))
    training: dict[str, Any] = {}
    if "no_kl" in changes:
        training["use_kl_loss"] = False
    if "grad_clip" in changes:
        training |= {"grad_clip": 0.5, "grad_clip_by": "global_norm"}
    if "vf_coeff" in changes:
        training["vf_loss_coeff"] = 0.5
    if "clip_0.2" in changes:
        training["clip_param"] = 0.2
    model: dict[str, Any] = {"fcnet_hiddens": [64, 64]}
    if "free_log_std" in changes:
        model["free_log_std"] = True
    env = ENV_NORMALIZED if "normalize_reward" in changes else ENV
    return (
        PPOConfig()
        .environment(env, env_config=env_config)
        .env_runners(
            num_env_runners=num_env_runners,
            num_envs_per_env_runner=num_envs_per_env_runner,
            gym_env_vectorize_mode="vector_entry_point",
            # the evaluation runner is the driver's own (no CPU of its own): it needs an env
            create_env_on_local_worker=True,
            env_to_module_connector=lambda env, spaces, device: MeanStdFilter(),
        )
        .training(
            train_batch_size_per_learner=rollout,
            minibatch_size=256,
            num_epochs=10,
            gamma=0.999,
            lambda_=0.98,
            lr=3e-4,
            vf_clip_param=1e6,  # the returns are not clipped (SB3 does not clip them)
            **training,
        )
        .rl_module(model_config=model)
        .evaluation(
            # RLlib builds the evaluation runner (the driver's own, with evaluation_config)
            # only where an interval is set: without one, evaluate() drove the training
            # runner's env (100 s episodes) and the speed was over [40, 100] s, not the last
            # 60 s of eval_seconds. NEVER does not come: the evaluations are evaluate()'s.
            evaluation_interval=NEVER,
            evaluation_num_env_runners=0,
            evaluation_duration=1,
            evaluation_duration_unit="episodes",
            evaluation_config={
                "env": ENV,  # the default env's rewards, whatever the training env's
                "explore": False,
                "num_envs_per_env_runner": 1,
                "env_config": {**env_config, "max_episode_steps": eval_steps},
            },
        )
        .callbacks(SteadySpeed)
        .debugging(seed=seed)
    )


def evaluate(algo: Any) -> float:
    """The deterministic policy's steady speed: one evaluation episode from rest, of the
    config's evaluation length (checked: RLlib drops an evaluation config it has no
    evaluation runner for, without a word)."""
    return evaluation(algo)["steady_speed"]


def evaluation(algo: Any) -> dict[str, float]:
    """``evaluate``'s episode: its steady speed and its reward rate (``SteadySpeed``)."""
    result = algo.evaluate()
    runners = result.get("env_runners", result)
    want = algo.evaluation_config.env_config["max_episode_steps"]
    got = runners.get("episode_len_mean")
    if got != want:
        raise RuntimeError(f"the evaluation episode ran {got} steps, not the configured {want}")
    return {k: float(runners.get(k, float("nan"))) for k in ("steady_speed", "reward_rate")}


@dataclass
class Args:
    iterations: int = 183
    """training iterations (one rollout of 512 steps per env each; 183: 1.5M env steps)"""
    num_env_runners: int = 1
    """env runner processes"""
    num_envs_per_env_runner: int = 16
    """envs of each runner's native vector env"""
    seed: int = 0
    """RLlib's seed"""
    address: str | None = None
    """a running Ray cluster (auto: the one `ray start --head` started); default: a local one"""
    eval_seconds: float = 200.0
    """length of the final evaluation episode (s); the speed is over its last 60 s"""
    num_cpus: int | None = None
    """CPUs of the local Ray (default: all)"""
    out: str = "runs/rllib"
    """where metrics.json and the checkpoint go (out/<seed>)"""
    changes: str = ",".join(SHIPPED)
    """comma-separated changes to RLlib's PPO, each a way it differs from SB3's:
    normalize_reward, no_kl, free_log_std, grad_clip, vf_coeff, clip_0.2; none:
    RLlib's PPO as it is (the ablation's baseline)"""


def main(argv: list[str] | None = None) -> dict[str, Any]:
    import ray

    args = parse_dataclass(Args, argv, __doc__, command="rllib")
    if args.iterations < 1:
        raise UserError(f"--iterations must be >= 1, got {args.iterations}")
    given = [c.strip() for c in args.changes.split(",") if c.strip()]
    changes = () if given == ["none"] else tuple(given)
    unknown = [c for c in changes if c not in CHANGES]
    if unknown:
        raise UserError(
            f"--changes: unknown {', '.join(unknown)} (the changes: {', '.join(CHANGES)})"
        )
    output_dir(Path(args.out) / str(args.seed), "--out")
    # without --address a Ray of its own on loopback, even where a cluster runs on this
    # machine (ray.init() would join it)
    init_ray(args.address or None, **({} if args.address else {"num_cpus": args.num_cpus}))
    try:
        config = ppo_config(
            args.num_env_runners,
            args.num_envs_per_env_runner,
            seed=args.seed,
            eval_seconds=args.eval_seconds,
            changes=changes,
        )
        algo = config.build_algo()
        history = []
        t0 = time.perf_counter()
        for i in range(args.iterations):
            t = time.perf_counter()
            r = algo.train()
            er = r["env_runners"]
            wall = time.perf_counter() - t
            row = {
                "iteration": i + 1,
                "env_steps": int(er["num_env_steps_sampled_lifetime"]),
                "iteration_seconds": wall,
                "sample_seconds": float(er["sample"]),
                "episode_return_mean": float(er.get("episode_return_mean", float("nan"))),
            }
            history.append(row)
            print(
                f"[rllib] {row['iteration']:>4d}  {row['env_steps']:>9d} env steps  "
                f"{row['env_steps'] / (time.perf_counter() - t0):>7.0f} env-steps/s overall  "
                f"sampling {er['num_env_steps_sampled'] / row['sample_seconds']:>7.0f}/s",
                flush=True,
            )
        train_seconds = time.perf_counter() - t0
        speed = evaluate(algo)
        out = Path(args.out) / str(args.seed)
        out.mkdir(parents=True, exist_ok=True)
        algo.save(str((out / "checkpoint").resolve()))
        metrics = {
            "num_env_runners": args.num_env_runners,
            "num_envs_per_env_runner": args.num_envs_per_env_runner,
            "seed": args.seed,
            "changes": list(changes),
            "train_seconds": train_seconds,
            "env_steps": history[-1]["env_steps"],
            "env_steps_per_second": history[-1]["env_steps"] / train_seconds,
            "steady_speed": speed,
            "history": history,
        }
        files.write_json(out / "metrics.json", metrics, indent=2)
        print(
            f"{metrics['env_steps']} env steps in {train_seconds:.0f} s "
            f"({metrics['env_steps_per_second']:.0f}/s); steady speed {speed:.3f} m/s -> {out}",
            flush=True,
        )
        algo.stop()
        return metrics
    finally:
        ray.shutdown()
