"""Teacher and student: a stroke learned by reinforcement learning on the vehicle's
parameters, distilled into a policy that reads only the env's observations (issue #27).

    roller-racer teacher training/agents/ppo_teacher_student/RollerRacerRandom-v0_1 --seed 0
    roller-racer robustness training/agents/ppo_teacher_student/RollerRacerRandom-v0_1 --vehicles 64

This is the teacher-student scheme of sim-to-real locomotion (Lee et al. 2020; RMA, Kumar
et al. 2021) with a trajectory generator as the action space (PMTG, Iscen et al. 2018):

**The teacher** is a PPO policy (stable-baselines3) whose observation is the vehicle's
privileged parameters, each as (p / p0 - 1) / spread, and whose action is a stroke: the
amplitude and rate of the stroke gait (``StrokeGait``, the family of the bound), driven for
a whole episode of the task. Its env (``make_bandit``) runs one episode of the task per
action, on a vehicle drawn as ``RollerRacerRandom-v0`` draws them (but not drawn again where
it has no forward stroke: the teacher learns on those too), and pays the env's own
reward: the forward speed along the mean heading (``heading_tau`` 20 s), averaged over the
task's scored part (its last 100 s) and divided by Table II's bound, a constant. Every
episode is one decision, so the discount does not enter. The teacher is never told a
vehicle's bound or best stroke: it finds each vehicle's stroke from the reward alone.

**The student** is the adaptive stroke's identifier (``adaptive.Identifier``): it reads the
last second of the env's observations during the probe (the full stroke at the rate
limit, 15 s) and regresses the teacher's action, before clipping, for that vehicle (the
mean of the teacher's Gaussian). Regressing the unclipped action keeps a vehicle whose
stroke is at a limit well beyond it, so a small regression error does not pull its stroke
inside the limit, where the speed is steep in the amplitude. The measured policy
(``StudentStroke``) is ``adaptive.AdaptiveStroke`` with the student: it sees the env's
observations only, no parameters, no bound.

**``--waist``**: the action is a waisted stroke (``WaistedStrokeGait``, three numbers: the
amplitude, the rate across the waist, the waist's width), the shape collocation finds for
the slow vehicles' fastest gaits (fast at the ends, slow through the middle), of which the
stroke is the widest waist. The student then regresses three numbers; its probe is the
same full stroke.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

from roller_racer import RollerRacerVectorEnv, files
from roller_racer.analysis import bound_of
from roller_racer.gaits import StrokeGait

# the student's stroke and the ranges of the teacher's action live in adaptive; they import
from roller_racer.lab import adaptive, agents

# the student's stroke and the ranges of the teacher's action live in adaptive; they import
# from here too
from roller_racer.lab.adaptive import (
    AMP_CENTRE,
    AMP_HALF,
    AMP_MIN,
    RATE_CENTRE,
    RATE_HALF,
    RATE_MIN,
    WAIST_RATE_CENTRE,
    WAIST_RATE_HALF,
    WAIST_SHARE_CENTRE,
    WAIST_SHARE_HALF,
    gait_of,
    strokes,
)
from roller_racer.lab.adaptive import StudentStroke as StudentStroke
from roller_racer.params import RacerParams
from roller_racer.tasks import EPISODE_SECONDS, SCORE_FROM, TASKS

#: the parameters the teacher observes, in this order (every field of RacerParams)
PARAMS = tuple(f.name for f in dataclasses.fields(RacerParams))
#: the algo name of a student agent's config.yaml
ALGO = adaptive.ALGOS[1]


def privileged(params: list[dict[str, float]], spread: float) -> np.ndarray:
    """The teacher's observation of each vehicle: (p / p0 - 1) / spread per parameter."""
    p0 = RacerParams()
    nominal = np.array([getattr(p0, k) for k in PARAMS])
    p = np.array([[v[k] for k in PARAMS] for v in params])
    return ((p / nominal - 1.0) / spread).astype(np.float32)


def drive(
    env: RollerRacerVectorEnv,
    obs: np.ndarray,
    amp: np.ndarray,
    rate: np.ndarray,
    steps: int,
    scored: int,
    waist: np.ndarray | None = None,
) -> np.ndarray:
    """Drives each env's stroke (waisted, with ``waist``) for ``steps`` steps from its
    reset state (``obs``, the reset's observations); the mean reward over the last
    ``scored`` steps, per env."""
    stroke = (amp, rate) if waist is None else (amp, rate, waist)
    gait = gait_of(stroke, env.dt, env.limits, env.action_mode)
    t = np.zeros(env.num_envs)
    total = np.zeros(env.num_envs)
    for k in range(steps):
        action, t = gait.predict(obs, state=t)
        obs, reward, terminated, _, _ = env.step(action)
        if terminated.any():
            raise RuntimeError(f"numerical failure on env(s) {np.flatnonzero(terminated)}")
        if k >= steps - scored:
            total += reward
    return total / scored


def make_bandit(
    num_envs: int,
    spread: float,
    seed: int,
    episode_seconds: float = EPISODE_SECONDS,
    score_from: float = SCORE_FROM,
    env_kwargs: dict[str, Any] | None = None,
    waist: bool = False,
) -> Any:
    """The teacher's env as an SB3 VecEnv: each step is one episode of the task per env,
    driving the stroke the action names (``waist``: the waisted stroke) on a vehicle drawn
    within ``spread`` (reset seed ``seed``, then the stream); the observation is the next
    vehicle's privileged parameters, the reward the mean forward speed over the scored part
    over Table II's bound."""
    from stable_baselines3.common.vec_env import VecEnv

    class _Bandit(VecEnv):
        def __init__(self) -> None:
            kw = {"heading_tau": 20.0, **(env_kwargs or {})}
            self.env = RollerRacerVectorEnv(
                num_envs, domain_randomization=spread, max_episode_steps=None, **kw
            )
            self.spread, self.seed_ = spread, seed
            self.steps = int(round(episode_seconds / self.env.dt))
            self.scored = self.steps - int(round(score_from / self.env.dt))
            self.scale = bound_of(kw)  # Table II's bound: the reward's unit
            obs_space = gym.spaces.Box(-2.0, 2.0, (len(PARAMS),), np.float32)
            act_space = gym.spaces.Box(-1.0, 1.0, (3 if waist else 2,), np.float32)
            self.render_mode = None
            super().__init__(num_envs, obs_space, act_space)
            self._actions: np.ndarray | None = None
            self._first = True

        def _draw(self) -> np.ndarray:
            obs, _ = self.env.reset(seed=self.seed_ if self._first else None)
            self._first = False
            self._reset_obs = obs
            params = [self.env.env_params(i) for i in range(self.num_envs)]
            return privileged(params, self.spread)

        def reset(self) -> np.ndarray:
            self._obs = self._draw()
            return self._obs

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = np.asarray(actions)

        def step_wait(self) -> Any:
            assert self._actions is not None
            amp, rate, *waist = strokes(self._actions, self.env.limits)  # waist: 0 or 1
            speed = drive(self.env, self._reset_obs, amp, rate, self.steps, self.scored, *waist)
            infos = [
                {"terminal_observation": o, "speed": s}
                for o, s in zip(self._obs, speed, strict=True)
            ]
            self._obs = self._draw()
            dones = np.ones(self.num_envs, dtype=bool)
            return self._obs, (speed / self.scale).astype(np.float32), dones, infos

        def close(self) -> None:
            pass

        def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
            return [getattr(self, attr_name)] * self.num_envs

        def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
            setattr(self, attr_name, value)

        def env_method(self, method_name: str, *args: Any, indices: Any = None, **kw: Any) -> Any:
            raise AttributeError(method_name)

        def env_is_wrapped(self, wrapper_class: Any, indices: Any = None) -> list[bool]:
            return [False] * self.num_envs

    return _Bandit()


def teacher_actions(model: Any, x: np.ndarray) -> np.ndarray:
    """The teacher's action before clipping (its Gaussian's mean) for observations x."""
    import torch as th

    with th.no_grad():
        obs = model.policy.obs_to_tensor(x)[0]
        return model.policy.get_distribution(obs).distribution.mean.cpu().numpy().astype(float)


def teacher_values(model: Any, x: np.ndarray) -> np.ndarray:
    """The teacher's critic: the expected reward (speed over Table II's bound)."""
    import torch as th

    with th.no_grad():
        return model.policy.predict_values(model.policy.obs_to_tensor(x)[0]).cpu().numpy()[:, 0]


def _min_bound() -> float:
    """The task's floor on a vehicle's bound (m/s): below it the task draws again."""
    return float(TASKS[ENV_ID].kwargs["min_bound"])


def from_rest(
    model: Any, params: list[dict[str, float]], spread: float, env_kwargs: dict[str, Any]
) -> StrokeGait:
    """An ablation: the teacher itself, handed each vehicle's parameters (privileged, not a
    deployable policy), its stroke driven from rest on the vehicles of ``params``."""
    lim = adaptive.policy_limits(env_kwargs)
    stroke = strokes(teacher_actions(model, privileged(params, spread)), lim)
    dt = RollerRacerVectorEnv(1, **env_kwargs).dt
    return gait_of(stroke, dt, lim, env_kwargs.get("action_mode", "position"))


def clipped_student(folder: Path, model: Any | None = None) -> adaptive.AdaptiveStroke:
    """An ablation: the student of the agent in ``folder`` fitted again, on the same
    vehicles, windows and fit, to the teacher's strokes after clipping to the drive's limits
    (as the adaptive stroke's identifier is fitted) instead of to its unclipped actions;
    the adaptive stroke's policy (no snap) drives it."""
    import tempfile

    from stable_baselines3 import PPO

    cfg = yaml.safe_load((folder / "config.yaml").read_text())
    env_kwargs = dict(cfg["env"])
    model = model or PPO.load(folder / "teacher.zip", device="cpu")
    if model.action_space.shape != (2,):
        raise ValueError(f"{folder}: the clipped student is an ablation of the stroke teacher")
    lim = adaptive.policy_limits(env_kwargs)
    ident_cfg = cfg["identifier"]
    spread = cfg["teacher"]["spread"]
    windows, params = adaptive.probe(spread, ident_cfg["vehicles"], ident_cfg["seed"], env_kwargs)
    x = privileged(params, spread)
    y = np.stack(strokes(teacher_actions(model, x), lim), axis=1)
    forward = teacher_values(model, x) * bound_of(env_kwargs) >= _min_bound()
    n_test = int(round(ident_cfg["holdout"] * ident_cfg["vehicles"]))
    rows = np.flatnonzero(forward[n_test:]) + n_test
    e, _, m = windows.shape
    ident = adaptive.fit(
        windows[:, rows].reshape(-1, m),
        np.tile(y[rows], (e, 1)),
        epochs=ident_cfg["epochs"],
        seed=int(cfg["seed"]),
    )
    with tempfile.TemporaryDirectory() as tmp:
        ident.save(Path(tmp) / "identifier.npz")
        (Path(tmp) / "config.yaml").write_text(yaml.safe_dump(cfg | {"algo": adaptive.ALGO}))
        policy = agents.load(Path(tmp)).policy
    return policy


#: the teacher's PPO settings (a bandit: one decision per episode, so no discount)
PPO_KWARGS: dict[str, Any] = {
    "n_steps": 1,
    "batch_size": 256,
    "n_epochs": 10,
    "learning_rate": 1e-3,
    "gamma": 0.0,
    "gae_lambda": 0.0,
    "ent_coef": 0.0,
    "clip_range": 0.2,
}
POLICY_KWARGS: dict[str, Any] = {"net_arch": [64, 64], "log_std_init": -1.0}
#: the env the agent drives (the task's keywords are its env id's)
ENV_ID = "RollerRacerRandom-v0"
#: the teacher's vehicles are the streams of reset seed TEACHER_SEEDS + 1000 * seed
#: (disjoint from robustness's 0..63, the selection vehicles 100000.. and the student's)
TEACHER_SEEDS = 10_000_000


@dataclass
class Args:
    out: str
    """the agent's folder (config.yaml, teacher.zip, identifier.npz, training.json)"""
    seed: int = 0
    """the training seed: the teacher's PPO, its vehicles, the student's vehicles and fit"""
    spread: float = 0.1
    """the training vehicles: every Table II parameter within +-spread"""
    teacher_episodes: int = 102_400
    """the teacher's training episodes (one vehicle and one stroke each)"""
    num_envs: int = 1024
    """episodes per teacher rollout"""
    student_vehicles: int = 6000
    """the student's training vehicles (reset seeds 1000 + 100000 * seed ..)"""
    holdout: float = 0.1
    """the share of the student's vehicles held out to measure its error"""
    epochs: int = 40
    """the student's passes over its windows"""
    torch_threads: int = 1
    """torch threads (the kernel steps on the others)"""
    relative: bool = False
    """weigh each episode's advantage by the inverse of the teacher's critic's expected
    reward for its vehicle (floored at RELATIVE_FLOOR m/s): every vehicle then counts by its
    relative gain, as in the task's score, instead of by its gain in m/s"""
    waist: bool = False
    """the action is a waisted stroke (``WaistedStrokeGait``: amplitude, the waist's rate,
    the waist's width), of which the stroke is one: the shape of the fastest gaits of the
    slow vehicles, which no stroke reaches"""


#: the floor (m/s) of the expected speed ``--relative`` divides the advantages by
RELATIVE_FLOOR = 0.3


def relative_advantages(advantages: np.ndarray, values: np.ndarray, floor: float) -> np.ndarray:
    """``--relative``: each advantage over its critic's value, the value floored at ``floor``
    (a vehicle's expected reward; both in the reward's unit)."""
    return advantages / np.maximum(values, floor)


def train_teacher(args: Args, env_kwargs: dict[str, Any]) -> tuple[Any, list[dict[str, float]]]:
    """The teacher: PPO on ``make_bandit``; its curve (episodes, mean reward, action std)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    env = make_bandit(
        args.num_envs,
        args.spread,
        TEACHER_SEEDS + 1000 * args.seed,
        env_kwargs=env_kwargs,
        waist=args.waist,
    )
    model = PPO(
        "MlpPolicy", env, seed=args.seed, policy_kwargs=POLICY_KWARGS, verbose=0, **PPO_KWARGS
    )
    curve: list[dict[str, float]] = []
    t0 = time.perf_counter()
    floor = RELATIVE_FLOOR / bound_of(env_kwargs)  # in the reward's unit, Table II's bound

    class Progress(BaseCallback):
        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            buf = model.rollout_buffer
            if args.relative:  # SB3 has computed the advantages (r - V at gamma 0) by now
                buf.advantages = relative_advantages(buf.advantages, buf.values, floor)
            r = buf.rewards
            std = np.exp(model.policy.log_std.detach().numpy())
            curve.append(
                {
                    "episodes": int(self.num_timesteps),
                    "seconds": round(time.perf_counter() - t0, 1),
                    "reward_mean": float(r.mean()),
                    "std_amplitude": float(std[0]),
                    "std_rate": float(std[1]),
                }
                | ({"std_waist": float(std[2])} if args.waist else {})
            )
            if len(curve) % 10 == 0 or self.num_timesteps >= args.teacher_episodes:
                c = curve[-1]
                print(
                    f"  teacher: {c['episodes']} episodes, {c['seconds']:.0f} s, reward "
                    f"{c['reward_mean']:.3f} of Table II's bound, action std "
                    f"{c['std_amplitude']:.3f}, {c['std_rate']:.3f}",
                    flush=True,
                )

    model.learn(args.teacher_episodes, callback=Progress())
    return model, curve


def main(argv: list[str] | None = None) -> dict[str, Any]:
    from roller_racer.lab.cli import UserError, output_dir, parse_dataclass

    args = parse_dataclass(Args, argv, __doc__)
    import torch

    adaptive.check_student_args(args.spread, args.holdout, args.epochs)
    if args.teacher_episodes < args.num_envs or args.num_envs < 1:
        raise UserError(
            f"--teacher-episodes ({args.teacher_episodes}) must be >= --num-envs "
            f"({args.num_envs}) >= 1"
        )
    if args.student_vehicles < 10:
        raise UserError(f"--student-vehicles must be >= 10, got {args.student_vehicles}")
    torch.set_num_threads(args.torch_threads)
    out = output_dir(args.out, "out")
    with files.FolderLock(out, "the agent's folder"):  # one writer of the folder at a time
        return _train(args, out)


def _train(args: Args, out: Path) -> dict[str, Any]:
    """``main``'s training, into the agent's folder ``out`` (held by ``main``)."""
    env_kwargs: dict[str, Any] = {"action_mode": "velocity"}
    t0 = time.perf_counter()
    print(
        f"Teacher: PPO on {args.teacher_episodes} episodes of {ENV_ID} within "
        f"+-{args.spread:.0%}, observing each vehicle's parameters ...",
        flush=True,
    )
    model, curve = train_teacher(args, env_kwargs)
    t_teacher = time.perf_counter() - t0
    first = 1000 + 100_000 * args.seed
    print(
        f"Student: the probe on {args.student_vehicles} vehicles (reset seeds {first}.."
        f"{first + args.student_vehicles - 1}) ...",
        flush=True,
    )
    windows, params = adaptive.probe(args.spread, args.student_vehicles, first, env_kwargs)
    x_priv = privileged(params, args.spread)
    y = teacher_actions(model, x_priv)
    # the vehicles the task would draw again (no forward stroke): the teacher's critic
    # expects them slower than the task's floor
    scale = bound_of(env_kwargs)
    forward = teacher_values(model, x_priv) * scale >= _min_bound()
    n_test = int(round(args.holdout * args.student_vehicles))
    train_rows = np.flatnonzero(forward[n_test:]) + n_test
    test_rows = np.flatnonzero(forward[:n_test])
    e, _, m = windows.shape
    ident = adaptive.fit(
        windows[:, train_rows].reshape(-1, m),
        np.tile(y[train_rows], (e, 1)),
        epochs=args.epochs,
        seed=args.seed,
    )
    est = np.mean([ident(windows[j, test_rows]) for j in range(e)], axis=0)
    lim = adaptive.policy_limits(env_kwargs)
    got = np.stack(strokes(est, lim), axis=1)
    want = np.stack(strokes(y[test_rows], lim), axis=1)
    err = np.abs(got - want)
    waist_error = (
        {
            "waist_error_median": float(np.median(err[:, 2])),
            "waist_error_p90": float(np.quantile(err[:, 2], 0.9)),
        }
        if args.waist
        else {}
    )
    report = {
        "env": ENV_ID,
        "seed": args.seed,
        "teacher_seconds": round(t_teacher, 1),
        "teacher_curve": curve,
        "student_vehicles": args.student_vehicles,
        "student_forward": int(forward.sum()),
        "held_out_vehicles": len(test_rows),
        "amplitude_error_median": float(np.median(err[:, 0])),
        "amplitude_error_p90": float(np.quantile(err[:, 0], 0.9)),
        "rate_error_median": float(np.median(err[:, 1])),
        "rate_error_p90": float(np.quantile(err[:, 1], 0.9)),
        **waist_error,
        "seconds": round(time.perf_counter() - t0, 1),
    }
    out.mkdir(parents=True, exist_ok=True)
    files.save(out / "teacher.zip", model.save)
    files.save(out / "identifier.npz", ident.save)
    cfg = {
        "algo": ALGO,
        "env_id": ENV_ID,
        "env": env_kwargs,
        "seed": args.seed,
        "teacher": {
            "algo": "ppo",
            "episodes": args.teacher_episodes,
            "num_envs": args.num_envs,
            "spread": args.spread,
            "observation": list(PARAMS),
            "hyperparams": PPO_KWARGS,
            "policy_kwargs": POLICY_KWARGS,
            "relative_advantages": ({"floor": RELATIVE_FLOOR} if args.relative else None),
            "strokes": (
                {
                    "gait": "waisted",
                    "amplitude": [AMP_CENTRE, AMP_HALF, AMP_MIN],
                    "rate": [WAIST_RATE_CENTRE, WAIST_RATE_HALF, RATE_MIN],
                    "waist_share": [WAIST_SHARE_CENTRE, WAIST_SHARE_HALF],
                }
                if args.waist
                else {
                    "amplitude": [AMP_CENTRE, AMP_HALF, AMP_MIN],
                    "rate": [RATE_CENTRE, RATE_HALF, RATE_MIN],
                }
            ),
        },
        "identifier": {
            "vehicles": args.student_vehicles,
            "seed": first,
            "holdout": args.holdout,
            "epochs": args.epochs,
            "window": adaptive.WINDOW,
            "probe_steps": adaptive.PROBE_STEPS,
            "first_estimate": adaptive.FIRST_ESTIMATE,
            "every": adaptive.EVERY,
            "hidden": [w.shape[1] for w, _ in ident.weights[:-1]],
        },
    }
    files.write_yaml(out / "config.yaml", cfg)
    files.write_json(out / "training.json", report, indent=2)
    print(
        f"Held-out vehicles ({len(test_rows)}): the student's stroke is the teacher's within "
        f"{report['amplitude_error_median']:.4f} rad (median; 90th percentile "
        f"{report['amplitude_error_p90']:.4f}) and {report['rate_error_median']:.3f} rad/s "
        f"(90th percentile {report['rate_error_p90']:.3f}); {report['seconds']:.0f} s -> {out}",
        flush=True,
    )
    return report
