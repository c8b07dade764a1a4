"""The Roller Racer as a Gymnasium env and as a native Gymnasium vector env.

Both classes drive the same Rust kernel (``roller_racer._core.BatchCore``); the single env is
a batch of one. Everything that moves is computed in Rust; this file holds the Gymnasium
contract: spaces, seeding, autoreset, info dicts, rendering and pickling.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from typing import Any, SupportsFloat, TypeVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from roller_racer import _core
from roller_racer.params import Limits, RacerParams, _as_float, coerce_limits, coerce_params
from roller_racer.render import TraceRenderer

#: Names of the info fields the kernel writes, in its row order.
INFO_FIELDS: tuple[str, ...] = tuple(_core.INFO_FIELDS)
#: The env's defaults, from the kernel (its EnvConfig::default()): one home for each number.
_DEFAULTS: dict[str, Any] = _core.default_env_config()
#: The constructor keywords every env class shares, with their defaults.
ENV_DEFAULTS: dict[str, Any] = {
    "params": None,
    "limits": None,
    **{
        k: _DEFAULTS[k]
        for k in (
            "dynamics",
            "dt",
            "substeps",
            "action_mode",
            "reward_axis",
            "heading_tau",
            "ctrl_cost_weight",
            "reset_noise_scale",
            "phase_clock",
        )
    },
    "domain_randomization": None,
    "score_from": None,
    "min_bound": None,
}
# the kernel's info rows, by name (the kernel owns their order)
_X, _Y, _FWD, _CTRL, _FAIL, _BOUND, _SCORE = (
    INFO_FIELDS.index(f)
    for f in ("x", "y", "reward_forward", "reward_ctrl", "numerical_failure", "bound", "score")
)


_AUTORESET: dict[Any, AutoresetMode] = {
    AutoresetMode.NEXT_STEP: AutoresetMode.NEXT_STEP,
    AutoresetMode.SAME_STEP: AutoresetMode.SAME_STEP,
    "next_step": AutoresetMode.NEXT_STEP,
    "same_step": AutoresetMode.SAME_STEP,
}


def _fresh_seed() -> int:
    """A random 63-bit seed for envs created without one."""
    return int(np.random.SeedSequence().generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


_F = TypeVar("_F", bound=Callable[..., Any])


def serialised(method: _F) -> _F:
    """Runs the method under the env's lock: the kernel writes its outputs into the env's
    buffers with the GIL released, so two threads stepping one env would otherwise read
    each other's outputs (a reward paired with another step's info). An env is stepped by
    one thread at a time; different envs run in parallel."""

    @functools.wraps(method)
    def locked(self: Any, *args: Any, **kwargs: Any) -> Any:
        with self._lock:
            return method(self, *args, **kwargs)

    return locked  # type: ignore[return-value]


def _check_seed(seed: Any, what: str = "seed") -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"{what} must be a non-negative int or None, got {seed!r}")
    if seed < 0 or seed >= 2**64:
        raise ValueError(f"{what} must be in [0, 2**64), got {seed}")
    return int(seed)


def _check_options(options: Any, accepted: tuple[str, ...], where: str) -> dict[str, Any]:
    """The reset options as a dict, or ValueError naming a key the env does not know (a
    misspelt option would otherwise be ignored without a word)."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ValueError(f"options must be a dict or None, got {type(options).__name__}")
    unknown = sorted(str(k) for k in options if k not in accepted)
    if unknown:
        known = ", ".join(repr(k) for k in accepted) if accepted else "none"
        hint = "; the seed is reset's own argument: reset(seed=...)" if "seed" in unknown else ""
        raise ValueError(f"unknown reset option(s) {unknown}: {where} accepts {known}{hint}")
    return options


def _core_kwargs(
    params: RacerParams | dict[str, float] | None,
    limits: Limits | dict[str, float] | None,
    dynamics: str,
    dt: float,
    substeps: int,
    action_mode: str,
    reward_axis: str,
    heading_tau: float,
    ctrl_cost_weight: float,
    reset_noise_scale: float,
    phase_clock: float | None,
    domain_randomization: float | dict[str, float] | None,
    score_from: float | None,
    min_bound: float | None,
) -> dict[str, Any]:
    """Checks the Python-side types of the constructor keywords and builds the kernel's."""
    for name, value in (
        ("dynamics", dynamics),
        ("action_mode", action_mode),
        ("reward_axis", reward_axis),
    ):
        if not isinstance(value, str):
            raise ValueError(f"{name} must be a string, got {value!r}")
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise ValueError(f"substeps must be an int >= 1, got {substeps!r}")
    p = coerce_params(params)
    if domain_randomization is None:
        spread = None
    elif isinstance(domain_randomization, dict):
        unknown = set(domain_randomization) - set(p.as_dict())
        if unknown:
            raise ValueError(
                f"domain_randomization names unknown parameter(s) {sorted(unknown)}; "
                f"expected {', '.join(p.as_dict())}"
            )
        spread = {
            k: _as_float(v, f"domain_randomization[{k!r}]") for k, v in domain_randomization.items()
        }
    else:
        s = _as_float(domain_randomization, "domain_randomization (a spread or a dict of them)")
        spread = {k: s for k in p.as_dict()}
    return dict(
        params=p.as_dict(),
        limits=coerce_limits(limits).as_dict(),
        dynamics=dynamics,
        dt=_as_float(dt, "dt"),
        substeps=int(substeps),
        action_mode=action_mode,
        reward_axis=reward_axis,
        heading_tau=_as_float(heading_tau, "heading_tau"),
        ctrl_cost_weight=_as_float(ctrl_cost_weight, "ctrl_cost_weight"),
        reset_noise_scale=_as_float(reset_noise_scale, "reset_noise_scale"),
        phase_clock=None if phase_clock is None else _as_float(phase_clock, "phase_clock"),
        domain_randomization=spread,
        score_from=None if score_from is None else _as_float(score_from, "score_from"),
        min_bound=None if min_bound is None else _as_float(min_bound, "min_bound"),
    )


def _configure(env: Any, cfg: dict[str, Any]) -> dict[str, Any]:
    """Validates an env's keywords ``cfg`` (those of RollerRacerEnv, render_mode included),
    sets the attributes every env class exposes, and returns the kernel's keywords."""
    render_mode = cfg.get("render_mode")
    if render_mode not in (None, "rgb_array"):
        raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
    kw = _core_kwargs(**{k: v for k, v in cfg.items() if k != "render_mode"})
    env.params = coerce_params(cfg["params"])
    env.limits = coerce_limits(cfg["limits"])
    env.dt = float(cfg["dt"])
    env.action_mode = cfg["action_mode"]
    env.phase_clock = cfg["phase_clock"]
    # whether the info carries each vehicle's bound (and, with score_from, the score)
    env._measures_bound = cfg["score_from"] is not None or cfg["min_bound"] is not None
    env.render_mode = render_mode
    # one frame per env step: recorded videos play in real time (a bad dt is refused by the
    # kernel right after this, with a ValueError naming it)
    if np.isfinite(env.dt) and env.dt > 0:
        env.metadata = {**getattr(env, "metadata", {}), "render_fps": 1.0 / env.dt}
    return kw


def _check_num_envs(num_envs: Any) -> int:
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise ValueError(f"num_envs must be an int >= 1, got {num_envs!r}")
    return int(num_envs)


def _spaces(limits: Limits, phase_clock: float | None) -> tuple[spaces.Box, spaces.Box]:
    inf = np.inf
    high = [limits.phi_max, limits.phid_max, inf, inf, 1.0, 1.0]
    if phase_clock is not None:
        high += [1.0, 1.0]
    high_arr = np.array(high, dtype=np.float32)
    obs = spaces.Box(-high_arr, high_arr, dtype=np.float32)
    act = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
    return obs, act


def _as_actions(action: Any, shape: tuple[int, ...], what: str = "action") -> np.ndarray:
    """The action as a contiguous float array of ``shape``, or ValueError naming the problem."""
    try:
        a = np.asarray(action)
    except (TypeError, ValueError) as e:  # a ragged list, say
        raise ValueError(f"{what} must be a float array of shape {shape}: {e}") from None
    if a.dtype not in (np.float32, np.float64):
        raise ValueError(
            f"{what} must be a float32 or float64 array of shape {shape}, got dtype {a.dtype}"
        )
    if a.shape != shape:
        raise ValueError(f"{what} must have shape {shape}, got {a.shape}")
    return np.ascontiguousarray(a)


class RollerRacerEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    The Roller Racer is a two-platform vehicle on two wheel pairs whose platforms are joined
    by a hinge P. Swinging the hinge angle phi propels it: the wheels cannot slip sideways
    (nonholonomic constraints), so an oscillation of phi turns into forward motion. The
    dynamics are the reduced equation of Bizyaev, Borisov and Mamaev (2018, eq. (2.6)) with
    viscous wheel friction, integrated by a Rust kernel with RK4. The drive is rate- and
    acceleration-limited and brakes before the joint limit, so |phi| <= phi_max always.

    ## Action Space

    `Box(-1, 1, (1,), float32)`. In `"velocity"` mode the commanded rate is a * phid_max; in
    `"position"` mode the target angle is a * phi_max (commanded rate (phi* - phi) / dt).
    Actions outside [-1, 1] are clipped; NaN, inf, a wrong shape or a non-float dtype raise
    ValueError and leave the state as it was.

    ## Observation Space

    `Box(float32)` of 6 values (8 with a phase clock):

    | Num | Observation | Min | Max | Unit |
    |---|---|---|---|---|
    | 0 | phi, the hinge angle | -phi_max | phi_max | rad |
    | 1 | phid, the hinge rate | -phid_max | phid_max | rad/s |
    | 2 | v1, speed of P along platform 1 | -inf | inf | m/s |
    | 3 | omega, turning rate of platform 1 | -inf | inf | rad/s |
    | 4 | sin(psi - axis) | -1 | 1 | |
    | 5 | cos(psi - axis) | -1 | 1 | |
    | 6 | sin(2 pi t / T) (with `phase_clock=T`) | -1 | 1 | |
    | 7 | cos(2 pi t / T) (with `phase_clock=T`) | -1 | 1 | |

    ## Rewards

    - *forward*: ((P(t+dt) - P(t)) . e_axis) / dt, the speed of P along the reward axis (m/s).
      With `reward_axis="mean_heading"` e_axis is an exponential moving average of the
      heading (time constant `heading_tau`), taken at the start of the step; with `"fixed"`
      it is world x.
    - *ctrl*: -`ctrl_cost_weight` * a^2.

    `info` carries `x`, `y` (position of P), `speed` (= `reward_forward`), `reward_forward`,
    `reward_ctrl` and `numerical_failure`. Where the vehicle's bound is measured (`score_from`
    or `min_bound` set, as on the scored tasks) it also carries `bound`, the speed of the
    vehicle's best stroke gait (m/s, the kernel's closed form), and from step `score_from /
    dt + 1` on `score`: the forward progress since `score_from` (the displacement of P
    projected on the mean heading psi over that part, per second) over `bound`. At the
    episode's end `score` is the episode's score (docs/tasks.md).

    ## Tasks

    | Id | Vehicle | Episode | Score |
    |---|---|---|---|
    | `RollerRacer-v0` | Table II | 1000 steps (20 s) | none |
    | `RollerRacer-v1` | Table II | 15000 steps (300 s) | the last 100 s over the bound |
    | `RollerRacerRandom-v0` | Table II +-10% per reset | 15000 steps (300 s) | the same |

    ## Starting State

    At rest at the origin, with uniform noise in [-`reset_noise_scale`, `reset_noise_scale`]
    on phi, v1 and psi. With `domain_randomization`, every parameter is drawn within its
    relative spread of the configured value; with `min_bound` too, a vehicle whose best
    forward stroke is slower than it is drawn again from the same random stream (vehicles
    fast enough keep their first draw).

    ## Episode End

    No termination by the task. Truncation after 1000 steps (20 s) through the registered
    `max_episode_steps`. A non-finite state (only reachable with extreme parameters) ends the
    episode with `terminated=True` and `info["numerical_failure"]=True`; the env keeps its
    last finite state.

    ## Arguments

    | Argument | Default | Meaning |
    |---|---|---|
    | `params` | Table II | `RacerParams` or dict: masses, inertias, lengths, friction (SI) |
    | `limits` | `Limits()` | `Limits` or dict: phi_max 0.8, phid_max 10, phidd_max 120 |
    | `dynamics` | `"derived"` | `"derived"` (2018 eq. (2.6)) or `"printed"` (eq. (3) as printed) |
    | `dt` | `0.02` | env step (s) |
    | `substeps` | `4` | RK4 substeps per env step |
    | `action_mode` | `"velocity"` | rate a*phid_max, or `"position"`: target angle a*phi_max |
    | `reward_axis` | `"mean_heading"` | average heading (`"mean_heading"`) or world x (`"fixed"`) |
    | `heading_tau` | `1.0` | time constant of the mean-heading axis (s) |
    | `ctrl_cost_weight` | `1e-4` | weight of the control cost a^2 |
    | `reset_noise_scale` | `0.1` | half-width of the uniform reset noise on phi, v1, psi |
    | `phase_clock` | `None` | period T (s): adds [sin 2 pi t/T, cos 2 pi t/T] to the observation |
    | `domain_randomization` | `None` | relative spread drawn at each reset (float, or dict) |
    | `score_from` | `None` | time (s) from which each episode's `score` is measured |
    | `min_bound` | `None` | vehicles with a slower best stroke (m/s) are drawn again |
    | `render_mode` | `None` | `"rgb_array"`: a top-down frame drawn by the kernel |

    ```python
    import gymnasium as gym
    import roller_racer
    env = gym.make("RollerRacer-v0", action_mode="position", phase_clock=1.0)
    ```

    ## Version History

    * v0: initial version (derived dynamics, braking drive, mean-heading reward).
    * v1: the same env with 300 s episodes and `info["score"]` over their last 100 s
      (Gymnasium's `make` now suggests it to users of v0, which stays as it was).
      `RollerRacerRandom-v0`: the same on a vehicle drawn within +-10% at each reset.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}
    # set by _configure from the constructor's keywords
    params: RacerParams
    limits: Limits
    dt: float
    action_mode: str
    phase_clock: float | None
    _measures_bound: bool

    def __init__(
        self,
        params: RacerParams | dict[str, float] | None = None,
        limits: Limits | dict[str, float] | None = None,
        dynamics: str = _DEFAULTS["dynamics"],
        dt: float = _DEFAULTS["dt"],
        substeps: int = _DEFAULTS["substeps"],
        action_mode: str = _DEFAULTS["action_mode"],
        reward_axis: str = _DEFAULTS["reward_axis"],
        heading_tau: float = _DEFAULTS["heading_tau"],
        ctrl_cost_weight: float = _DEFAULTS["ctrl_cost_weight"],
        reset_noise_scale: float = _DEFAULTS["reset_noise_scale"],
        phase_clock: float | None = None,
        domain_randomization: float | dict[str, float] | None = None,
        score_from: float | None = None,
        min_bound: float | None = None,
        render_mode: str | None = None,
    ) -> None:
        self._init_kwargs = dict(
            params=params,
            limits=limits,
            dynamics=dynamics,
            dt=dt,
            substeps=substeps,
            action_mode=action_mode,
            reward_axis=reward_axis,
            heading_tau=heading_tau,
            ctrl_cost_weight=ctrl_cost_weight,
            reset_noise_scale=reset_noise_scale,
            phase_clock=phase_clock,
            domain_randomization=domain_randomization,
            score_from=score_from,
            min_bound=min_bound,
            render_mode=render_mode,
        )
        self._lock = threading.RLock()
        kw = _configure(self, self._init_kwargs)
        self._core = _core.BatchCore(
            1, _fresh_seed(), max_episode_steps=None, autoreset_mode="disabled", **kw
        )
        self.observation_space, self.action_space = _spaces(self.limits, phase_clock)
        od = self._core.obs_dim
        self._obs = np.zeros((1, od), dtype=np.float32)
        self._rew = np.zeros(1)
        self._term = np.zeros(1, dtype=bool)
        self._trunc = np.zeros(1, dtype=bool)
        self._info = np.zeros((self._core.info_dim, 1))  # one row per field
        self._renderer = TraceRenderer(1, enabled=render_mode is not None)

    @serialised
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        _check_options(options, (), "RollerRacerEnv.reset")
        s = None if seed is None else _check_seed(seed)
        before = None if s is None else (self._core.get_state(), self._np_random)
        super().reset(seed=s)
        if s is not None:
            self._core.seed(s)
        try:
            self._core.reset(self._obs, self._info)
        except ValueError:
            if before is not None:  # a refused reset leaves the env as it was, seed included
                self._core.set_state(before[0])
                self._np_random = before[1]
            raise
        self._renderer.reset(self._info[[_X, _Y]].T)
        return self._obs[0].copy(), self._info_dict()

    @serialised
    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        a = _as_actions(action, (1,))
        self._core.step(a, self._obs, self._rew, self._term, self._trunc, self._info)
        if self.render_mode is not None:
            self._renderer.record(self._info[[_X, _Y]].T)
        return (
            self._obs[0].copy(),
            float(self._rew[0]),
            bool(self._term[0]),
            bool(self._trunc[0]),
            self._info_dict(),
        )

    def _info_dict(self) -> dict[str, Any]:
        col = self._info[:, 0]
        info: dict[str, Any] = {
            "x": float(col[_X]),
            "y": float(col[_Y]),
            "speed": float(col[_FWD]),
            "reward_forward": float(col[_FWD]),
            "reward_ctrl": float(col[_CTRL]),
            "numerical_failure": bool(col[_FAIL]),
        }
        if self._measures_bound:
            info["bound"] = float(col[_BOUND])
            if np.isfinite(col[_SCORE]):
                info["score"] = float(col[_SCORE])
        return info

    @serialised
    def render(self) -> np.ndarray | None:  # type: ignore[override]
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'.")
            return None
        return self._renderer.frame(self._core, 0)

    @serialised
    def state_dict(self) -> dict[str, float]:
        """The continuous state in float64: p (momentum), phi, phid, psi, x, y, the reward
        axis (axis_x, axis_y), the step count and whether a reset is pending."""
        return self._core.env_state(0)

    @serialised
    def get_state(self) -> bytes:
        """The exact kernel state (dynamics, random stream, parameters) as bytes."""
        return self._core.get_state()

    @serialised
    def set_state(self, state: bytes) -> None:
        """Restores a state from get_state(); a foreign or corrupted one raises ValueError."""
        self._core.set_state(state)
        self._core.observe(self._obs)

    @serialised
    def __getstate__(self) -> dict[str, Any]:
        return {
            "kwargs": self._init_kwargs,
            "core": self._core.get_state(),
            "kernel": self._core.kernel,
            "renderer": self._renderer,
            "np_random": self._np_random,
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state["kwargs"])  # type: ignore[misc]
        self._core.set_state(state["core"])
        self._core.kernel = state.get("kernel", "auto")
        self._core.observe(self._obs)
        self._renderer = state["renderer"]
        self._np_random = state["np_random"]


class RollerRacerVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """
    ## Description

    `num_envs` Roller Racers stepped together by the Rust kernel in one call (the GIL is
    released while it runs; rayon splits batches above 256 envs across cores). Each env is
    exactly `RollerRacerEnv`: env i seeded with `seed + i` follows the same trajectory as a
    single env seeded with `seed + i`, whatever the batch size or thread count.

    ## Spaces, Rewards, Starting State

    As `RollerRacerEnv`, batched: observations (num_envs, 6 or 8) float32, actions
    (num_envs, 1) float32 (float64 accepted), rewards float64, info a dict of read-only arrays with
    Gymnasium's `_key` masks.

    ## Episode End

    Truncation after `max_episode_steps` (default 1000). `autoreset_mode` is
    `AutoresetMode.NEXT_STEP` (Gymnasium's default: the step after an episode's end returns
    the reset observation with reward 0) or `AutoresetMode.SAME_STEP` (the ending step
    returns the reset observation and puts the last one in `info["final_obs"]` and its info
    in `info["final_info"]`).

    ## Arguments

    `num_envs`, `autoreset_mode`, `max_episode_steps`, and every keyword of `RollerRacerEnv`
    (the table of its docstring, `help(roller_racer.RollerRacerEnv)`).

    ```python
    envs = gym.make_vec("RollerRacer-v0", num_envs=1024, vectorization_mode="vector_entry_point")
    ```

    ## Version History

    * v0: initial version.
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 50,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    # set by _configure from the constructor's keywords
    params: RacerParams
    limits: Limits
    dt: float
    action_mode: str
    phase_clock: float | None
    _measures_bound: bool

    def __init__(
        self,
        num_envs: int = 1,
        params: RacerParams | dict[str, float] | None = None,
        limits: Limits | dict[str, float] | None = None,
        dynamics: str = _DEFAULTS["dynamics"],
        dt: float = _DEFAULTS["dt"],
        substeps: int = _DEFAULTS["substeps"],
        action_mode: str = _DEFAULTS["action_mode"],
        reward_axis: str = _DEFAULTS["reward_axis"],
        heading_tau: float = _DEFAULTS["heading_tau"],
        ctrl_cost_weight: float = _DEFAULTS["ctrl_cost_weight"],
        reset_noise_scale: float = _DEFAULTS["reset_noise_scale"],
        phase_clock: float | None = None,
        domain_randomization: float | dict[str, float] | None = None,
        score_from: float | None = None,
        min_bound: float | None = None,
        render_mode: str | None = None,
        max_episode_steps: int | None = _DEFAULTS["max_episode_steps"],
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    ) -> None:
        self._init_kwargs = dict(
            num_envs=num_envs,
            params=params,
            limits=limits,
            dynamics=dynamics,
            dt=dt,
            substeps=substeps,
            action_mode=action_mode,
            reward_axis=reward_axis,
            heading_tau=heading_tau,
            ctrl_cost_weight=ctrl_cost_weight,
            reset_noise_scale=reset_noise_scale,
            phase_clock=phase_clock,
            domain_randomization=domain_randomization,
            score_from=score_from,
            min_bound=min_bound,
            render_mode=render_mode,
            max_episode_steps=max_episode_steps,
            autoreset_mode=autoreset_mode,
        )
        self.num_envs = _check_num_envs(num_envs)
        mode = _AUTORESET.get(autoreset_mode)  # type: ignore[call-overload]
        if mode is None:
            raise ValueError(
                "autoreset_mode must be AutoresetMode.NEXT_STEP or AutoresetMode.SAME_STEP "
                f"(or 'next_step', 'same_step'), got {autoreset_mode!r}"
            )
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, (int, np.integer))
            or max_episode_steps < 1
        ):
            raise ValueError(
                f"max_episode_steps must be an int >= 1 or None, got {max_episode_steps!r}"
            )
        env_cfg = {
            k: v
            for k, v in self._init_kwargs.items()
            if k not in ("num_envs", "max_episode_steps", "autoreset_mode")
        }
        self._lock = threading.RLock()
        kw = _configure(self, env_cfg)
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self._core = _core.BatchCore(
            self.num_envs,
            _fresh_seed(),
            max_episode_steps=None if max_episode_steps is None else int(max_episode_steps),
            autoreset_mode="next_step" if mode == AutoresetMode.NEXT_STEP else "same_step",
            **kw,
        )
        self.single_observation_space, self.single_action_space = _spaces(self.limits, phase_clock)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._od = self._core.obs_dim
        self._renderer = TraceRenderer(self.num_envs, enabled=self.render_mode is not None)
        self._all_true = np.ones(self.num_envs, dtype=bool)
        self._all_true.flags.writeable = False

    @serialised
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        n = self.num_envs
        options = _check_options(options, ("reset_mask",), "RollerRacerVectorEnv.reset")
        mask = None  # checked before the seeds change anything
        if "reset_mask" in options:
            mask = np.ascontiguousarray(options["reset_mask"])
            if mask.dtype != np.bool_ or mask.shape != (n,):
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},)")
        before = None if seed is None else (self._core.get_state(), self._np_random)
        if isinstance(seed, (list, tuple)):
            if len(seed) != n:
                raise ValueError(
                    f"a list of seeds must have num_envs = {n} entries, got {len(seed)}"
                )
            checked = [
                None if s is None else _check_seed(s, f"seed[{i}]") for i, s in enumerate(seed)
            ]
            for i, s in enumerate(checked):
                if s is not None:
                    self._core.seed_env(i, s)
            super().reset(seed=None)
        elif seed is not None:
            s = _check_seed(seed)
            super().reset(seed=s)
            self._core.seed(s)
        obs = np.empty((n, self._od), dtype=np.float32)
        info = np.zeros((self._core.info_dim, n))  # one row per field
        if mask is not None:
            self._core.observe(obs)
        try:
            self._core.reset(obs, info, mask)
        except ValueError:
            if before is not None:  # a refused reset leaves the env as it was, seed included
                self._core.set_state(before[0])
                self._np_random = before[1]
            raise
        self._renderer.reset(info[[_X, _Y]].T, mask)
        return obs, self._info_dict(info, np.zeros(n, dtype=bool))

    @serialised
    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        n = self.num_envs
        a = _as_actions(actions, (n, 1), "actions")
        obs = np.empty((n, self._od), dtype=np.float32)
        rew = np.empty(n)
        term = np.empty(n, dtype=bool)
        trunc = np.empty(n, dtype=bool)
        info = np.empty((self._core.info_dim, n))  # one row per field
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        final = np.empty_like(obs) if same_step else None
        self._core.step(a, obs, rew, term, trunc, info, final)
        if self.render_mode is not None:
            self._renderer.record(info[[_X, _Y]].T)
        if not same_step:
            return obs, rew, term, trunc, self._info_dict(info, term)
        done = term | trunc
        if np.count_nonzero(done) == 0:  # (faster than done.any() on small arrays)
            return obs, rew, term, trunc, self._info_dict(info, term)
        if self.render_mode is not None:
            self._renderer.reset(np.zeros((n, 2)), done)
        # SAME_STEP: the ending envs' info is that of their reset; the last step's goes
        # to final_info, the last observation to final_obs, as Gymnasium's SyncVectorEnv.
        final_info = self._info_dict(info, term, mask=done, copy=True)
        info[:, done] = 0.0
        info[_SCORE, done] = np.nan  # a fresh episode has no score yet
        info[_BOUND, done] = self._core.bounds()[done]  # the new vehicles' (NaN unmeasured)
        infos = self._info_dict(info, np.zeros(n, dtype=bool))
        final_obs = np.full(n, None, dtype=object)
        for i in np.flatnonzero(done):
            final_obs[i] = final[i].copy()  # type: ignore[index]
        infos.update(
            final_obs=final_obs,
            _final_obs=done.copy(),
            final_info=final_info,
            _final_info=done.copy(),
        )
        return obs, rew, term, trunc, infos

    def _info_dict(
        self,
        info: np.ndarray,
        terminated: np.ndarray,
        mask: np.ndarray | None = None,
        copy: bool = False,
    ) -> dict[str, Any]:
        """The info dict of one step: read-only arrays (the rows of the kernel's info buffer,
        fresh every step, or copies), with Gymnasium's ``_key`` masks (one shared read-only
        mask). An episode terminates only on a numerical failure, so ``numerical_failure``
        is a copy of ``terminated``."""
        rows = info.copy() if copy else info
        x, y, speed, ctrl, failure = rows[_X], rows[_Y], rows[_FWD], rows[_CTRL], terminated.copy()
        for a in (x, y, speed, ctrl, failure):
            a.flags.writeable = False
        if mask is None:
            m = self._all_true
        else:
            m = mask.copy()
            m.flags.writeable = False
        extra: dict[str, Any] = {}
        if self._measures_bound:
            bound, score = rows[_BOUND], rows[_SCORE]
            scored = np.isfinite(score) if mask is None else np.isfinite(score) & mask
            bound.flags.writeable = False
            extra.update(bound=bound, _bound=m)
            if scored.any():
                score.flags.writeable = scored.flags.writeable = False
                extra.update(score=score, _score=scored)
        return {
            "x": x,
            "y": y,
            "speed": speed,
            "reward_forward": speed,
            "reward_ctrl": ctrl,
            "numerical_failure": failure,
            "_x": m,
            "_y": m,
            "_speed": m,
            "_reward_forward": m,
            "_reward_ctrl": m,
            "_numerical_failure": m,
        } | extra

    @serialised
    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'.")
            return None
        return tuple(self._renderer.frame(self._core, i) for i in range(self.num_envs))

    @serialised
    def state_dict(self, index: int) -> dict[str, float]:
        """The float64 state of env ``index`` (see ``RollerRacerEnv.state_dict``)."""
        return self._core.env_state(index)

    @serialised
    def get_state(self) -> bytes:
        """The exact kernel state of all envs as bytes."""
        return self._core.get_state()

    @serialised
    def set_state(self, state: bytes) -> None:
        """Restores a state from get_state(); a foreign or corrupted one raises ValueError."""
        self._core.set_state(state)

    @serialised
    def env_params(self, index: int) -> dict[str, float]:
        """The parameters env ``index`` runs with now (per env under domain randomization)."""
        return self._core.env_params(index)

    @serialised
    def __getstate__(self) -> dict[str, Any]:
        return {
            "kwargs": self._init_kwargs,
            "core": self._core.get_state(),
            "kernel": self._core.kernel,
            "renderer": self._renderer,
            "np_random": self._np_random,
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state["kwargs"])  # type: ignore[misc]
        self._core.set_state(state["core"])
        self._core.kernel = state.get("kernel", "auto")
        self._renderer = state["renderer"]
        self._np_random = state["np_random"]
