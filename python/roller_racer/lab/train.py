"""Train a stable-baselines3 policy on RollerRacer-v0 (the native SB3 VecEnv).

    roller-racer train --algo ppo
    roller-racer train --algo sac --phase-clock 1.0 --total-timesteps 300000
    roller-racer train --algo ppo --config my.yaml --set hyperparams.gamma=0.995

Hyper-parameters come from the package's configs/<algo>.yaml (package data, shipped in the
wheel) or from --config; flags override a few of them. Needs the ``train`` extra.
Everything of a run goes to runs/<run_name>/: the config, TensorBoard logs, checkpoints,
the final and the best model (by steady speed, or by ``eval.select``: a statistic of the
scores on randomised vehicles, ``eval.robustness``, or on a scored task's own episodes,
``eval.task``) with their VecNormalize statistics, and metrics.json (the evaluation
history, the wall time and the env's share of it).
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.vec_env import VecEnv, VecFrameStack, VecMonitor, VecNormalize

from roller_racer import files
from roller_racer.analysis import rollout, tail_speed
from roller_racer.lab.agents import ON_POLICY as ON_POLICY  # (in agents, imported from here too)
from roller_racer.lab.agents import (
    backend_of,
    check_tables,
    env_id_of,
    episode_steps_of,
    policy_of,
    read_yaml,
)
from roller_racer.lab.cli import UserError, output_dir, parse_dataclass
from roller_racer.lab.robustness import STATS as ROBUSTNESS_STATS
from roller_racer.lab.robustness import evaluate as robustness_evaluate
from roller_racer.lab.task_score import GOAL_SELECT_SEED, SELECT_SEED, task_scores
from roller_racer.lab.task_score import summary as task_summary
from roller_racer.params import check_real
from roller_racer.sb3 import (
    ALGOS,
    BACKENDS,
    BoundRewardScale,
    NormalizedPolicy,
    RollerRacerGoalVecEnv,
    RollerRacerVecEnv,
    TimedVecEnv,
    algorithm_class,
)
from roller_racer.tasks import GOAL_TASKS, TASKS

CONFIGS = Path(__file__).resolve().parent.parent / "configs"  # the package's, beside the library

#: the algorithms whose policies are SB3 actor-critic policies

# hyper-parameters that take a schedule: a number, or rl-zoo3's "lin_<initial>"
SCHEDULED = ("learning_rate", "clip_range", "clip_range_vf")


@dataclass
class Args:
    algo: str | None = None
    """ppo, a2c, sac, td3, tqc, crossq or ppo_lstm (the last three: sb3-contrib, the benchmark
    extra); default: the config's algo, else ppo"""
    config: str | None = None
    """YAML config (default: the package's configs/<algo>.yaml)"""
    seed: int = 0
    """seed of the envs, the policy and torch"""
    total_timesteps: int | None = None
    """override the config's total_timesteps"""
    num_envs: int | None = None
    """override the config's num_envs"""
    phase_clock: float | None = None
    """add a phase clock of this period (s) to the observation"""
    set: str | None = None
    """override config entries, comma-separated: hyperparams.gamma=0.995,env.action_mode=position"""
    exp_name: str = "train"
    """a name for the experiment, part of the run name"""
    run_name: str | None = None
    """the run's folder under runs_dir (default: RollerRacer-v0__<exp>__<algo>__<seed>__<time>)"""
    runs_dir: str = "runs"
    """where runs are written"""
    progress_bar: bool = True
    """show SB3's progress bar"""
    torch_threads: int = 1
    """torch threads (small MLPs run fastest on one; JAX, the sbx backend, keeps XLA's own:
    one thread ran no faster, docs/performance.md)"""
    backend: str | None = None
    """sb3 (PyTorch) or sbx (JAX: SBX, the sbx extra; ppo, sac, td3, tqc and crossq);
    default: the config's backend, else sb3"""
    resume: str | None = None
    """continue the run in this folder from its last resume point (every checkpoint_every
    env steps; roller_racer.lab.resume), with its own config: the options that choose a
    config go unset"""


class LinearSchedule:
    """rl-zoo3's ``lin_<initial>``: ``initial`` at the start of training, falling linearly to
    0 at its end (SB3 calls a schedule with the remaining progress, 1 -> 0); the zoo's own
    ``SimpleLinearSchedule`` computes the same product, so a config trains alike in both."""

    def __init__(self, initial: float) -> None:
        self.initial = initial

    def __call__(self, progress_remaining: float) -> float:
        return progress_remaining * self.initial

    def __repr__(self) -> str:
        return f"lin_{self.initial!r}"


def schedule(key: str, v: Any) -> Any:
    """A scheduled hyper-parameter's value for SB3: numbers as they are, ``lin_<initial>`` as
    a ``LinearSchedule``; anything else is a ValueError naming the key."""
    if not isinstance(v, str):
        return v
    kind, _, value = v.partition("_")
    try:
        initial = float(value) if kind == "lin" else float("nan")
    except ValueError:
        initial = float("nan")
    if not 0 < initial < float("inf"):
        raise ValueError(
            f"{key} must be a number or lin_<initial value> (a linear schedule from the "
            f"initial value to 0, as in rl-zoo3), got {v!r}"
        )
    return LinearSchedule(initial)


def _kind(v: Any) -> str:
    """The kind of a config value a ``--set`` must keep: number, bool, text, list or table."""
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, int | float):
        return "a number"
    if isinstance(v, str):
        return "a string"
    return "a list" if isinstance(v, list) else "a table"


def load_config(args: Args) -> dict[str, Any]:
    """The run's config: the file, then the flags; every mistake is a UserError found here,
    before any work starts."""
    if args.algo is not None and args.algo not in ALGOS:
        raise UserError(f"--algo must be one of {', '.join(ALGOS)}, got {args.algo!r}")
    if args.backend is not None and args.backend not in BACKENDS:
        raise UserError(f"--backend must be one of {', '.join(BACKENDS)}, got {args.backend!r}")
    path = Path(args.config) if args.config else CONFIGS / f"{args.algo or 'ppo'}.yaml"
    if not path.is_file():
        if args.config:
            raise UserError(f"--config {args.config}: no such file")
        raise UserError(f"no default config for {args.algo} (pass --config FILE)")
    cfg = check_tables(read_yaml(path), path)
    algo = args.algo or cfg.get("algo", "ppo")
    if algo not in ALGOS:
        raise UserError(f"{path}: algo must be one of {', '.join(ALGOS)}, got {algo!r}")
    if cfg.get("algo", algo) != algo:
        raise UserError(f"{path} is a config for {cfg['algo']}, not {algo}")
    cfg["algo"] = algo
    if args.total_timesteps is not None:
        cfg["total_timesteps"] = args.total_timesteps
    if args.num_envs is not None:
        cfg["num_envs"] = args.num_envs
    if args.phase_clock is not None:
        cfg.setdefault("env", {})["phase_clock"] = args.phase_clock
    if args.backend is not None:
        cfg["backend"] = args.backend
    for item in (args.set or "").split(","):
        if not item.strip():
            continue
        key, eq, value = item.partition("=")
        names = key.strip().split(".")
        if not eq or not all(n.strip() for n in names):
            raise UserError(f"--set {item!r}: expected key=value (key: names joined by dots)")
        *parents, leaf = names
        node = cfg
        for k in parents:
            node = node.setdefault(k, {})
            if not isinstance(node, dict):
                raise UserError(f"--set {item!r}: {k} is not a table")
        try:
            new = yaml.safe_load(value)
        except yaml.YAMLError:
            raise UserError(f"--set {item!r}: {value!r} is not a YAML value") from None
        old = node.get(leaf)
        # a scheduled hyper-parameter takes a number or a "lin_<initial>" string alike
        scheduled = parents == ["hyperparams"] and leaf in SCHEDULED
        if scheduled and {_kind(old), _kind(new)} <= {"a number", "a string"}:
            old = None
        if old is not None and new is not None and _kind(old) != _kind(new):
            raise UserError(f"--set {key}: expected {_kind(old)} like {old!r}, got {value!r}")
        node[leaf] = new
    check_tables(cfg, f"{path} with the flags")
    for key in ("total_timesteps", "num_envs"):
        if cfg.get(key) is None:
            flag = "--" + key.replace("_", "-")
            raise UserError(f"{path}: a training config needs {key} (or pass {flag})")
    cfg["backend"] = backend_of(cfg)
    cfg["seed"] = args.seed
    cfg["config_file"] = args.config or f"roller_racer/configs/{cfg['algo']}.yaml"
    return cfg


class SteadySpeedEval(BaseCallback):
    """Every ``every`` steps: the deterministic policy's steady speed in a fresh env; keeps
    the best model (the limit cycle can be lost between checkpoints) by steady speed, or with
    ``select="reward_rate"`` by the mean reward per step over the same tail (for runs with a
    control cost, where the fastest gait is not the best one).

    With ``robustness`` (a dict of ``spread``, ``vehicles`` and optionally ``seed``, the first
    vehicle's reset seed, default ``ROBUSTNESS_SEED``) every evaluation also drives the policy
    on that many vehicles drawn within the spread (``robustness.evaluate``, scored against
    each vehicle's own bound), and ``select="robustness.<stat>"`` (median, p10,
    worst, cvar10 or mean) keeps the best model by that statistic of the scores: for
    training on randomised vehicles, where the nominal vehicle's speed says little.

    With ``task`` (a dict of ``id``, a scored task, ``episodes`` and optionally ``seed``,
    default ``task_score.SELECT_SEED``) every evaluation also scores the policy on that many
    of the task's own episodes, as the task scores them (``task_score.task_scores``), and
    ``select="task.<stat>"`` keeps the best model by that statistic: for a task whose score
    is not the robustness measure, as the prototype's (along the start heading). A goal
    task (``GOAL_TASKS``) is scored on its goals (``task_score.goal_scores``: the time
    scores, 0 for a goal not reached, and the share reached); its policy drives no nominal
    env, so there is no steady speed, and ``select`` must be ``task.<stat>``.

    Also a callback of rl-zoo3's hyper-parameter files (``callback:``), with only ``every``,
    ``seconds`` and ``tail``: the env keywords are then the training env's and, without a
    ``run_dir``, the evaluations are logged (``eval/steady_speed``) but no model is saved.
    """

    def __init__(
        self,
        run_dir: Path | None = None,
        env_kwargs: dict[str, Any] | None = None,
        every: int = 50_000,
        seconds: float = 200.0,
        tail: float = 60.0,
        seed: int = 0,
        select: str = "steady_speed",
        on_evaluation: Callable[[SteadySpeedEval], bool] | None = None,
        robustness: dict[str, Any] | None = None,
        task: dict[str, Any] | None = None,
    ) -> None:
        super().__init__()
        self.on_evaluation = on_evaluation
        self.stopped = False
        self.robustness = _check_robustness(robustness)
        self.task = _check_task_eval(task)
        if self.task is not None and self.task["id"] in GOAL_TASKS and select == "steady_speed":
            raise ValueError(
                f"{self.task['id']}: a goal task's evaluation selects by task.<statistic> "
                "(select), not by a steady speed"
            )
        _check_select(select, self.robustness, self.task)
        self.select = select
        self.run_dir, self.env_kwargs = run_dir, env_kwargs
        # the zoo builds this callback from its hyper-parameter file: checked here as
        # roller-racer train checks a config's eval table
        if isinstance(every, bool) or not isinstance(every, int | np.integer) or every < 1:
            raise ValueError(f"every must be a whole number of steps >= 1, got {every!r}")
        seconds = check_real(seconds, "seconds", 0.0, low_open=True)
        tail = check_real(tail, "tail", 0.0, seconds, True, " (the evaluation's seconds)")
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"seed must be a whole number >= 0, got {seed!r}")
        self.every, self.seconds, self.tail, self.seed = int(every), seconds, tail, int(seed)
        self.history: list[dict[str, Any]] = []
        self.best = -np.inf
        self.best_speed = float("nan")
        self._next = self.every
        self._t0 = time.perf_counter()
        self.eval_seconds = 0.0

    def _init_callback(self) -> None:
        if self.env_kwargs is None:  # the training env's keywords, as gym.make was given them
            # as in ``train``: the nominal vehicle, without the training env's randomisation
            spec = self.training_env.get_attr("spec", [0])[0]
            self.env_kwargs = {
                k: v
                for k, v in spec.kwargs.items()
                if k not in ("render_mode", "domain_randomization") and v is not None
            }

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next += self.every
            self.evaluate()
            if self.on_evaluation is not None and not self.on_evaluation(self):
                self.stopped = True
                return False
        return True

    def evaluate(self) -> float:
        """One evaluation; returns the steady speed, or on a goal task (whose policy drives
        no nominal env) the statistic it selects by."""
        t_eval = time.perf_counter()
        vn = self.model.get_vec_normalize_env()
        policy = NormalizedPolicy(self.model, vn)
        goal = self.task is not None and self.task["id"] in GOAL_TASKS
        speed = reward_rate = float("nan")
        if not goal:
            run = rollout(policy, self.seconds, self.env_kwargs or {}, self.seed)
            speed = tail_speed(run, self.tail)
            k = int(round(self.tail / (run["t"][1] - run["t"][0])))
            reward_rate = float(np.mean(run["reward"][-k:]))
        self.eval_seconds += time.perf_counter() - t_eval
        wall = time.perf_counter() - self._t0
        self.history.append(
            {
                "timesteps": int(self.num_timesteps),
                "steady_speed": speed,
                "reward_rate": reward_rate,
                "wall_seconds": wall,
                "train_seconds": wall - self.eval_seconds,
            }
        )
        self.logger.record("eval/steady_speed", speed)
        self.logger.record("eval/reward_rate", reward_rate)
        entry = self.history[-1]
        if self.robustness is not None:
            t_rob = time.perf_counter()
            rob = robustness_evaluate(
                {"agent": policy},
                self.robustness["spread"],
                self.robustness["vehicles"],
                seed=self.robustness["seed"],
                env_kwargs=self.env_kwargs or {},
                seconds=self.seconds,
                tail=self.tail,
                gaits=False,
            )
            self.eval_seconds += time.perf_counter() - t_rob
            entry["robustness"] = rob["summary"]["agent"]
            for k, v in entry["robustness"].items():
                self.logger.record(f"eval/robustness_{k}", v)
        if self.task is not None:
            t_task = time.perf_counter()
            res = task_scores(
                policy,
                self.task["id"],
                self.task["episodes"],
                self.task["seed"],
                self.env_kwargs or {},
            )
            self.eval_seconds += time.perf_counter() - t_task
            entry["task"] = task_summary(res)
            for k, v in entry["task"].items():
                self.logger.record(f"eval/task_{k}", v)
        if goal:
            del entry["steady_speed"], entry["reward_rate"]
        if self.select.startswith(("robustness.", "task.")):
            kind, _, stat = self.select.partition(".")
            score = entry[kind][stat]
        else:
            score = entry[self.select]
        if score > self.best:
            self.best, self.best_speed = score, speed
            if self.run_dir is not None:
                files.save(self.run_dir / "best_model.zip", self.model.save)
                if vn is not None:
                    files.save(self.run_dir / "best_vecnormalize.pkl", lambda p: vn.save(str(p)))
        rob_text = ""
        if "robustness" in entry:
            r = entry["robustness"]
            rob_text = f"  robustness median {r['median']:.3f} p10 {r['p10']:.3f}"
        if "task" in entry and goal:
            r = entry["task"]
            print(
                f"[eval] {self.num_timesteps:>8d} steps  goals reached {r['success']:.3f}  "
                f"time score median {r['median']:.3f} mean {r['mean']:.3f}  "
                f"(best {self.select} {self.best:.3f})  {wall:.0f} s",
                flush=True,
            )
            return float(score)
        if "task" in entry:
            r = entry["task"]
            rob_text += (
                f"  task median {r['median']:.3f} p10 {r['p10']:.3f} "
                f"drift {r['drift_median']:.2f} rad/min"
            )
        print(
            f"[eval] {self.num_timesteps:>8d} steps  steady speed {speed:.3f} m/s  "
            f"reward rate {reward_rate:.3f}{rob_text}  (best {self.select} {self.best:.3f})  "
            f"{wall:.0f} s",
            flush=True,
        )
        return speed


#: the first reset seed of the vehicles the evaluations select a model on (the randomised
#: task's record): apart from the vehicles ``roller-racer robustness`` reports (0, 1, ...)
ROBUSTNESS_SEED = TASKS["RollerRacerRandom-v0"].scoring().selection.first


def _check_robustness(rob: Any) -> dict[str, Any] | None:
    """``eval.robustness``: None, or a mapping of spread in (0, 1) and vehicles >= 1."""
    if rob is None:
        return None
    if not isinstance(rob, dict) or not {"spread", "vehicles"} <= set(rob) <= {
        "spread",
        "vehicles",
        "seed",
    }:
        raise UserError(
            f"eval.robustness must be a mapping of spread, vehicles and seed, got {rob!r}"
        )
    spread, n, seed = rob["spread"], rob["vehicles"], rob.get("seed", ROBUSTNESS_SEED)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise UserError(f"eval.robustness.seed must be an integer >= 0, got {seed!r}")
    if isinstance(spread, bool) or not isinstance(spread, int | float) or not 0 < spread < 1:
        raise UserError(f"eval.robustness.spread must be a number in (0, 1), got {spread!r}")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise UserError(f"eval.robustness.vehicles must be an integer >= 1, got {n!r}")
    return {"spread": float(spread), "vehicles": n, "seed": seed}


def _check_task_eval(task: Any) -> dict[str, Any] | None:
    """``eval.task``: None, or a mapping of ``id`` (a scored task), ``episodes`` >= 1 and
    optionally ``seed`` (the first episode's reset seed, default ``SELECT_SEED``). In a
    config, ``id`` is the config's own task and is not written."""
    if task is None:
        return None
    if not isinstance(task, dict) or not {"id", "episodes"} <= set(task) <= {
        "id",
        "episodes",
        "seed",
    }:
        raise UserError(f"eval.task must be a mapping of episodes and seed, got {task!r}")
    env_id, n = task["id"], task["episodes"]
    seed = task.get("seed", GOAL_SELECT_SEED if env_id in GOAL_TASKS else SELECT_SEED)
    if env_id not in GOAL_TASKS and (env_id not in TASKS or not TASKS[env_id].scored):
        scored = [t for t, v in TASKS.items() if v.scored] + list(GOAL_TASKS)
        raise UserError(f"eval.task needs a scored task ({', '.join(scored)}), got {env_id!r}")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise UserError(f"eval.task.episodes must be an integer >= 1, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise UserError(f"eval.task.seed must be an integer >= 0, got {seed!r}")
    return {"id": env_id, "episodes": n, "seed": seed}


def _check_select(
    select: Any, rob: dict[str, Any] | None, task: dict[str, Any] | None = None
) -> None:
    choices = ["steady_speed", "reward_rate"] + [
        f"{kind}.{k}" for kind in ("robustness", "task") for k in ROBUSTNESS_STATS
    ]
    if select not in choices:
        raise UserError(f"eval.select must be one of {', '.join(choices)}, got {select!r}")
    if select.startswith("robustness.") and rob is None:
        raise UserError(f"eval.select {select} needs eval.robustness (spread and vehicles)")
    if select.startswith("task.") and task is None:
        raise UserError(f"eval.select {select} needs eval.task (episodes)")


def _task_eval(cfg: dict[str, Any]) -> dict[str, Any] | None:
    """A config's ``eval.task`` with its task's id (the config's ``env_id``), or None."""
    task = (cfg.get("eval") or {}).get("task")
    if task is None:
        return None
    if not isinstance(task, dict) or "id" in task:
        raise UserError(f"eval.task must be a mapping of episodes and seed, got {task!r}")
    return _check_task_eval({"id": env_id_of(cfg)} | task)


def _check_reward_per_bound(v: Any) -> dict[str, Any] | None:
    """``reward_per_bound``: None (off), or a mapping with ``floor`` (m/s, > 0)."""
    if v is None:
        return None
    if not isinstance(v, dict) or set(v) - {"floor"}:
        raise UserError(f"reward_per_bound must be a mapping with floor (m/s), got {v!r}")
    floor = v.get("floor", 0.3)
    if isinstance(floor, bool) or not isinstance(floor, int | float) or not 0 < floor < 1e3:
        raise UserError(f"reward_per_bound.floor must be a number > 0 (m/s), got {floor!r}")
    return {"floor": float(floor)}


def _check_frame_stack(v: Any) -> int:
    """``frame_stack``: how many of the last observations the policy sees (1: the current
    one; None: 1)."""
    if v is None:
        return 1
    if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 1000:
        raise UserError(f"frame_stack must be an integer in [1, 1000], got {v!r}")
    return v


def stacked(venv: VecNormalize, cfg: dict[str, Any]) -> VecEnv:
    """The env the algorithm sees: ``venv``, or with ``frame_stack: k`` > 1 SB3's
    ``VecFrameStack`` of its last k normalised observations (rl-zoo3's order: normalised,
    then stacked; ``NormalizedPolicy`` stacks them the same way when it drives the model)."""
    k = _check_frame_stack(cfg.get("frame_stack"))
    return venv if k == 1 else VecFrameStack(venv, k)


def mirrored_statistics(cfg: dict[str, Any], venv: VecNormalize) -> None:
    """For a policy that mirrors its observations (``mirrors_observations``), VecNormalize's
    observation statistics become ``MirrorRunningMeanStd``'s (those of the observations
    and their mirror images), with which the normalisation commutes with the mirror."""
    if not (getattr(policy_of(cfg), "mirrors_observations", False) and venv.norm_obs):
        return
    from roller_racer.policies import MirrorRunningMeanStd, default_sign

    n = int(np.prod(venv.observation_space.shape or (0,)))  # a flat Box
    sign = (cfg.get("policy_kwargs") or {}).get("obs_sign")
    stats = MirrorRunningMeanStd(default_sign(n) if sign is None else sign[:n])
    venv.obs_rms = stats  # type: ignore[assignment]  # VecNormalize's type covers dict obs too


def task_vec_env(env_id: str, num_envs: int, **kwargs: Any) -> VecEnv:
    """The SB3 VecEnv of a task: ``RollerRacerVecEnv``, or for a goal task (``GOAL_TASKS``)
    ``RollerRacerGoalVecEnv``, whose observations are Dicts."""
    if env_id in GOAL_TASKS:
        return RollerRacerGoalVecEnv(num_envs, env_id=env_id, **kwargs)
    return RollerRacerVecEnv(num_envs, env_id=env_id, **kwargs)


def monitored(venv: VecEnv, env_id: str) -> VecMonitor:
    """``venv`` under a VecMonitor; a goal task's episodes also log their success and time
    score (SB3's ``rollout/success_rate`` and the monitor's columns)."""
    keys = ("is_success", "time_score") if env_id in GOAL_TASKS else ()
    return VecMonitor(venv, info_keywords=keys)


#: the replay buffers a config can name: HER's, and HER's with n-step returns
REPLAY_BUFFERS = ("HerReplayBuffer", "NStepHerReplayBuffer")


def replay_buffer_class(hyper: dict[str, Any]) -> type:
    """The class of ``hyperparams.replay_buffer_class`` (a name of REPLAY_BUFFERS). The
    n-step one sums the rewards itself, so its ``replay_buffer_kwargs.gamma`` must be the
    algorithm's ``gamma``: a ValueError otherwise."""
    name = hyper["replay_buffer_class"]
    if name not in REPLAY_BUFFERS:
        raise ValueError(f"replay_buffer_class must be one of {REPLAY_BUFFERS}, got {name!r}")
    if name == "HerReplayBuffer":
        from stable_baselines3 import HerReplayBuffer

        return HerReplayBuffer
    from roller_racer.her import NStepHerReplayBuffer

    gamma = (hyper.get("replay_buffer_kwargs") or {}).get("gamma")
    if gamma != hyper.get("gamma", 0.99):
        raise ValueError(
            f"replay_buffer_kwargs.gamma ({gamma!r}) must be the algorithm's gamma "
            f"({hyper.get('gamma', 0.99)!r}): NStepHerReplayBuffer discounts the rewards itself"
        )
    return NStepHerReplayBuffer


#: SB3's policies by name: the sbx backend takes these, as SBX's own classes
NAMED_POLICIES = ("MlpPolicy", "MultiInputPolicy")
#: The project's PyTorch policies that the sbx backend trains as their JAX ports (of
#: ``roller_racer.jax_policies``), with the algorithm each is for: a config names the
#: torch class, and trains on either backend.
SBX_POLICIES = {"roller_racer.policies.MirrorCrossQPolicy": ("crossq", "MirrorCrossQPolicy")}


def check_sbx(cfg: dict[str, Any]) -> None:
    """A config on the sbx backend: a one-line UserError for what SBX lacks. Its algorithms
    are ``roller_racer.sb3.SBX_ALGOS``; its off-policy algorithms have no gSDE (SBX's SAC
    keeps the flag only for SB3's API; PPO's is ported here, ``roller_racer.jax_policies``,
    and ``make_model`` gives a PPO config with ``use_sde`` that policy), and its policies
    are its own MLPs, so a PyTorch policy class (the on-policy mirror policy, the goal
    task's) cannot train there, except those ported to JAX (``SBX_POLICIES``: CrossQ's
    mirror policy). n-step returns and ``replay_buffer_class`` are SB3's buffers, which
    SBX's off-policy algorithms share (their targets read the buffer's discounts), so they
    are kept. ``init`` (``roller_racer.sb3.INITS``) is the sbx backend's, for the off-policy
    algorithms."""
    algo = cfg["algo"]
    sbx = backend_of(cfg) == "sbx"
    if cfg.get("jax_cache") and not sbx:
        raise UserError("jax_cache: an option of the sbx backend (JAX's compilation cache)")
    if cfg.get("grad_clip") is not None and (not sbx or algo != "ppo"):
        raise UserError(
            f"grad_clip {cfg['grad_clip']}: an option of the sbx backend's PPO (SB3's "
            "algorithms clip as they do)"
        )
    if cfg.get("init") is not None:
        if not sbx:
            raise UserError(
                f"init {cfg['init']}: an option of the sbx backend (the sb3 backend's "
                "networks start as PyTorch draws them)"
            )
        if algo == "ppo":
            raise UserError(
                "init: SB3's PPO starts from orthogonal weights, which SBX's PPO draws with "
                "policy_kwargs.ortho_init: true (init is for the off-policy algorithms)"
            )
    if not sbx:
        return
    try:  # (its own errors: an algorithm SBX has not, no sbx-rl)
        algorithm_class(algo, "sbx")
    except ValueError as e:
        raise UserError(str(e)) from None
    if (cfg.get("hyperparams") or {}).get("use_sde") and algo != "ppo":
        raise UserError(
            f"hyperparams.use_sde: SBX's {algo} has no gSDE (state-dependent exploration); "
            "set it false for the sbx backend"
        )
    policy = cfg.get("policy", "MlpPolicy")
    if policy in SBX_POLICIES:
        if SBX_POLICIES[policy][0] != algo:
            raise UserError(f"policy {policy}: a policy for {SBX_POLICIES[policy][0]}, not {algo}")
    elif policy not in NAMED_POLICIES:
        ported = ", ".join(f"{p} (for {a})" for p, (a, _) in SBX_POLICIES.items())
        raise UserError(
            f"policy {policy}: a PyTorch policy class, which SBX cannot train; the sbx "
            f"backend takes {' or '.join(NAMED_POLICIES)}, or {ported}"
        )


class LearnerTimer(BaseCallback):
    """Times the learner: the update phase, which SB3's and SBX's ``learn`` run between one
    collection's end (``on_rollout_end``) and the next one's start (or training's end), and
    counts its gradient steps from the model's ``_n_updates``: an off-policy algorithm's
    gradient steps, PPO's epochs (times its minibatches of a rollout), A2C's rollouts."""

    def __init__(self) -> None:
        super().__init__()
        self.seconds = 0.0
        self.steps = 0
        self._ended: float | None = None

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self._ended = time.perf_counter()

    def _on_rollout_start(self) -> None:
        if self._ended is not None:
            self.seconds += time.perf_counter() - self._ended
            self._ended = None

    def _on_training_end(self) -> None:
        self._on_rollout_start()
        model: Any = self.model
        per_update = 1
        if hasattr(model, "n_epochs"):  # PPO counts epochs over the rollout's minibatches
            per_update = -(-(model.n_steps * model.n_envs) // model.batch_size)
        self.steps = int(model._n_updates) * per_update


def make_model(cfg: dict[str, Any], venv: VecEnv, run_dir: Path, seed: int) -> Any:
    cls = algorithm_class(cfg["algo"], backend_of(cfg))
    if cfg.get("grad_clip") == "joint":  # (sbx's PPO only: check_sbx)
        from roller_racer.jax_policies import JointClipPPO

        cls = JointClipPPO
    hyper = dict(cfg.get("hyperparams", {}))
    for key in SCHEDULED:
        if key in hyper:
            hyper[key] = schedule(key, hyper[key])
    if cfg["algo"] in ("td3", "tqc", "crossq", "sac") and "action_noise_sigma" in hyper:
        from stable_baselines3.common.noise import NormalActionNoise

        sigma = hyper.pop("action_noise_sigma")
        hyper["action_noise"] = NormalActionNoise(np.zeros(1), sigma * np.ones(1))
    if "replay_buffer_class" in hyper:  # by name, as rl-zoo3 writes it
        hyper["replay_buffer_class"] = replay_buffer_class(hyper)
    policy = policy_of(cfg)
    if backend_of(cfg) == "sbx" and cfg.get("policy") in SBX_POLICIES:  # (check_sbx)
        from roller_racer import jax_policies

        policy = getattr(jax_policies, SBX_POLICIES[cfg["policy"]][1])
    if backend_of(cfg) == "sbx" and cfg["algo"] == "ppo" and hyper.get("use_sde"):
        from roller_racer.jax_policies import GsdePPOPolicy  # SB3's gSDE, ported to SBX

        policy = GsdePPOPolicy
    model = cls(
        policy,
        venv,
        seed=seed,
        device="cpu",
        verbose=0,
        tensorboard_log=str(run_dir / "tb"),
        # a copy: A2C writes its optimizer class into the dict it gets
        policy_kwargs=dict(cfg.get("policy_kwargs") or {}),
        **hyper,
    )
    if cfg.get("init") == "torch":  # (sbx only: check_sbx)
        from roller_racer.jax_policies import torch_init

        torch_init(model.policy, seed)
    return model


def _check_config(cfg: dict[str, Any]) -> dict[str, Any]:
    """Builds what the run will build (the env, the algorithm on a one-env copy) so that a
    bad value is a UserError now rather than a traceback mid-run; returns the env kwargs."""
    env_kwargs = {k: v for k, v in (cfg.get("env") or {}).items() if v is not None}
    check_sbx(cfg)
    for key in ("total_timesteps", "num_envs"):
        v = cfg.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise UserError(f"{key} must be an integer >= 1, got {v!r}")
    ev = cfg.get("eval") or {}
    _check_select(
        ev.get("select", "steady_speed"), _check_robustness(ev.get("robustness")), _task_eval(cfg)
    )
    _check_reward_per_bound(cfg.get("reward_per_bound"))
    _check_frame_stack(cfg.get("frame_stack"))
    for key in ("every", "seconds", "tail"):
        v = ev.get(key, 1)
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < float("inf"):
            raise UserError(f"eval.{key} must be a number > 0, got {v!r}")
    env_id = env_id_of(cfg)
    if env_id in GOAL_TASKS and not str(ev.get("select", "")).startswith("task."):
        raise UserError(
            f"{env_id}: a goal task's config needs eval.task (episodes) and eval.select "
            "task.<statistic> (its policy drives no nominal env to take a steady speed of)"
        )
    try:
        task_vec_env(env_id, 1, max_episode_steps=episode_steps_of(cfg), **env_kwargs)
    except (TypeError, ValueError) as e:
        raise UserError(f"env: {e}") from None
    try:
        with tempfile.TemporaryDirectory() as tmp:
            # as many envs as the run: the algorithms check their batch sizes against them
            probe = VecNormalize(
                VecMonitor(task_vec_env(env_id, cfg["num_envs"], **env_kwargs)),
                **cfg.get("normalize", {}),
            )
            make_model(cfg, stacked(probe, cfg), Path(tmp), 0)
    except (TypeError, ValueError, AssertionError, KeyError) as e:
        raise UserError(f"hyperparams: {e}") from None
    return env_kwargs


def main(argv: list[str] | None = None) -> Path:
    args = parse_dataclass(Args, argv, __doc__)
    if args.resume is not None:
        return _resume(args)
    cfg = load_config(args)
    output_dir(args.runs_dir, "--runs-dir")
    env_kwargs = _check_config(cfg)
    torch.set_num_threads(args.torch_threads)
    run_name = args.run_name or (
        f"{env_id_of(cfg)}__{args.exp_name}__{cfg['algo']}__{args.seed}__{int(time.time())}"
    )
    run_dir = Path(args.runs_dir) / run_name
    train(cfg, env_kwargs, run_dir, args.seed, progress_bar=args.progress_bar)
    return run_dir


#: the options of ``train`` that choose a config, which ``--resume`` takes from the run
_CONFIG_OPTIONS = (
    "algo",
    "config",
    "total_timesteps",
    "num_envs",
    "phase_clock",
    "set",
    "run_name",
    "backend",
)


def _resume(args: Args) -> Path:
    """``train --resume RUN_DIR``: the run's own config, trained on from its resume point."""
    from roller_racer.lab import resume

    given = [f"--{o.replace('_', '-')}" for o in _CONFIG_OPTIONS if getattr(args, o) is not None]
    given += ["--seed"] if args.seed != 0 else []
    if given:
        raise UserError(f"--resume continues the run with its own config: drop {', '.join(given)}")
    run_dir = Path(str(args.resume))
    if not (run_dir / "config.yaml").is_file():
        raise UserError(f"--resume: {run_dir} is not a run folder (no config.yaml)")
    if (run_dir / "metrics.json").is_file():
        raise UserError(f"--resume: {run_dir} is complete (its metrics.json is written)")
    from roller_racer.lab.agents import read_config

    cfg = read_config("", str(run_dir / "config.yaml"))
    if backend_of(cfg) != "sb3":
        raise UserError("--resume: a run of the sbx backend cannot be resumed (JAX's keys)")
    try:
        state = resume.read(run_dir)
    except ValueError as e:
        raise UserError(f"--resume: {e}") from None
    env_kwargs = _check_config(cfg)
    torch.set_num_threads(args.torch_threads)
    print(f"Resuming {run_dir} at step {state['num_timesteps']}", flush=True)
    train(cfg, env_kwargs, run_dir, int(cfg["seed"]), args.progress_bar, resume_from=state)
    return run_dir


def train(
    cfg: dict[str, Any],
    env_kwargs: dict[str, Any],
    run_dir: Path,
    seed: int,
    progress_bar: bool = False,
    on_evaluation: Callable[[SteadySpeedEval], bool] | None = None,
    eval_seed: int | None = None,
    resume_from: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """One training run of a checked config (``_check_config``) into ``run_dir``; returns
    its metrics (also written to metrics.json). The evaluations reset their env with
    ``eval_seed`` (default: ``seed``). ``on_evaluation`` is called after every evaluation
    but the final one; when it returns False, training stops there. The run folder is held
    (``files.FolderLock``) while it trains: a second run into it is refused, naming this
    one's process. Every ``checkpoint_every`` env steps it writes a resume point
    (``roller_racer.lab.resume``), removed when the run completes; ``resume_from`` (a resume
    point, ``resume.read``) continues the run from it."""
    with files.FolderLock(run_dir, "the run folder"):
        return _train(
            cfg, env_kwargs, run_dir, seed, progress_bar, on_evaluation, eval_seed, resume_from
        )


def _train(
    cfg: dict[str, Any],
    env_kwargs: dict[str, Any],
    run_dir: Path,
    seed: int,
    progress_bar: bool,
    on_evaluation: Callable[[SteadySpeedEval], bool] | None,
    eval_seed: int | None,
    resume_from: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """``train``'s run, in the folder it holds."""
    from roller_racer.lab import resume

    run_dir.mkdir(parents=True, exist_ok=True)
    if resume_from is None:
        files.write_yaml(run_dir / "config.yaml", cfg)
    algo = cfg["algo"]
    gamma = cfg.get("hyperparams", {}).get("gamma", 0.99)
    # the env's own time (kernel and SB3 interface), for its share of the wall time
    env_id = env_id_of(cfg)
    timed = TimedVecEnv(
        task_vec_env(
            env_id,
            cfg["num_envs"],
            seed=seed,
            max_episode_steps=episode_steps_of(cfg),
            **env_kwargs,
        )
    )
    per_bound = _check_reward_per_bound(cfg.get("reward_per_bound"))
    inner: Any = timed if per_bound is None else BoundRewardScale(timed, **per_bound)
    venv = VecNormalize(
        monitored(inner, env_id),
        gamma=gamma,
        **cfg.get("normalize", {}),
    )
    mirrored_statistics(cfg, venv)
    cache = None
    if cfg.get("jax_cache"):  # (sbx only: check_sbx)
        from roller_racer.jax_policies import jax_compilation_cache

        cache = jax_compilation_cache()
    if resume_from is None:
        model = make_model(cfg, stacked(venv, cfg), run_dir, seed)
    else:
        cls = algorithm_class(cfg["algo"], backend_of(cfg))
        model = resume.restore_model(cls, resume_from, stacked(venv, cfg))
    ev = cfg.get("eval", {})
    # evaluations drive the nominal vehicle: a randomised training env is evaluated without
    # its randomisation (`roller-racer robustness` measures the spread)
    eval_kwargs = {k: v for k, v in env_kwargs.items() if k != "domain_randomization"}
    evaluator = SteadySpeedEval(
        run_dir,
        eval_kwargs,
        int(ev.get("every", 50_000)),
        float(ev.get("seconds", 200)),
        float(ev.get("tail", 60)),
        seed=seed if eval_seed is None else eval_seed,
        select=str(ev.get("select", "steady_speed")),
        on_evaluation=on_evaluation,
        robustness=ev.get("robustness"),
        task=_task_eval(cfg),
    )
    every = max(1, int(cfg.get("checkpoint_every", 100_000)) // cfg["num_envs"])
    checkpoints = CheckpointCallback(
        every, str(run_dir / "checkpoints"), name_prefix=algo, save_vecnormalize=True
    )
    print(
        f"Training {algo.upper()}{' (SBX)' if backend_of(cfg) == 'sbx' else ''} on {env_id} "
        f"for {cfg['total_timesteps']} steps "
        f"({cfg['num_envs']} envs, env {env_kwargs or 'defaults'}) -> {run_dir}",
        flush=True,
    )
    learner = LearnerTimer()
    points = resume.ResumePoints(run_dir, int(cfg.get("checkpoint_every", 100_000)), evaluator)
    steps = [evaluator, checkpoints, learner, points]
    if resume_from is not None:
        steps.append(resume.Resumed(resume_from, evaluator))
    t0 = time.perf_counter()
    model.learn(
        cfg["total_timesteps"] - model.num_timesteps,
        callback=CallbackList(steps),
        progress_bar=progress_bar,
        tb_log_name=algo,
        reset_num_timesteps=resume_from is None,
    )
    train_seconds = time.perf_counter() - t0
    learn_seconds = train_seconds - evaluator.eval_seconds
    timing = {
        "env_seconds": timed.seconds,
        "env_steps": timed.steps,
        "eval_seconds": evaluator.eval_seconds,
        # the update phase: its seconds, gradient steps, and those per second
        "learner_seconds": learner.seconds,
        "gradient_steps": learner.steps,
        "gradient_steps_per_second": learner.steps / learner.seconds if learner.seconds else 0.0,
        "env_share_of_training": timed.seconds / learn_seconds,
        "env_steps_per_second_in_training": timed.steps / timed.seconds,
    }
    if cache is not None:  # JAX's compilation cache: warm when it held entries at the start
        timing["jax_cache_entries_at_start"] = cache[1]
    files.save(run_dir / "model.zip", model.save)
    files.save(run_dir / "vecnormalize.pkl", lambda p: venv.save(str(p)))
    final = evaluator.evaluate()
    goal = env_id in GOAL_TASKS  # (final: the selected statistic; no steady speed)
    metrics = {
        "algo": algo,
        "backend": backend_of(cfg),
        "env": env_id,
        "seed": seed,
        "total_timesteps": int(model.num_timesteps),
        "stopped_early": evaluator.stopped,
        "train_seconds": train_seconds,
        "timing": timing,
        "env_kwargs": env_kwargs,
        "final_steady_speed": None if goal else final,
        "best_steady_speed": None if goal else evaluator.best_speed,
        "select": evaluator.select,
        "best_score": evaluator.best,
        "evaluations": evaluator.history,
    }
    files.write_json(run_dir / "metrics.json", metrics, indent=2)
    (run_dir / resume.RESUME_FILE).unlink(missing_ok=True)  # complete: nothing to resume
    print(
        f"The env took {timing['env_seconds']:.1f} s = "
        f"{100 * timing['env_share_of_training']:.1f}% of the {learn_seconds:.0f} s of "
        f"training outside evaluations ({timing['env_steps_per_second_in_training']:.0f} "
        "env-steps/s inside it)",
        flush=True,
    )
    last = f"{evaluator.select} {final:.3f}" if goal else f"steady speed {final:.3f} m/s"
    print(
        f"Done in {train_seconds:.0f} s: final {last}, "
        f"best {evaluator.select} {evaluator.best:.3f}; run in {run_dir}",
        flush=True,
    )
    return metrics


if __name__ == "__main__":
    main()
