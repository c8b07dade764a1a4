"""The kernel as a Stable-Baselines3 VecEnv (SB3 is imported only here).

SB3 resets an env in the step that ends its episode and hands the last observation over
in ``infos[i]["terminal_observation"]``; the kernel does exactly that (same-step autoreset),
so nothing is stepped twice and the terminal observation is the true last one.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker, TimeLimit
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
    VecEnvWrapper,
)

from roller_racer import goal_env
from roller_racer.env import (
    ENV_DEFAULTS,
    RollerRacerEnv,
    _as_actions,
    _Batch,
    _check_num_envs,
    _check_options,
    _check_seed,
    _fresh_seed,
    serialised,
)
from roller_racer.goal_env import GoalRewards
from roller_racer.params import Limits, RacerParams, check_real
from roller_racer.tasks import ENV_IDS, GOAL_TASKS, REGISTERED, TASKS


class _KernelVecEnv(VecEnv):
    """What the kernel's SB3 VecEnvs (``RollerRacerVecEnv``, the goal task's
    ``RollerRacerGoalVecEnv``) share: the checked reset options, the two halves of a step,
    frames, and ``get_attr``/``set_attr``/``env_method`` on the adapter itself (all envs
    share one configuration, so each answers once per requested index)."""

    _batch: _Batch
    _actions: np.ndarray | None

    @serialised
    def set_options(self, options: list[dict[str, Any]] | dict[str, Any] | None = None) -> None:
        """SB3's options for the next reset, checked now: these envs take no reset options,
        so any key is refused (a ValueError naming it; the options set before stay)."""
        for o in options if isinstance(options, list) else [options]:
            _check_options(o, (), f"{type(self).__name__}.reset")
        super().set_options(options)

    def _check_reset_options(self) -> None:
        """The options set through VecEnv's own attribute, checked at the reset."""
        for o in self._options:
            _check_options(o, (), f"{type(self).__name__}.reset")

    @serialised
    def step(self, actions: np.ndarray) -> VecEnvStepReturn:
        # both halves under one hold of the lock: another thread's actions cannot come in
        # between
        self.step_async(actions)
        return self.step_wait()

    @serialised
    def step_async(self, actions: np.ndarray) -> None:
        a = np.asarray(actions)
        if a.shape == (self.num_envs,):
            a = a.reshape(self.num_envs, 1)
        self._actions = _as_actions(a, (self.num_envs, 1), "actions")

    def close(self) -> None:
        pass

    @serialised
    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None] * self.num_envs
        return [self._batch.renderer.frame(self._batch.core, i) for i in range(self.num_envs)]

    @serialised
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self, attr_name)
        return [value for _ in self._get_indices(indices)]

    @serialised
    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if list(self._get_indices(indices)) != list(range(self.num_envs)):
            raise ValueError("the envs share one configuration: set_attr applies to all envs only")
        setattr(self, attr_name, value)

    @serialised
    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        method = getattr(self, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        return super()._get_indices(indices)

    @serialised
    def get_state(self) -> bytes:
        """The exact kernel state of all envs as bytes."""
        return self._batch.core.get_state()


class RollerRacerVecEnv(_KernelVecEnv):
    """``num_envs`` Roller Racers as one SB3 VecEnv, stepped by the Rust kernel.

    Takes the keywords of ``RollerRacerEnv`` plus ``env_id`` (the registered task whose
    keywords and episode length are the defaults: ``RollerRacer-v0``, ``RollerRacer-v1`` or
    ``RollerRacerRandom-v0``), ``max_episode_steps`` (default: the task's) and ``seed`` (the
    first reset's seed; env i gets seed + i). Works under VecNormalize and
    VecMonitor. ``get_attr`` and ``env_method`` act on this adapter (all envs share one
    configuration), answering once per requested index.
    """

    metadata: dict[str, Any]
    # set by _configure from the constructor's keywords
    params: RacerParams
    limits: Limits
    dt: float
    action_mode: str
    phase_clock: float | None

    def __init__(
        self,
        num_envs: int = 1,
        seed: int | None = None,
        max_episode_steps: int | None | str = REGISTERED,
        render_mode: str | None = None,
        env_id: str = ENV_IDS[0],
        **env_kwargs: Any,
    ) -> None:
        n = _check_num_envs(num_envs)
        if env_id not in TASKS:  # the built-in drive tasks and those tasks.register added
            raise ValueError(f"env_id must be one of {', '.join(TASKS)}, got {env_id!r}")
        spec = gym.spec(env_id)
        steps = spec.max_episode_steps if max_episode_steps == REGISTERED else max_episode_steps
        if isinstance(steps, str):
            raise ValueError(
                f"max_episode_steps must be an int >= 1, None or {REGISTERED!r}, got {steps!r}"
            )
        defaults = ENV_DEFAULTS
        unknown = set(env_kwargs) - set(defaults)
        if unknown:
            raise ValueError(f"unknown env keyword(s) {sorted(unknown)}")
        cfg = {**defaults, **spec.kwargs, **env_kwargs}
        first_seed = _fresh_seed() if seed is None else _check_seed(seed)
        self._batch = _Batch(
            self,
            {**cfg, "render_mode": render_mode},
            n,
            first_seed,
            max_episode_steps=steps,
            autoreset_mode="same_step",
        )
        self.env_kwargs = cfg
        self.max_episode_steps = steps
        super().__init__(n, self._batch.observation_space, self._batch.action_space)
        # SB3's VecEnv sets its own metadata; VecVideoRecorder reads render_fps from it
        self.metadata["render_fps"] = 1.0 / self.dt
        # like an env made by gym.make: the registered spec with this adapter's keywords
        self.env_id = env_id
        self.spec = dataclasses.replace(
            spec,
            kwargs={**cfg, "render_mode": render_mode},
            max_episode_steps=steps,
        )
        od = self._batch.obs_dim
        self._obs = np.zeros((n, od), dtype=np.float32)
        self._final = np.zeros((n, od), dtype=np.float32)
        self._rew = np.zeros(n)
        self._term = np.zeros(n, dtype=bool)
        self._trunc = np.zeros(n, dtype=bool)
        self._info = self._batch.info_buffer()
        self._actions: np.ndarray | None = None

    @serialised
    def reset(self) -> VecEnvObs:
        self._check_reset_options()
        self._batch.seed_each(self._seeds)
        self._reset_seeds()
        self._reset_options()
        self._batch.core.reset(self._obs, self._info)
        self._batch.renderer.reset(self._batch.positions(self._info))
        return self._obs.copy()

    @serialised
    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        self._batch.core.step(
            self._actions, self._obs, self._rew, self._term, self._trunc, self._info, self._final
        )
        self._actions = None
        dones = self._term | self._trunc
        if self.render_mode is not None:
            self._batch.renderer.record(self._batch.positions(self._info))
            if dones.any():
                self._batch.renderer.reset(np.zeros((self.num_envs, 2)), dones)
        infos = self._batch.info_dicts(self._info)
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = self._final[i].copy()
            infos[i]["TimeLimit.truncated"] = bool(self._trunc[i] and not self._term[i])
        return self._obs.copy(), self._rew.astype(np.float32), dones, infos

    @serialised
    def __getstate__(self) -> dict[str, Any]:
        # everything but the native core, which travels as its exact state
        state = {k: v for k, v in self.__dict__.items() if k != "_batch"}
        state["_batch"] = self._batch.getstate()
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        batch = state.pop("_batch")
        self.__init__(  # type: ignore[misc]
            state["num_envs"],
            seed=0,
            max_episode_steps=state["max_episode_steps"],
            render_mode=state["render_mode"],
            env_id=state.get("env_id", ENV_IDS[0]),
            **state["env_kwargs"],
        )
        self.__dict__.update(state)
        self._batch.setstate(batch)

    @serialised
    def env_params(self, index: int) -> dict[str, float]:
        """The parameters env ``index`` runs with now (per env under domain randomization)."""
        if isinstance(index, bool) or not isinstance(index, int | np.integer):
            raise TypeError(f"index must be an int, got {type(index).__name__}")
        if not 0 <= index < self.num_envs:
            raise ValueError(f"index must be in [0, {self.num_envs}), got {index}")
        return self._batch.core.env_params(int(index))

    @serialised
    def set_state(self, state: bytes) -> None:
        """Restores a state from get_state(); a foreign or corrupted one raises ValueError."""
        self._batch.core.set_state(state)
        self._batch.core.observe(self._obs)


class RollerRacerGoalVecEnv(GoalRewards, _KernelVecEnv):
    """``num_envs`` goal-reaching Roller Racers (``RollerRacerGoal-v0``) as one SB3 VecEnv,
    stepped by the kernel: Dict observations (``observation``, ``achieved_goal``,
    ``desired_goal``) for SB3's ``MultiInputPolicy``, and ``compute_reward`` through
    ``env_method`` for its ``HerReplayBuffer``.

    Takes the keywords of ``RollerRacerGoalEnv`` over those of the registered goal task
    ``env_id`` (default ``RollerRacerGoal-v0``; ``RollerRacerGoal-v1`` adds its phase clock),
    ``max_episode_steps`` (default: the task's, 3000) and ``seed`` (env i gets seed + i).
    Each info dict is the single goal env's (``goal``, ``distance``, ``is_success``,
    ``achieved_goal_before``, ...); at an episode's end it also has ``time_score`` (0 for an
    episode truncated short of its goal), ``terminal_observation`` (a Dict) and
    ``TimeLimit.truncated``. ``VecMonitor(venv, info_keywords=("is_success", "time_score"))``
    logs both per episode.
    """

    metadata: dict[str, Any]
    params: RacerParams
    limits: Limits
    dt: float
    action_mode: str
    phase_clock: float | None

    def __init__(
        self,
        num_envs: int = 1,
        seed: int | None = None,
        max_episode_steps: int | None | str = REGISTERED,
        render_mode: str | None = None,
        env_id: str = "RollerRacerGoal-v0",
        **env_kwargs: Any,
    ) -> None:
        n = _check_num_envs(num_envs)
        if env_id not in GOAL_TASKS:  # (with those tasks.register added)
            raise ValueError(f"env_id must be one of {', '.join(GOAL_TASKS)}, got {env_id!r}")
        task = GOAL_TASKS[env_id]
        steps = task.max_episode_steps if max_episode_steps == REGISTERED else max_episode_steps
        if isinstance(steps, str):
            raise ValueError(
                f"max_episode_steps must be an int >= 1, None or {REGISTERED!r}, got {steps!r}"
            )
        unknown = set(env_kwargs) - set(goal_env.GOAL_ENV_DEFAULTS)
        if unknown:
            raise ValueError(f"unknown env keyword(s) {sorted(unknown)}")
        local = {**goal_env.GOAL_ENV_DEFAULTS, **task.kwargs, **env_kwargs}
        local["render_mode"] = render_mode
        args, cfg = goal_env._config(local, "render_mode")
        first_seed = _fresh_seed() if seed is None else _check_seed(seed)
        self._batch = _Batch(
            self, cfg, n, first_seed, max_episode_steps=steps, autoreset_mode="same_step"
        )
        self.goal_reward, self.goal_radius = args["goal_reward"], float(args["goal_radius"])
        self.env_kwargs = {k: v for k, v in args.items() if k != "render_mode"}
        self.max_episode_steps = steps
        obs_space, act_space = goal_env._spaces(self._batch)
        super().__init__(n, obs_space, act_space)
        self.metadata["render_fps"] = 1.0 / self.dt
        od = self._batch.obs_dim
        self._obs = np.zeros((n, od), dtype=np.float32)
        self._final = np.zeros((n, od), dtype=np.float32)
        self._rew = np.zeros(n)
        self._term = np.zeros(n, dtype=bool)
        self._trunc = np.zeros(n, dtype=bool)
        self._info = self._batch.info_buffer()
        self._actions: np.ndarray | None = None

    def _dict_obs(self, obs: np.ndarray, info: np.ndarray) -> dict[str, np.ndarray]:
        return {k: v.copy() for k, v in goal_env._observations(obs, info).items()}

    def _infos(self, info: np.ndarray) -> list[dict[str, Any]]:
        g = goal_env
        rows = info.T
        out = []
        for r in rows:
            d: dict[str, Any] = {
                "x": float(r[g._X]),
                "y": float(r[g._Y]),
                "reward_ctrl": float(r[g._CTRL]),
                "numerical_failure": bool(r[g._FAIL] != 0.0),
                "goal": r[g._GOAL].copy(),
                "distance": float(r[g._DIST]),
                "is_success": bool(r[g._SUCCESS] != 0.0),
                "achieved_goal_before": r[g._BEFORE].copy(),
            }
            if np.isfinite(r[g._TIME]):
                d["time_score"] = float(r[g._TIME])
            out.append(d)
        return out

    @serialised
    def reset(self) -> VecEnvObs:
        self._check_reset_options()
        self._batch.seed_each(self._seeds)
        self._reset_seeds()
        self._reset_options()
        self._batch.core.reset(self._obs, self._info)
        self._batch.renderer.reset(self._batch.positions(self._info))
        return self._dict_obs(self._obs, self._info)

    @serialised
    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        core = self._batch.core
        core.step(
            self._actions, self._obs, self._rew, self._term, self._trunc, self._info, self._final
        )
        self._actions = None
        dones = self._term | self._trunc
        if self.render_mode is not None:
            self._batch.renderer.record(self._batch.positions(self._info))
            if dones.any():
                self._batch.renderer.reset(np.zeros((self.num_envs, 2)), dones)
        infos = self._infos(self._info)  # the last step's, for the envs that ended too
        if dones.any():
            final = self._dict_obs(self._final, self._info)
            core.reset_info(self._info, dones)  # the new episodes' goals, for the obs
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = {k: v[i] for k, v in final.items()}
                infos[i]["TimeLimit.truncated"] = bool(self._trunc[i] and not self._term[i])
        return self._dict_obs(self._obs, self._info), self._rew.astype(np.float32), dones, infos

    @serialised
    def __getstate__(self) -> dict[str, Any]:
        state = {k: v for k, v in self.__dict__.items() if k != "_batch"}
        state["_batch"] = self._batch.getstate()
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        batch = state.pop("_batch")
        self.__init__(  # type: ignore[misc]
            state["num_envs"],
            seed=0,
            max_episode_steps=state["max_episode_steps"],
            render_mode=state["render_mode"],
            **state["env_kwargs"],
        )
        self.__dict__.update(state)
        self._batch.setstate(batch)

    @serialised
    def set_state(self, state: bytes) -> None:
        """Restores a state from get_state(); a foreign or corrupted one raises ValueError."""
        self._batch.core.set_state(state)
        self._batch.core.observe(self._obs)
        self._batch.core.reset_info(self._info, np.ones(self.num_envs, dtype=bool))


# the wrappers gym.make and make_vec_env put around an env; any other one (the zoo's
# env_wrapper) cannot be applied to the envs of one native VecEnv
_KNOWN = (Monitor, TimeLimit, OrderEnforcing, PassiveEnvChecker)


def native_vec_env(env_fns: Sequence[Callable[[], gym.Env]], **vec_env_kwargs: Any) -> VecEnv:
    """A VecEnv of the envs ``env_fns`` make, for SB3's ``make_vec_env(...,
    vec_env_cls=native_vec_env)`` (and rl-zoo3's hook, ``roller_racer.lab.zoo``): one
    ``RollerRacerVecEnv`` (``RollerRacerGoalVecEnv`` for goal envs) under a VecMonitor where
    they are RollerRacer envs (the first is built to read its keywords, time limit and
    Monitor file, then closed), else the DummyVecEnv ``make_vec_env`` would have built."""
    first = env_fns[0]()
    env: Any = first
    monitor: Monitor | None = None
    max_episode_steps: int | None = None
    while isinstance(env, gym.Wrapper):
        if isinstance(env, Monitor):
            monitor = env
        elif isinstance(env, TimeLimit):
            max_episode_steps = env._max_episode_steps
        elif not isinstance(env, _KNOWN):
            if isinstance(env.unwrapped, RollerRacerEnv | goal_env.RollerRacerGoalEnv):
                raise ValueError(
                    f"native_vec_env: the native VecEnv cannot apply the per-env wrapper "
                    f"{type(env).__name__} (the zoo's env_wrapper); build a DummyVecEnv (in the "
                    "zoo: --gym-packages roller_racer)"
                )
            break
        env = env.env
    goal = isinstance(env, goal_env.RollerRacerGoalEnv)
    if not (goal or isinstance(env, RollerRacerEnv)):
        return DummyVecEnv([lambda: first, *env_fns[1:]], **vec_env_kwargs)
    if vec_env_kwargs:
        raise ValueError(f"native_vec_env: unexpected vec_env_kwargs {sorted(vec_env_kwargs)}")
    kwargs: dict[str, Any] = dict(env._init_kwargs)
    filename = info_keywords = None
    if monitor is not None:
        info_keywords = monitor.info_keywords
        writer = monitor.results_writer
        if writer is not None:
            filename = writer.file_handler.name
    first.close()  # closes its monitor file: the VecMonitor writes it anew
    if goal:  # the goal task's SB3 VecEnv (Dict observations, compute_reward for HER)
        spec_id = first.spec.id if first.spec is not None else None
        goal_venv = RollerRacerGoalVecEnv(
            len(env_fns),
            max_episode_steps=max_episode_steps,
            render_mode=kwargs.pop("render_mode"),
            env_id=spec_id if spec_id in GOAL_TASKS else "RollerRacerGoal-v0",
            **kwargs,
        )
        return VecMonitor(goal_venv, filename=filename, info_keywords=info_keywords or ())
    venv = RollerRacerVecEnv(
        len(env_fns),
        max_episode_steps=max_episode_steps,
        env_id=first.spec.id if first.spec is not None and first.spec.id in TASKS else ENV_IDS[0],
        render_mode=kwargs.pop("render_mode"),
        **kwargs,
    )
    return VecMonitor(venv, filename=filename, info_keywords=info_keywords or ())


class TimedVecEnv(VecEnvWrapper):
    """Adds up the wall time spent in the wrapped VecEnv's ``reset``, ``step_async`` and
    ``step_wait`` (``seconds``), and counts the env steps (``steps``): the env's share of a
    training run's wall time."""

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self.seconds = 0.0
        self.steps = 0

    def reset(self) -> VecEnvObs:
        t0 = time.perf_counter()
        obs = self.venv.reset()
        self.seconds += time.perf_counter() - t0
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        t0 = time.perf_counter()
        self.venv.step_async(actions)
        self.seconds += time.perf_counter() - t0

    def step_wait(self) -> VecEnvStepReturn:
        t0 = time.perf_counter()
        out = self.venv.step_wait()
        self.seconds += time.perf_counter() - t0
        self.steps += self.num_envs
        return out


class BoundRewardScale(VecEnvWrapper):
    """Divides each env's reward by its vehicle's own bound: the kernel's ``info["bound"]``,
    what the env's score divides by (the speed of the vehicle's best stroke, or of its best
    waisted stroke with ``bound_gait="waisted"``), floored at ``floor`` m/s. Under domain
    randomisation the vehicles' bounds range over an order of magnitude (0.2-6.4 m/s at
    +-10%); in these units every vehicle's return says how close to its own best the policy
    drives it, so the slow vehicles weigh as much as the fast ones, and the reward rate is
    the score's (less the control cost). The env must measure its bound (``score_from`` or
    ``min_bound`` set, as on every scored task). The kernel measures it at each reset, for
    the vehicle the reset drew; with the same-step autoreset, the step that ends an episode
    is still divided by the old vehicle's bound. A training device: the policy does not see
    the bound."""

    def __init__(self, venv: VecEnv, floor: float = 0.3) -> None:
        super().__init__(venv)
        self.floor = check_real(floor, "floor (m/s)", 0.0, low_open=True)
        base = venv.unwrapped
        if isinstance(base, RollerRacerVecEnv):
            batches = [base._batch]
        elif isinstance(base, DummyVecEnv) and all(
            isinstance(e.unwrapped, RollerRacerEnv) for e in base.envs
        ):  # make_vec_env's default, as rl-zoo3's enjoy builds it
            batches = [e.unwrapped._batch for e in base.envs]  # type: ignore[attr-defined]
        else:
            raise TypeError(
                "BoundRewardScale wraps a RollerRacerVecEnv or a DummyVecEnv of "
                f"RollerRacerEnvs, not {type(base).__name__}"
            )
        if not all(b.measures_bound for b in batches):
            raise ValueError(
                "BoundRewardScale divides by the bound the env measures: set score_from or "
                "min_bound (as the scored tasks, RollerRacerRandom-v1 among them, do)"
            )
        self._batches = batches
        self.bound = np.ones(self.num_envs)

    def _bounds(self) -> np.ndarray:
        """Each env's bound now (the kernel's, as its info reports it)."""
        return np.concatenate([b.core.bounds() for b in self._batches])

    def reset(self) -> VecEnvObs:
        obs = self.venv.reset()
        self.bound = np.maximum(self._bounds(), self.floor)
        return obs

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, done, infos = self.venv.step_wait()
        reward = (reward / self.bound).astype(reward.dtype)  # the env's float32 rewards
        if done.any():  # the new vehicles' bounds
            self.bound[done] = np.maximum(self._bounds()[done], self.floor)
        return obs, reward, done, infos


class NormalizedPolicy:
    """A trained SB3 model with its VecNormalize observation statistics, as a policy with
    SB3's ``predict`` signature for unnormalised observations (for ``steady_speed`` and the
    analysis tools). The statistics are frozen: predicting never updates them.

    A model trained on stacked frames (``frame_stack: k`` of a config: SB3's
    ``VecFrameStack`` over the ``VecNormalize``, as rl-zoo3 stacks them) takes the env's
    plain observations here: the last k normalised observations of each env are the
    ``state`` that ``predict`` returns and takes back, zeroed where ``episode_start`` is
    set, as ``VecFrameStack`` zeroes them at a reset. k is the model's observation size over
    the env's, found at the first call.

    The measurements predict one step at a time, tens of thousands of times, so ``predict``
    takes SB3's own path without its per-call overhead: it switches the policy to eval mode
    only when it is not already there (the model may train between calls), and calls the
    policy's ``_predict`` under ``no_grad``, then clips or unscales the actions as
    ``BasePolicy.predict`` does. A recurrent policy (``ppo_lstm``: sb3-contrib's
    ``RecurrentPPO``) and its LSTM state go through ``model.predict``."""

    def __init__(self, model: Any, vecnormalize: Any | None) -> None:
        self.model = model
        self.vecnormalize = vecnormalize

    def frames(self, obs_dim: int) -> int:
        """How many frames of ``obs_dim`` observations the model takes at once."""
        (size,) = self.model.policy.observation_space.shape
        if obs_dim < 1 or size % obs_dim:
            raise ValueError(
                f"the model takes observations of size {size}, not a stack of frames of "
                f"{obs_dim}: was it trained on this env?"
            )
        return size // obs_dim

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        if isinstance(observation, Mapping):  # a goal env's Dict: SB3's own path
            d = {k: np.asarray(v, dtype=np.float32) for k, v in observation.items()}
            if self.vecnormalize is not None:
                d = self.vecnormalize.normalize_obs(d)
            return self.model.predict(
                d, state=state, episode_start=episode_start, deterministic=deterministic
            )
        obs = np.asarray(observation, dtype=np.float32)
        if self.vecnormalize is not None:
            shape = self.vecnormalize.observation_space.shape
            if obs.shape[-1:] != shape:
                raise ValueError(
                    f"observations of shape {obs.shape}: the VecNormalize statistics are "
                    f"of observations of shape {shape}"
                )
            obs = self.vecnormalize.normalize_obs(obs).astype(np.float32)
        policy = self.model.policy
        recurrent = getattr(policy, "lstm_actor", None) is not None  # sb3-contrib's LSTM
        if (
            recurrent
            or not hasattr(policy, "_predict")
            or (state is not None and not isinstance(state, np.ndarray))
        ):
            return self.model.predict(
                obs, state=state, episode_start=episode_start, deterministic=deterministic
            )
        od = obs.shape[-1]
        k = self.frames(od)
        single = obs.ndim == 1
        rows = obs.reshape(-1, od)
        if k == 1:
            return self._act(rows, single, deterministic), None
        n = rows.shape[0]
        stack = np.zeros((n, k * od), np.float32)
        if state is not None:
            if state.shape != stack.shape:
                raise ValueError(
                    f"state must be the stack of {k} frames of {n} env(s), shape "
                    f"{stack.shape}, got {state.shape}"
                )
            stack[:, :-od] = state[:, od:]
        if episode_start is not None:
            stack[np.asarray(episode_start, dtype=bool).reshape(n)] = 0.0
        stack[:, -od:] = rows
        return self._act(stack, single, deterministic), stack

    def _act(self, obs: np.ndarray, single: bool, deterministic: bool) -> np.ndarray:
        import torch as th

        policy = self.model.policy
        if policy.training:
            policy.set_training_mode(False)
        if is_jax_policy(policy):  # SBX's: its own predict, jit-compiled, takes numpy
            actions, _ = policy.predict(obs, deterministic=deterministic)
            return actions.squeeze(axis=0) if single else actions
        space = policy.action_space
        with th.no_grad():
            t = th.as_tensor(obs).to(policy.device)
            actions = policy._predict(t, deterministic=deterministic)
        actions = actions.cpu().numpy().reshape((-1, *space.shape))
        if policy.squash_output:
            actions = policy.unscale_action(actions)
        else:
            actions = np.clip(actions, space.low, space.high)
        return actions.squeeze(axis=0) if single else actions


def is_jax_policy(policy: Any) -> bool:
    """Whether ``policy`` is an SBX (JAX) policy: it keeps its parameters in flax train
    states (``actor_state``) and acts through jit-compiled functions, not torch modules."""
    return hasattr(policy, "actor_state") and hasattr(policy, "select_action")


#: How an SBX model's networks start (a config's ``init``, the sbx backend's off-policy
#: algorithms): ``flax``, SBX's own (flax's Dense: LeCun-normal kernels, zero biases), or
#: ``torch``, PyTorch's ``nn.Linear`` default (kernel and bias uniform within
#: +-1/sqrt(fan_in)), which is how SB3's SAC, TD3, TQC and CrossQ networks start.
INITS = ("flax", "torch")
#: How the sbx backend's PPO clips its gradients (a config's ``grad_clip``): ``separate``,
#: SBX's (each network's gradient to ``max_grad_norm`` on its own), or ``joint``, SB3's (one
#: norm over the actor's and the critic's: ``roller_racer.jax_policies.JointClipPPO``).
GRAD_CLIPS = ("separate", "joint")
#: (``torch_init`` and ``jax_compilation_cache``, which these settings call, are in
#: ``roller_racer.jax_policies``: they need the sbx extra.)


#: The algorithms of ``roller-racer train``: SB3's, and sb3-contrib's (the ``benchmark`` extra).
ALGOS = ("ppo", "a2c", "sac", "td3", "tqc", "crossq", "ppo_lstm")
#: The learners a config can train with: ``sb3`` (PyTorch: SB3 and sb3-contrib) and ``sbx``
#: (JAX: SBX, ``sbx-rl``, the ``sbx`` extra), which has these of ALGOS.
BACKENDS = ("sb3", "sbx")
SBX_ALGOS = ("ppo", "sac", "td3", "tqc", "crossq")
_CLASSES = {
    "ppo": ("stable_baselines3", "PPO"),
    "a2c": ("stable_baselines3", "A2C"),
    "sac": ("stable_baselines3", "SAC"),
    "td3": ("stable_baselines3", "TD3"),
    "tqc": ("sb3_contrib", "TQC"),
    "crossq": ("sb3_contrib", "CrossQ"),
    # rl-zoo3's name for sb3-contrib's RecurrentPPO (an LSTM in the actor and the critic)
    "ppo_lstm": ("sb3_contrib", "RecurrentPPO"),
}


def check_backend(backend: Any) -> str:
    """``backend`` if it is one of BACKENDS, else a ValueError naming them."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    return str(backend)


def algorithm_class(algo: str, backend: str = "sb3") -> type[BaseAlgorithm]:
    """The class of an algorithm name of ``ALGOS`` on a backend of ``BACKENDS``; ValueError
    for any other name, for an algorithm SBX does not have (``SBX_ALGOS``), for sb3-contrib's
    algorithms without sb3-contrib, and for the ``sbx`` backend without ``sbx-rl``."""
    import importlib

    if algo not in _CLASSES:
        raise ValueError(f"algo must be one of {ALGOS}, got {algo!r}")
    if check_backend(backend) == "sbx":
        if algo not in SBX_ALGOS:
            raise ValueError(
                f"{algo} has no SBX counterpart: the sbx backend trains {', '.join(SBX_ALGOS)}"
            )
        try:
            sbx = importlib.import_module("sbx")
        except ImportError:
            raise ValueError(
                "the sbx backend needs sbx-rl: pip install 'roller-racer[sbx]'"
            ) from None
        jax_cls: type[BaseAlgorithm] = getattr(sbx, _CLASSES[algo][1])
        return jax_cls
    module, name = _CLASSES[algo]
    try:
        cls: type[BaseAlgorithm] = getattr(importlib.import_module(module), name)
    except ImportError:
        raise ValueError(
            f"{algo} needs sb3-contrib: pip install 'roller-racer[benchmark]'"
        ) from None
    return cls


#: SB3 (2.9) warns, loading a model trained with n-step returns, that its saved
#: NStepReplayBuffer class makes ``n_steps`` be ignored. That is not so: the saved buffer
#: keywords carry n_steps and gamma, and the loaded model has its n-step setting (tested).
#: The warning is about SB3's own save format, not anything the user did, so the project's
#: loaders (``load_policy``, and rl-zoo3's through ``roller_racer.lab.zoo``) leave it out.
NSTEP_LOAD_WARNING = (
    r"`n_steps=\d+` is ignored because a custom `replay_buffer_class` \(`NStepReplayBuffer`\)"
)


def _brief(e: BaseException) -> str:
    """An exception as a short phrase for a one-line error."""
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text[:200]}" if text else type(e).__name__


def load_policy(
    model_path: str,
    vecnormalize_path: str | None,
    algo: str,
    env_kwargs: dict[str, Any] | None = None,
    goal: bool = False,
    backend: str = "sb3",
    env_id: str | None = None,
) -> NormalizedPolicy:
    """Loads a saved SB3 model, or an SBX one with ``backend="sbx"`` (and its VecNormalize
    statistics, for an env built with ``env_kwargs``: a goal env with ``goal``, of the goal
    task ``env_id``, whose keywords can change the observation's size) as a
    NormalizedPolicy; a file that is not one is a ValueError naming it.

    Both files are unpickled: SB3's zip holds cloudpickled entries (schedules, spaces) and
    ``vecnormalize.pkl`` is a pickle. Loading an agent from a folder runs code its author
    could have put there: load only agents from sources you trust."""
    from stable_baselines3.common.vec_env import VecNormalize

    # a model trained with HER's buffer asks for an env at loading, to build that buffer:
    # one that only drives gets a one-transition plain buffer instead
    driving: dict[str, Any] = {
        "buffer_size": 1,
        "replay_buffer_class": None,
        "replay_buffer_kwargs": {},
    }
    cls = algorithm_class(algo, backend)  # (its own ValueError: no such algo, no sbx-rl)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=NSTEP_LOAD_WARNING)
        try:
            model = cls.load(model_path, device="cpu", custom_objects=driving if goal else None)
        except Exception as e:  # SB3 raises what its zip, pickle and torch readers raise
            what = f"{algo} model" if backend == "sb3" else f"{backend} {algo} model"
            raise ValueError(f"{model_path}: not a loadable {what} ({_brief(e)})") from None
    vn = None
    if vecnormalize_path is not None:
        env: VecEnv = (
            RollerRacerGoalVecEnv(1, env_id=env_id or "RollerRacerGoal-v0", **(env_kwargs or {}))
            if goal
            else RollerRacerVecEnv(1, **(env_kwargs or {}))
        )
        try:
            vn = VecNormalize.load(vecnormalize_path, env)
        except Exception as e:  # an unpickling error can be of any type
            raise ValueError(
                f"{vecnormalize_path}: not VecNormalize statistics ({_brief(e)})"
            ) from None
        if not isinstance(vn, VecNormalize):
            raise ValueError(f"{vecnormalize_path}: holds a {type(vn).__name__}, not VecNormalize")
        shape = getattr(getattr(vn, "obs_rms", None), "mean", np.zeros(0)).shape
        if vn.norm_obs and not goal and shape != env.observation_space.shape:
            raise ValueError(
                f"{vecnormalize_path}: statistics of observations of shape {shape}, but the "
                f"agent's env observes {env.observation_space.shape}: another env's file"
            )
        vn.training = False
        vn.norm_reward = False
    return NormalizedPolicy(model, vn)
