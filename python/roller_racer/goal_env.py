"""The goal-reaching Roller Racer: a Gymnasium goal env and its native vector env.

The same kernel as the nominal envs (``roller_racer.env``): each env of a batch draws a goal
at its reset, from its own random stream, and the kernel computes the reward, the end of
the episode on reaching the goal, and the goal's info rows. This file holds the goal env
convention of Gymnasium-Robotics: a Dict observation with ``observation``,
``achieved_goal`` and ``desired_goal``, and a vectorised ``compute_reward`` that gives the
step's reward again for any desired goal (so that SB3's ``HerReplayBuffer`` can relabel).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from roller_racer.env import (
    _DEFAULTS,
    ENV_DEFAULTS,
    GOAL_DEFAULTS,
    GOAL_INFO_FIELDS,
    INFO_FIELDS,
    _as_actions,
    _Batch,
    _check_options,
    _check_seed,
    _fresh_seed,
    _vector_episodes,
    _VectorFace,
    serialised,
)
from roller_racer.params import Limits, RacerParams

#: The nominal env's keywords the goal envs fix: the observation's heading and the goal are
#: in the episode's start frame (``reward_axis="start_heading"``, which makes
#: ``heading_tau`` moot), and the task has no forward score.
FIXED: dict[str, Any] = {
    "reward_axis": "start_heading",
    "heading_tau": _DEFAULTS["heading_tau"],
    "score_from": None,
    "score_axis": _DEFAULTS["score_axis"],
    "score_bound": _DEFAULTS["score_bound"],
    "bound_gait": _DEFAULTS["bound_gait"],
}
#: The goal envs' keywords: the nominal env's but those of FIXED, then the goal's.
GOAL_ENV_DEFAULTS: dict[str, Any] = {
    **{k: v for k, v in ENV_DEFAULTS.items() if k not in FIXED},
    **GOAL_DEFAULTS,
    "goal_reward": "dense",
}
#: the goal's rewards
GOAL_REWARDS = ("dense", "sparse")

_X, _Y, _CTRL, _FAIL = (
    INFO_FIELDS.index(f) for f in ("x", "y", "reward_ctrl", "numerical_failure")
)
_G = {f: len(INFO_FIELDS) + k for k, f in enumerate(GOAL_INFO_FIELDS)}
_GOAL = [_G["goal_x"], _G["goal_y"]]
_ACHIEVED = [_G["achieved_x"], _G["achieved_y"]]
_BEFORE = [_G["before_x"], _G["before_y"]]
_DESIRED = [_G["desired_x"], _G["desired_y"]]
_DIST, _SUCCESS, _TIME = _G["distance"], _G["is_success"], _G["time_score"]


def _config(local: dict[str, Any], *others: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """A goal env constructor's arguments by name (from its ``locals()``: the goal env
    keywords and ``others``) and the kernel's configuration (with FIXED); a goal reward
    other than "dense" or "sparse" is a ValueError."""
    args = {k: local[k] for k in (*GOAL_ENV_DEFAULTS, *others)}
    if args["goal_reward"] not in GOAL_REWARDS:
        raise ValueError(
            f"goal_reward must be 'dense' or 'sparse' (a goal env has a goal), "
            f"got {args['goal_reward']!r}"
        )
    batch = ("num_envs", "max_episode_steps", "autoreset_mode")
    cfg = {k: v for k, v in args.items() if k not in batch}
    return args, {**cfg, **FIXED}


def _spaces(batch: _Batch) -> tuple[spaces.Dict, spaces.Box]:
    goal = spaces.Box(-np.inf, np.inf, shape=(2,), dtype=np.float64)
    obs = spaces.Dict(
        {"observation": batch.observation_space, "achieved_goal": goal, "desired_goal": goal}
    )
    return obs, batch.action_space


def _observations(obs: np.ndarray, info: np.ndarray) -> dict[str, np.ndarray]:
    """The Dict observations of a batch, (n, ...) arrays: the kernel's observation rows and
    the goal's rows of its info buffer."""
    return {
        "observation": obs,
        "achieved_goal": np.ascontiguousarray(info[_ACHIEVED].T),
        "desired_goal": np.ascontiguousarray(info[_DESIRED].T),
    }


#: what compute_reward says where the dense reward is not given the steps' info
_NEEDS_INFO = (
    "the dense goal reward (the progress since the step's start) needs each step's info, "
    "with {key!r}; SB3's HerReplayBuffer passes it with "
    "replay_buffer_kwargs=dict(copy_info_dict=True) (the sparse reward needs none)"
)


def _info_field(info: Any, key: str) -> np.ndarray:
    """One field of the info ``compute_reward`` is given: one info dict (a single env's, or a
    vector env's dict of arrays) or a sequence of info dicts (SB3's replay buffer)."""
    try:
        if isinstance(info, Mapping):
            return np.asarray(info[key], dtype=np.float64)
        return np.asarray([i[key] for i in info], dtype=np.float64)
    except (KeyError, TypeError):
        raise ValueError(_NEEDS_INFO.format(key=key)) from None


def _goal_array(goal: Any, name: str) -> np.ndarray:
    """``goal`` as a float64 array of shape (..., 2) of finite numbers, or a ValueError
    naming ``name`` and what is wrong."""
    try:
        a = np.asarray(goal, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of (x, y) pairs, got {goal!r}") from None
    if a.ndim == 0 or a.shape[-1] != 2:
        raise ValueError(f"{name} must be an array of (x, y) pairs, shape (..., 2), got {a.shape}")
    if not np.isfinite(a).all():
        bad = np.argwhere(~np.isfinite(a))[0]
        raise ValueError(
            f"{name} must be finite, got {a[tuple(bad)]} at index {tuple(int(i) for i in bad)}"
        )
    return a


def goal_reward(
    achieved_goal: Any,
    desired_goal: Any,
    info: Any,
    *,
    reward: str,
    radius: float,
    dt: float,
) -> np.ndarray:
    """The reward of steps that ended at ``achieved_goal`` with ``desired_goal`` as goal
    (both in the episode's start frame, shape (..., 2)), as the kernel computes it, to the
    bit: dense, the decrease of the distance to the goal since the step's start
    (``info["achieved_goal_before"]``) per second plus ``info["reward_ctrl"]``; sparse, -1
    farther than ``radius`` and 0 within it (a function of the goals alone: ``info`` is not
    read). A goal that is not an array of (x, y) pairs of finite numbers, or goals of
    shapes that do not broadcast, is a ValueError naming it."""
    a = _goal_array(achieved_goal, "achieved_goal")
    g = _goal_array(desired_goal, "desired_goal")
    try:
        np.broadcast_shapes(a.shape, g.shape)
    except ValueError:
        raise ValueError(
            f"achieved_goal {a.shape} and desired_goal {g.shape}: shapes that do not broadcast"
        ) from None

    def dist(p: np.ndarray) -> np.ndarray:  # the kernel's operations, in its order
        dx, dy = g[..., 0] - p[..., 0], g[..., 1] - p[..., 1]
        return np.sqrt(dx * dx + dy * dy)

    d = dist(a)
    if reward == "dense":
        before = _info_field(info, "achieved_goal_before")
        return (dist(before) - d) / dt + _info_field(info, "reward_ctrl")
    return -(d > radius).astype(np.float64)


class GoalRewards:
    """``compute_reward`` of the goal envs (each face of the goal task: the single env, the
    vector env and SB3's VecEnv), from their ``goal_reward``, ``goal_radius`` and ``dt``."""

    goal_reward: str
    goal_radius: float
    dt: float

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> np.ndarray:
        """The rewards of steps that ended at ``achieved_goal`` with ``desired_goal`` as
        goal, (..., 2) arrays in the start frame, and ``info`` the steps' info (one dict, or
        a sequence of them): the step's own reward where the goal is the episode's."""
        return goal_reward(
            achieved_goal,
            desired_goal,
            info,
            reward=self.goal_reward,
            radius=self.goal_radius,
            dt=self.dt,
        )


class RollerRacerGoalEnv(GoalRewards, gym.Env[dict[str, np.ndarray], np.ndarray]):
    """
    ## Description

    The Roller Racer of `RollerRacerEnv` sent to a goal: each episode draws a goal at a
    distance within [`goal_min_distance`, `goal_max_distance`] (5 to 20 m) of the hinge P, in
    any direction, both uniform; the episode ends when P comes within `goal_radius` (0.5 m)
    of it. The vehicle steers by the hinge's mean angle: a stroke about an offset phi0 drifts
    along a circle (the paper's periodic solution for phi0 != 0). A goal env in
    Gymnasium-Robotics' convention, so that SB3's `HerReplayBuffer` works unchanged.

    Goals are in the episode's *start frame*, the frame of platform 1 at the reset: origin
    at P's start, x along the heading the episode started with. The observation's heading
    (values 4-5) is the heading turned since the reset, in the same frame.

    ## Action Space

    As `RollerRacerEnv`: `Box(-1, 1, (1,), float32)`, the hinge's rate (or, with
    `action_mode="position"`, its target angle).

    ## Observation Space

    `Dict`:

    | Key | Space | Meaning |
    |---|---|---|
    | `observation` | `Box(float32)`, 6 (8 with a phase clock) | as `RollerRacerEnv` (*) |
    | `achieved_goal` | `Box(-inf, inf, (2,), float64)` | P in the start frame (m) |
    | `desired_goal` | `Box(-inf, inf, (2,), float64)` | the goal in the start frame (m) |

    (*) with its heading (values 4-5) relative to the start heading.

    ## Rewards

    - `goal_reward="dense"` (the default): the progress toward the goal, the decrease of P's
      distance to it over the step, per second (m/s), plus `reward_ctrl`.
    - `goal_reward="sparse"`: -1 at every step that ends farther from the goal than
      `goal_radius`, 0 at the step that reaches it (Gymnasium-Robotics' sparse reward, with
      no control cost: a function of the goals alone).

    `reward_ctrl` is -`ctrl_cost_weight` * a^2. `compute_reward(achieved_goal, desired_goal,
    info)` gives the same rewards, to the bit, for arrays of goals and the steps' info (one
    info dict, a vector env's, or a sequence of them). The sparse reward does not read the
    info, so SB3's `HerReplayBuffer` relabels it as it is; the dense one needs
    `achieved_goal_before` and `reward_ctrl` from it, which the buffer passes with
    `copy_info_dict=True`.

    `info` carries `x`, `y` (P in the world), `reward_ctrl`, `numerical_failure`, `goal` (the
    goal in the world), `distance` (P to the goal, m), `is_success`, `achieved_goal_before`
    (P in the start frame at the step's start, for the dense reward) and, at the end of an
    episode that reached the goal, `time_score`: the distance to the goal at the reset over
    the bound (the configured vehicle's best stroke speed), divided by the time taken. 1
    would be a straight line at the bound's speed from the first step, which no policy can
    drive: a stroke builds its speed from rest and a goal off the heading needs a turn. An
    episode that does not reach its goal scores 0 (the vector env reports the 0 at its
    truncation; a single env cannot see the TimeLimit that truncates it).

    ## Starting State

    As `RollerRacerEnv` (at rest at the origin, with the reset noise on phi, v1 and psi),
    then the goal, drawn from the env's own random stream after the reset's other draws.

    ## Episode End

    Termination when P comes within `goal_radius` of the goal (`is_success`), or on a
    non-finite state (`numerical_failure`); truncation at the registered id's time limit.

    ## Arguments

    Those of `RollerRacerEnv` but `reward_axis`, `heading_tau`, `score_from`, `score_axis`,
    `score_bound` and `bound_gait` (the axis is the start heading, and the task has no
    forward score), and:

    | Argument | Default | Meaning |
    |---|---|---|
    | `goal_reward` | `"dense"` | `"dense"` (progress toward the goal) or `"sparse"` |
    | `goal_min_distance` | `5.0` | the nearest a goal is drawn (m), beyond `goal_radius` |
    | `goal_max_distance` | `20.0` | the farthest a goal is drawn (m) |
    | `goal_radius` | `0.5` | how near P must come to the goal (m) |

    ```python
    env = gym.make("RollerRacerGoal-v0")
    ```

    ## Version History

    * v0: initial version.
    * v1: the phase clock on (`phase_clock=0.4867`, observations 6-7), as the committed
      agents were trained.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}
    params: RacerParams
    limits: Limits
    dt: float
    action_mode: str
    phase_clock: float | None

    def __init__(
        self,
        params: RacerParams | dict[str, float] | None = None,
        limits: Limits | dict[str, float] | None = None,
        dynamics: str = _DEFAULTS["dynamics"],
        dt: float = _DEFAULTS["dt"],
        substeps: int = _DEFAULTS["substeps"],
        action_mode: str = _DEFAULTS["action_mode"],
        ctrl_cost_weight: float = _DEFAULTS["ctrl_cost_weight"],
        reset_noise_scale: float = _DEFAULTS["reset_noise_scale"],
        phase_clock: float | None = None,
        domain_randomization: float | dict[str, float] | None = None,
        min_bound: float | None = None,
        phi_offset: float = _DEFAULTS["phi_offset"],
        phi_offset_spread: float = _DEFAULTS["phi_offset_spread"],
        backlash: float = _DEFAULTS["backlash"],
        obs_noise: float = _DEFAULTS["obs_noise"],
        action_delay: int = _DEFAULTS["action_delay"],
        goal_reward: str = "dense",
        goal_min_distance: float = _DEFAULTS["goal_min_distance"],
        goal_max_distance: float = _DEFAULTS["goal_max_distance"],
        goal_radius: float = _DEFAULTS["goal_radius"],
        render_mode: str | None = None,
    ) -> None:
        self._init_kwargs, cfg = _config(locals(), "render_mode")
        self._batch = _Batch(
            self, cfg, 1, _fresh_seed(), max_episode_steps=None, autoreset_mode="disabled"
        )
        self.goal_reward, self.goal_radius = goal_reward, float(goal_radius)
        obs_space, self.action_space = _spaces(self._batch)
        self.observation_space = obs_space  # type: ignore[assignment]
        self._obs = np.zeros((1, self._batch.obs_dim), dtype=np.float32)
        self._rew = np.zeros(1)
        self._term = np.zeros(1, dtype=bool)
        self._trunc = np.zeros(1, dtype=bool)
        self._info = self._batch.info_buffer()

    def _observation(self) -> dict[str, np.ndarray]:
        return {k: v[0].copy() for k, v in _observations(self._obs, self._info).items()}

    def _info_dict(self) -> dict[str, Any]:
        row = self._info[:, 0]
        d: dict[str, Any] = {
            "x": float(row[_X]),
            "y": float(row[_Y]),
            "reward_ctrl": float(row[_CTRL]),
            "numerical_failure": bool(row[_FAIL] != 0.0),
            "goal": row[_GOAL].copy(),
            "distance": float(row[_DIST]),
            "is_success": bool(row[_SUCCESS] != 0.0),
            "achieved_goal_before": row[_BEFORE].copy(),
        }
        if self._batch.measures_bound:  # with min_bound: the vehicle's bound
            d["bound"] = self._batch.info_dicts(self._info)[0]["bound"]
        if math.isfinite(row[_TIME]):
            d["time_score"] = float(row[_TIME])
        return d

    @serialised
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        _check_options(options, (), "RollerRacerGoalEnv.reset")
        s = None if seed is None else _check_seed(seed)
        core = self._batch.core
        with self._batch.undone_if_refused(self, seeded=s is not None):
            super().reset(seed=s)
            if s is not None:
                core.seed(s)
            core.reset(self._obs, self._info)
        self._batch.renderer.reset(self._batch.positions(self._info))
        return self._observation(), self._info_dict()

    @serialised
    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], SupportsFloat, bool, bool, dict[str, Any]]:
        a = _as_actions(action, (1,))
        self._batch.core.step(a, self._obs, self._rew, self._term, self._trunc, self._info)
        if self.render_mode is not None:
            self._batch.renderer.record(self._batch.positions(self._info))
        return (
            self._observation(),
            float(self._rew[0]),
            bool(self._term[0]),
            bool(self._trunc[0]),
            self._info_dict(),
        )

    @serialised
    def render(self) -> np.ndarray | None:  # type: ignore[override]
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'.")
            return None
        return self._batch.renderer.frame(self._batch.core, 0)

    @serialised
    def state_dict(self) -> dict[str, float]:
        """The continuous state in float64 (see ``RollerRacerEnv.state_dict``); the goal is
        in the info (``goal``)."""
        return self._batch.core.env_state(0)

    @serialised
    def get_state(self) -> bytes:
        """The exact kernel state (dynamics, goal, random stream, parameters) as bytes."""
        return self._batch.core.get_state()

    @serialised
    def set_state(self, state: bytes) -> None:
        """Restores a state from get_state(); a foreign or corrupted one raises ValueError.
        The observation and the goal's info are then those of the restored state."""
        self._batch.core.set_state(state)
        self._batch.core.observe(self._obs)
        self._batch.core.reset_info(self._info, np.ones(1, dtype=bool))

    @serialised
    def __getstate__(self) -> dict[str, Any]:
        return {
            "kwargs": self._init_kwargs,
            "np_random": self._np_random,
            "info": self._info.copy(),
            **self._batch.getstate(),
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state["kwargs"])  # type: ignore[misc]
        self._batch.setstate(state)
        self._batch.core.observe(self._obs)
        self._info[...] = state["info"]
        self._np_random = state["np_random"]


class RollerRacerGoalVectorEnv(
    GoalRewards, _VectorFace, VectorEnv[dict[str, np.ndarray], np.ndarray, np.ndarray]
):
    """
    ## Description

    `num_envs` goal-reaching Roller Racers (`RollerRacerGoalEnv`) stepped together by the
    kernel. Env i seeded with `seed + i` follows the same trajectory, goals included, as a
    single env seeded with `seed + i`, whatever the batch size or thread count.

    ## Spaces, Rewards, Starting State

    As `RollerRacerGoalEnv`, batched: a Dict of `observation` (num_envs, 6 or 8) float32,
    `achieved_goal` and `desired_goal` (num_envs, 2) float64; actions (num_envs, 1); info a
    dict of read-only arrays with Gymnasium's `_key` masks (`goal` and
    `achieved_goal_before` (num_envs, 2); `time_score` where an episode ended, 0 for one
    truncated before reaching its goal).

    ## Episode End

    Termination on reaching the goal (or a numerical failure), truncation after
    `max_episode_steps`; `autoreset_mode` as `RollerRacerVectorEnv` (NEXT_STEP or
    SAME_STEP, with `final_obs` a dict per ended env).

    ## Arguments

    `num_envs`, `autoreset_mode`, `max_episode_steps`, and every keyword of
    `RollerRacerGoalEnv`.

    ```python
    envs = gym.make_vec("RollerRacerGoal-v0", num_envs=64, vectorization_mode="vector_entry_point")
    ```

    ## Version History

    * v0: initial version.
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 50,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }
    params: RacerParams
    limits: Limits
    dt: float
    action_mode: str
    phase_clock: float | None

    def __init__(
        self,
        num_envs: int = 1,
        params: RacerParams | dict[str, float] | None = None,
        limits: Limits | dict[str, float] | None = None,
        dynamics: str = _DEFAULTS["dynamics"],
        dt: float = _DEFAULTS["dt"],
        substeps: int = _DEFAULTS["substeps"],
        action_mode: str = _DEFAULTS["action_mode"],
        ctrl_cost_weight: float = _DEFAULTS["ctrl_cost_weight"],
        reset_noise_scale: float = _DEFAULTS["reset_noise_scale"],
        phase_clock: float | None = None,
        domain_randomization: float | dict[str, float] | None = None,
        min_bound: float | None = None,
        phi_offset: float = _DEFAULTS["phi_offset"],
        phi_offset_spread: float = _DEFAULTS["phi_offset_spread"],
        backlash: float = _DEFAULTS["backlash"],
        obs_noise: float = _DEFAULTS["obs_noise"],
        action_delay: int = _DEFAULTS["action_delay"],
        goal_reward: str = "dense",
        goal_min_distance: float = _DEFAULTS["goal_min_distance"],
        goal_max_distance: float = _DEFAULTS["goal_max_distance"],
        goal_radius: float = _DEFAULTS["goal_radius"],
        render_mode: str | None = None,
        max_episode_steps: int | None = _DEFAULTS["max_episode_steps"],
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    ) -> None:
        self._init_kwargs, cfg = _config(
            locals(), "num_envs", "render_mode", "max_episode_steps", "autoreset_mode"
        )
        self.num_envs, mode, steps = _vector_episodes(num_envs, max_episode_steps, autoreset_mode)
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self._batch = _Batch(
            self,
            cfg,
            self.num_envs,
            _fresh_seed(),
            max_episode_steps=steps,
            autoreset_mode="next_step" if mode == AutoresetMode.NEXT_STEP else "same_step",
        )
        self.goal_reward, self.goal_radius = goal_reward, float(goal_radius)
        self.single_observation_space, self.single_action_space = _spaces(self._batch)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._od = self._batch.obs_dim
        self._all_true = np.ones(self.num_envs, dtype=bool)
        self._all_true.flags.writeable = False

    def _infos(self, info: np.ndarray, mask: np.ndarray | None = None) -> dict[str, Any]:
        """The info dict of one step from the kernel's info buffer (its own, not shared):
        read-only arrays with the `_key` masks (where ``mask``, else every env)."""
        m = self._all_true if mask is None else mask.copy()
        m.flags.writeable = False
        fields: dict[str, np.ndarray] = {
            "x": info[_X],
            "y": info[_Y],
            "reward_ctrl": info[_CTRL],
            "numerical_failure": info[_FAIL] != 0.0,
            "goal": np.ascontiguousarray(info[_GOAL].T),
            "distance": info[_DIST],
            "is_success": info[_SUCCESS] != 0.0,
            "achieved_goal_before": np.ascontiguousarray(info[_BEFORE].T),
        }
        masks = dict.fromkeys(fields, m)
        if self._batch.measures_bound:
            fields["bound"] = info[INFO_FIELDS.index("bound")]
            masks["bound"] = m
        ended = np.isfinite(info[_TIME]) & m
        if ended.any():
            ended.flags.writeable = False
            fields["time_score"], masks["time_score"] = info[_TIME], ended
        out: dict[str, Any] = {}
        for k, v in fields.items():
            v.flags.writeable = False
            out[k], out[f"_{k}"] = v, masks[k]
        return out

    @serialised
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        n = self.num_envs
        mask, seed = self._reset_args(seed, options, "RollerRacerGoalVectorEnv.reset")
        core = self._batch.core
        obs = np.empty((n, self._od), dtype=np.float32)
        info = self._batch.info_buffer()
        with self._batch.undone_if_refused(self, seeded=seed is not None):
            self._seed(seed, super().reset)
            if mask is not None:  # the other envs' rows as they are now
                core.observe(obs)
                core.reset_info(info, np.ones(n, dtype=bool))
            core.reset(obs, info, mask)
        self._batch.renderer.reset(self._batch.positions(info), mask)
        return _observations(obs, info), self._infos(info)

    @serialised
    def step(
        self, actions: np.ndarray
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        n = self.num_envs
        a = _as_actions(actions, (n, 1), "actions")
        obs = np.empty((n, self._od), dtype=np.float32)
        rew = np.empty(n)
        term = np.empty(n, dtype=bool)
        trunc = np.empty(n, dtype=bool)
        info = self._batch.info_buffer()
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        final = np.empty_like(obs) if same_step else None
        core = self._batch.core
        core.step(a, obs, rew, term, trunc, info, final)
        renderer = self._batch.renderer
        if self.render_mode is not None:
            renderer.record(self._batch.positions(info))
        done = term | trunc
        if not same_step or np.count_nonzero(done) == 0:
            return _observations(obs, info), rew, term, trunc, self._infos(info)
        if self.render_mode is not None:
            renderer.reset(np.zeros((n, 2)), done)
        # SAME_STEP: the ending envs' info is that of their reset; the last step's goes to
        # final_info, the last observation to final_obs, as Gymnasium's SyncVectorEnv.
        last = info.copy()
        final_info = self._infos(last, mask=done)
        core.reset_info(info, done)
        last_obs = _observations(final, last)  # type: ignore[arg-type]
        final_obs = np.full(n, None, dtype=object)
        for i in np.flatnonzero(done):
            final_obs[i] = {k: v[i].copy() for k, v in last_obs.items()}
        infos = self._infos(info)
        infos.update(
            final_obs=final_obs,
            _final_obs=done.copy(),
            final_info=final_info,
            _final_info=done.copy(),
        )
        return _observations(obs, info), rew, term, trunc, infos


__all__ = [
    "GOAL_ENV_DEFAULTS",
    "GoalRewards",
    "RollerRacerGoalEnv",
    "RollerRacerGoalVectorEnv",
    "goal_reward",
]
