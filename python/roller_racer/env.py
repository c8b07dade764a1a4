"""The Roller Racer as a Gymnasium env and as a native Gymnasium vector env.

Both classes, and SB3's ``RollerRacerVecEnv`` (``roller_racer.sb3``), are faces of one private
``_Batch``: the Rust kernel (``roller_racer._core.BatchCore``) with what every face shares
(checks, spaces, renderer, seeding, state, pickling, the info rows by name); the single env
is a batch of one. Everything that moves is computed in Rust; this file holds the Gymnasium
contract: spaces, seeding, autoreset, info dicts, rendering and pickling.
"""

from __future__ import annotations

import contextlib
import functools
import math
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any, NamedTuple, SupportsFloat, TypeVar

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
#: Names of the goal's info fields, the rows after INFO_FIELDS' with a goal.
GOAL_INFO_FIELDS: tuple[str, ...] = tuple(_core.GOAL_INFO_FIELDS)


class Keyword(NamedTuple):
    """One constructor keyword of the kernel's table (``_core.env_keywords()``)."""

    #: the keyword
    name: str
    #: "params", "limits", "spread", "name", "float", "optional float", "int" or
    #: "optional int"
    kind: str
    #: a name's accepted values, an int's (min, max), or None
    choices: Any
    #: whether it says how a batch ends and restarts episodes (max_episode_steps and
    #: autoreset_mode: the env classes take them from Gymnasium's conventions)
    episodes: bool
    #: whether it belongs to the goal-reaching task (only the goal envs,
    #: ``roller_racer.goal_env``, take it)
    goal: bool


#: The env's keywords, in order, from the kernel's table: the one home of their names and
#: kinds (crates/roller-racer/src/batch/keywords.rs).
KEYWORDS: dict[str, Keyword] = {k[0]: Keyword(*k) for k in _core.env_keywords()}
#: The env's defaults, from the kernel (its EnvConfig::default()): one home for each number.
_DEFAULTS: dict[str, Any] = _core.default_env_config()
#: The constructor keywords every env class shares, with their defaults (params, limits and
#: domain_randomization None: Table II, the default limits, none).
ENV_DEFAULTS: dict[str, Any] = {
    name: _DEFAULTS.get(name) for name, k in KEYWORDS.items() if not (k.episodes or k.goal)
}
#: The goal-reaching task's keywords with the kernel's defaults (goal_reward "none": no
#: goal; the goal envs default to "dense").
GOAL_DEFAULTS: dict[str, Any] = {name: _DEFAULTS[name] for name, k in KEYWORDS.items() if k.goal}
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
        with self._batch.lock:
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


def _spread(value: float | dict[str, float] | None, name: str) -> dict[str, float] | None:
    """A relative spread per parameter: one for all, or a dict naming some of them."""
    if value is None:
        return None
    names = _core.PARAM_NAMES
    if isinstance(value, dict):
        unknown = set(value) - set(names)
        if unknown:
            raise ValueError(
                f"{name} names unknown parameter(s) {sorted(unknown)}; expected {', '.join(names)}"
            )
        return {k: _as_float(v, f"{name}[{k!r}]") for k, v in value.items()}
    s = _as_float(value, f"{name} (a spread or a dict of them)")
    return {k: s for k in names}


def _name(value: Any, name: str) -> str:
    if not isinstance(value, str):
        raise ValueError(f"{name} must be a string, got {value!r}")
    return value


def _int(value: Any, name: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} must be an int >= {low}, got {value!r}")
    return int(value)


def _core_kwargs(cfg: dict[str, Any]) -> dict[str, Any]:
    """Checks the Python-side types of the constructor keywords ``cfg`` (those of
    ``ENV_DEFAULTS``), by their kinds in the kernel's table, and builds the kernel's."""
    out: dict[str, Any] = {}
    for name, value in cfg.items():
        kind = KEYWORDS[name].kind
        if kind == "params":
            out[name] = coerce_params(value).as_dict()
        elif kind == "limits":
            out[name] = coerce_limits(value).as_dict()
        elif kind == "spread":
            out[name] = _spread(value, name)
        elif kind == "name":
            out[name] = _name(value, name)
        elif kind == "int":
            out[name] = _int(value, name, KEYWORDS[name].choices[0])
        elif kind == "float" or (kind == "optional float" and value is not None):
            out[name] = _as_float(value, name)
        elif kind == "optional float":
            out[name] = None
        else:  # pragma: no cover - a kind this file does not know yet
            raise TypeError(f"keyword {name!r} of kind {kind!r} has no Python conversion")
    return out


def _arguments(local: dict[str, Any], *others: str) -> dict[str, Any]:
    """A constructor's arguments by name, from its ``locals()``: every env keyword and
    ``others`` (for pickling: ``__setstate__`` calls the constructor with them again)."""
    return {k: local[k] for k in (*ENV_DEFAULTS, *others)}


def _configure(env: Any, cfg: dict[str, Any]) -> dict[str, Any]:
    """Validates an env's keywords ``cfg`` (those of RollerRacerEnv, render_mode included),
    sets the attributes every env class exposes, and returns the kernel's keywords."""
    render_mode = cfg.get("render_mode")
    if render_mode not in (None, "rgb_array"):
        raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
    kw = _core_kwargs({k: v for k, v in cfg.items() if k != "render_mode"})
    env.params = coerce_params(cfg["params"])
    env.limits = coerce_limits(cfg["limits"])
    env.dt = float(cfg["dt"])
    env.action_mode = cfg["action_mode"]
    env.phase_clock = cfg["phase_clock"]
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


def _spaces(
    limits: Limits, phase_clock: float | None, obs_noise: float = 0.0
) -> tuple[spaces.Box, spaces.Box]:
    inf = np.inf
    # a sensor's Gaussian noise can carry any measured component past its range
    high = [inf] * 6 if obs_noise > 0 else [limits.phi_max, limits.phid_max, inf, inf, 1.0, 1.0]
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


class _Batch:
    """The kernel behind every env class: one ``BatchCore`` and what the three faces
    (``RollerRacerEnv``, ``RollerRacerVectorEnv`` and SB3's ``RollerRacerVecEnv``) share:
    the keywords' checks and the attributes they set on the face, the spaces, the renderer,
    seeding that a refused reset undoes, the exact state, pickling, and the info rows by
    name. A face keeps only its API's conventions: its buffers, its autoreset and the shape
    of its info."""

    def __init__(
        self,
        face: Any,
        cfg: dict[str, Any],
        num_envs: int,
        seed: int,
        *,
        max_episode_steps: int | None,
        autoreset_mode: str,
    ) -> None:
        kw = _configure(face, cfg)
        self.lock = threading.RLock()
        self.num_envs = num_envs
        # whether the info carries each vehicle's bound (and, with score_from, the score)
        self.measures_bound = cfg["score_from"] is not None or cfg["min_bound"] is not None
        self.core = _core.BatchCore(
            num_envs, seed, max_episode_steps=max_episode_steps, autoreset_mode=autoreset_mode, **kw
        )
        self.observation_space, self.action_space = _spaces(
            face.limits, face.phase_clock, cfg["obs_noise"]
        )
        self.renderer = TraceRenderer(num_envs, enabled=face.render_mode is not None)
        self._all_true = np.ones(num_envs, dtype=bool)
        self._all_true.flags.writeable = False

    @property
    def obs_dim(self) -> int:
        return int(self.core.obs_dim)

    def info_buffer(self) -> np.ndarray:
        """A zeroed info buffer: one row per field of ``INFO_FIELDS``, one column per env."""
        return np.zeros((self.core.info_dim, self.num_envs))

    # ---- seeding, reset and state

    def seed_each(self, seeds: Sequence[int | None]) -> None:
        """Seeds env i with ``seeds[i]`` where it is not None; every seed is checked first,
        so a bad one changes nothing."""
        checked = [None if s is None else _check_seed(s, f"seed[{i}]") for i, s in enumerate(seeds)]
        for i, s in enumerate(checked):
            if s is not None:
                self.core.seed_env(i, s)

    @contextlib.contextmanager
    def undone_if_refused(self, face: Any, seeded: bool) -> Iterator[None]:
        """A block (seeding, then a reset) that a ValueError undoes: the kernel's state and
        the face's ``np_random`` are restored, so a refused reset leaves the env as it was,
        seed included."""
        before = (self.core.get_state(), face._np_random) if seeded else None
        try:
            yield
        except ValueError:
            if before is not None:
                self.core.set_state(before[0])
                face._np_random = before[1]
            raise

    def positions(self, info: np.ndarray) -> np.ndarray:
        """P of each env, (n, 2), from an info buffer (for the renderer)."""
        return info[[_X, _Y]].T

    def getstate(self) -> dict[str, Any]:
        """The exact kernel state, its kernel and the renderer's traces, for pickling."""
        return {
            "core": self.core.get_state(),
            "kernel": self.core.kernel,
            "renderer": self.renderer,
        }

    def setstate(self, state: dict[str, Any]) -> None:
        self.core.set_state(state["core"])
        self.core.kernel = state.get("kernel", "auto")
        self.renderer = state["renderer"]

    # ---- the info, by the kernel's row names

    def info_dicts(self, info: np.ndarray) -> list[dict[str, Any]]:
        """One info dict per env, of Python floats (``speed`` is ``reward_forward`` under the
        name Gymnasium's MuJoCo envs use): the single env's and SB3's."""
        infos: list[dict[str, Any]] = [
            {
                "x": x,
                "y": y,
                "speed": fwd,
                "reward_forward": fwd,
                "reward_ctrl": ctrl,
                "numerical_failure": fail != 0.0,
            }
            for x, y, fwd, ctrl, fail in info[[_X, _Y, _FWD, _CTRL, _FAIL]].T.tolist()
        ]
        if self.measures_bound:  # the vehicle's bound, and the score where there is one
            for d, bound, score in zip(
                infos, info[_BOUND].tolist(), info[_SCORE].tolist(), strict=True
            ):
                d["bound"] = bound
                if math.isfinite(score):  # a Python float: math's test, not numpy's
                    d["score"] = score
        return infos

    def info_arrays(
        self,
        info: np.ndarray,
        terminated: np.ndarray,
        mask: np.ndarray | None = None,
        copy: bool = False,
    ) -> dict[str, Any]:
        """The vector env's info dict of one step: read-only arrays (the rows of the kernel's
        info buffer, fresh every step, or copies), with Gymnasium's ``_key`` masks (one
        shared read-only mask). An episode terminates only on a numerical failure, so
        ``numerical_failure`` is a copy of ``terminated``."""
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
        if self.measures_bound:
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
    | 0 | phi, the hinge angle as the drive reads it | -phi_max | phi_max | rad |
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
      it is world x; with `"start_heading"` it is the heading psi the episode started with
      (the axis the prototype task scores along), and observations 4-5 are then the sine
      and cosine of the heading turned since the reset.
    - *ctrl*: -`ctrl_cost_weight` * a^2.

    `info` carries `x`, `y` (position of P), `speed` (= `reward_forward`), `reward_forward`,
    `reward_ctrl` and `numerical_failure`. Where the vehicle's bound is measured (`score_from`
    or `min_bound` set, as on the scored tasks) it also carries `bound`, the speed of the
    vehicle's best stroke gait (m/s, the kernel's closed form), and from step `score_from /
    dt + 1` on `score`: the forward progress since `score_from` (the displacement of P
    projected on the mean heading psi over that part, per second) over `bound`. At the
    episode's end `score` is the episode's score (docs/tasks.md). With
    `score_axis="start_heading"` the progress is projected on the heading the episode
    started with, a fixed direction, so that a vehicle drifting onto a circle scores only
    what it covers along it; with `score_bound="nominal"` it is divided by the bound of the
    configured `params` (the vehicle randomized ones are drawn around) instead of `bound`.
    With `bound_gait="waisted"` `bound` is the speed of the vehicle's best waisted stroke
    (the stroke with a slow waist, never slower than the best stroke): the bound of the
    tasks' version 1, which no gait tried beats (docs/tasks.md).

    ## Tasks

    | Id | Vehicle | Episode | Score |
    |---|---|---|---|
    | `RollerRacer-v0` | Table II | 1000 steps (20 s) | none |
    | `RollerRacer-v1` | Table II | 15000 steps (300 s) | the last 100 s over the bound |
    | `RollerRacerRandom-v0` | Table II +-10% per reset | 15000 steps (300 s) | the same |
    | `RollerRacerRandom-v1` | the same | 15000 steps (300 s) | over the waisted bound |

    The prototype's and the other versions: `roller_racer.tasks` (one record per id).

    ## Starting State

    At rest at the origin, with uniform noise in [-`reset_noise_scale`, `reset_noise_scale`]
    on phi, v1 and psi. With `domain_randomization`, every parameter is drawn within its
    relative spread of the configured value; with `min_bound` too, a vehicle whose best
    forward stroke is slower than it is drawn again from the same random stream (vehicles
    fast enough keep their first draw).

    With `phi_offset`, the hinge's zero is off from the drive's (the prototype's imperfection,
    docs/prototype.md): the hinge's true angle is the drive's angle plus the offset. The
    drive's limits, its position mode and the observation's phi are the drive's angle; the
    dynamics move with the true one, and `state_dict()`'s `phi` is the true angle beside the
    episode's `phi_offset`. With `phi_offset_spread`, each reset draws the episode's offset
    uniformly within that half-width of `phi_offset`, before the reset noise (which is on
    the drive's angle).

    With `backlash=b`, there is play between the drive and the hinge: the hinge holds its
    angle while the drive crosses the play, then follows it within b (a play operator, at
    every substep). The observation's phi and phid are the drive's; v1 and omega move with
    the hinge's own rate, and when the drive takes the hinge along v1 jumps with the rate
    (the momentum form's impulsive limit, docs/dynamics.md §5).

    With `obs_noise`, every observation (at reset and at each step) carries Gaussian noise of
    that standard deviation on each of its six measured components, in their own units, from
    the env's random stream; the phase clock is the policy's own and has none. The
    observation space is then unbounded. The state keeps the last observation's noise, so
    `set_state` restores the observation as it was returned.

    With `action_delay=d`, the drive receives at each step the action issued d steps before
    (latency); an episode's first d steps drive with action 0. The control cost is charged
    on the action issued at the step.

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
    | `reward_axis` | `"mean_heading"` | mean heading; world x (`"fixed"`); `"start_heading"` |
    | `heading_tau` | `1.0` | time constant of the mean-heading axis (s) |
    | `ctrl_cost_weight` | `1e-4` | weight of the control cost a^2 |
    | `reset_noise_scale` | `0.1` | half-width of the uniform reset noise on phi, v1, psi |
    | `phase_clock` | `None` | period T (s): adds [sin 2 pi t/T, cos 2 pi t/T] to the observation |
    | `domain_randomization` | `None` | relative spread drawn at each reset (float, or dict) |
    | `score_from` | `None` | time (s) from which each episode's `score` is measured |
    | `min_bound` | `None` | vehicles with a slower best stroke (m/s) are drawn again |
    | `score_axis` | `"mean_heading"` | the score's direction: mean heading, or `"start_heading"` |
    | `score_bound` | `"vehicle"` | the score's yardstick: the vehicle's bound, or `"nominal"` |
    | `bound_gait` | `"stroke"` | the bound's gaits: the best stroke, or `"waisted"` strokes |
    | `phi_offset` | `0.0` | the hinge's true angle less the drive's (rad, within +-0.1) |
    | `phi_offset_spread` | `0.0` | half-width (rad) of each episode's offset, drawn at reset |
    | `backlash` | `0.0` | play (rad, 0-0.1) the drive crosses before it moves the hinge |
    | `obs_noise` | `0.0` | std of Gaussian noise on the six measured components (0-1) |
    | `action_delay` | `0` | control steps (0-16) between an action and the drive |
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
    * `RollerRacerRandom-v1`, `RollerRacerPrototype-v1`: over each vehicle's best waisted
      stroke (`bound_gait="waisted"`), a bound no gait tried beats; the prototype's also
      rewarded along the start heading and over its own vehicle's bound.
      `RollerRacerRandomSteadyAxis-v0`: `RollerRacerRandom-v1` with `heading_tau=20`.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}
    # set by _configure from the constructor's keywords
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
        reward_axis: str = _DEFAULTS["reward_axis"],
        heading_tau: float = _DEFAULTS["heading_tau"],
        ctrl_cost_weight: float = _DEFAULTS["ctrl_cost_weight"],
        reset_noise_scale: float = _DEFAULTS["reset_noise_scale"],
        phase_clock: float | None = None,
        domain_randomization: float | dict[str, float] | None = None,
        score_from: float | None = None,
        min_bound: float | None = None,
        score_axis: str = _DEFAULTS["score_axis"],
        score_bound: str = _DEFAULTS["score_bound"],
        bound_gait: str = _DEFAULTS["bound_gait"],
        phi_offset: float = _DEFAULTS["phi_offset"],
        phi_offset_spread: float = _DEFAULTS["phi_offset_spread"],
        backlash: float = _DEFAULTS["backlash"],
        obs_noise: float = _DEFAULTS["obs_noise"],
        action_delay: int = _DEFAULTS["action_delay"],
        render_mode: str | None = None,
    ) -> None:
        self._init_kwargs = _arguments(locals(), "render_mode")
        self._batch = _Batch(
            self,
            self._init_kwargs,
            1,
            _fresh_seed(),
            max_episode_steps=None,
            autoreset_mode="disabled",
        )
        self.observation_space = self._batch.observation_space
        self.action_space = self._batch.action_space
        self._obs = np.zeros((1, self._batch.obs_dim), dtype=np.float32)
        self._rew = np.zeros(1)
        self._term = np.zeros(1, dtype=bool)
        self._trunc = np.zeros(1, dtype=bool)
        self._info = self._batch.info_buffer()

    @serialised
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        _check_options(options, (), "RollerRacerEnv.reset")
        s = None if seed is None else _check_seed(seed)
        core = self._batch.core
        with self._batch.undone_if_refused(self, seeded=s is not None):
            super().reset(seed=s)
            if s is not None:
                core.seed(s)
            core.reset(self._obs, self._info)
        self._batch.renderer.reset(self._batch.positions(self._info))
        return self._obs[0].copy(), self._batch.info_dicts(self._info)[0]

    @serialised
    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        a = _as_actions(action, (1,))
        self._batch.core.step(a, self._obs, self._rew, self._term, self._trunc, self._info)
        if self.render_mode is not None:
            self._batch.renderer.record(self._batch.positions(self._info))
        return (
            self._obs[0].copy(),
            float(self._rew[0]),
            bool(self._term[0]),
            bool(self._trunc[0]),
            self._batch.info_dicts(self._info)[0],
        )

    @serialised
    def render(self) -> np.ndarray | None:  # type: ignore[override]
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'.")
            return None
        return self._batch.renderer.frame(self._batch.core, 0)

    @serialised
    def state_dict(self) -> dict[str, float]:
        """The continuous state in float64: p (momentum), phi (the hinge's true angle), phid,
        psi, x, y, the reward axis (axis_x, axis_y), the step count, whether a reset is
        pending, and the episode's `phi_offset` (phi less the drive's angle)."""
        return self._batch.core.env_state(0)

    @serialised
    def get_state(self) -> bytes:
        """The exact kernel state (dynamics, random stream, parameters) as bytes."""
        return self._batch.core.get_state()

    @serialised
    def set_state(self, state: bytes) -> None:
        """Restores a state from get_state(); a foreign or corrupted one raises ValueError."""
        self._batch.core.set_state(state)
        self._batch.core.observe(self._obs)

    @serialised
    def __getstate__(self) -> dict[str, Any]:
        return {"kwargs": self._init_kwargs, "np_random": self._np_random, **self._batch.getstate()}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state["kwargs"])  # type: ignore[misc]
        self._batch.setstate(state)
        self._batch.core.observe(self._obs)
        self._np_random = state["np_random"]


def _vector_episodes(
    num_envs: Any, max_episode_steps: Any, autoreset_mode: Any
) -> tuple[int, AutoresetMode, int | None]:
    """A vector env's episode arguments checked: num_envs, its autoreset mode (Gymnasium's
    enum or its name) and max_episode_steps (an int >= 1 or None); a bad one is a
    ValueError naming it."""
    n = _check_num_envs(num_envs)
    mode = _AUTORESET.get(autoreset_mode)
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
    return n, mode, None if max_episode_steps is None else int(max_episode_steps)


class _VectorFace:
    """What the kernel's vector envs (``RollerRacerVectorEnv``, the goal task's
    ``RollerRacerGoalVectorEnv``) share past their spaces and steps: the checked reset
    arguments, rendering, the exact state, the parameters and pickling."""

    num_envs: int
    render_mode: str | None
    _batch: _Batch
    _init_kwargs: dict[str, Any]
    _np_random: Any

    def _reset_args(self, seed: Any, options: Any, where: str) -> tuple[np.ndarray | None, Any]:
        """The reset's mask (options["reset_mask"], or None) and seed, checked before the
        seeds change anything."""
        n = self.num_envs
        options = _check_options(options, ("reset_mask",), where)
        mask = None
        if "reset_mask" in options:
            mask = np.ascontiguousarray(options["reset_mask"])
            if mask.dtype != np.bool_ or mask.shape != (n,):
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},)")
        if isinstance(seed, (list, tuple)) and len(seed) != n:
            raise ValueError(f"a list of seeds must have num_envs = {n} entries, got {len(seed)}")
        return mask, seed

    def _seed(self, seed: Any, reset: Callable[..., Any]) -> None:
        """Seeds the envs as a vector env's reset does: a list seeds env i with seed[i], an
        int env i with seed + i (``reset``: Gymnasium's VectorEnv.reset, for np_random)."""
        if isinstance(seed, (list, tuple)):
            self._batch.seed_each(seed)
            reset(seed=None)
        elif seed is not None:
            s = _check_seed(seed)
            reset(seed=s)
            self._batch.core.seed(s)

    @serialised
    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array'.")
            return None
        return tuple(self._batch.renderer.frame(self._batch.core, i) for i in range(self.num_envs))

    @serialised
    def state_dict(self, index: int) -> dict[str, float]:
        """The float64 state of env ``index`` (see ``RollerRacerEnv.state_dict``)."""
        return self._batch.core.env_state(index)

    @serialised
    def get_state(self) -> bytes:
        """The exact kernel state of all envs as bytes."""
        return self._batch.core.get_state()

    @serialised
    def set_state(self, state: bytes) -> None:
        """Restores a state from get_state(); a foreign or corrupted one raises ValueError."""
        self._batch.core.set_state(state)

    @serialised
    def env_params(self, index: int) -> dict[str, float]:
        """The parameters env ``index`` runs with now (per env under domain randomization)."""
        return self._batch.core.env_params(index)

    @serialised
    def __getstate__(self) -> dict[str, Any]:
        return {"kwargs": self._init_kwargs, "np_random": self._np_random, **self._batch.getstate()}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state["kwargs"])  # type: ignore[misc]
        self._batch.setstate(state)
        self._np_random = state["np_random"]


class RollerRacerVectorEnv(_VectorFace, VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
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
        score_axis: str = _DEFAULTS["score_axis"],
        score_bound: str = _DEFAULTS["score_bound"],
        bound_gait: str = _DEFAULTS["bound_gait"],
        phi_offset: float = _DEFAULTS["phi_offset"],
        phi_offset_spread: float = _DEFAULTS["phi_offset_spread"],
        backlash: float = _DEFAULTS["backlash"],
        obs_noise: float = _DEFAULTS["obs_noise"],
        action_delay: int = _DEFAULTS["action_delay"],
        render_mode: str | None = None,
        max_episode_steps: int | None = _DEFAULTS["max_episode_steps"],
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    ) -> None:
        self._init_kwargs = _arguments(
            locals(), "num_envs", "render_mode", "max_episode_steps", "autoreset_mode"
        )
        self.num_envs, mode, steps = _vector_episodes(num_envs, max_episode_steps, autoreset_mode)
        env_cfg = {
            k: v
            for k, v in self._init_kwargs.items()
            if k not in ("num_envs", "max_episode_steps", "autoreset_mode")
        }
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self._batch = _Batch(
            self,
            env_cfg,
            self.num_envs,
            _fresh_seed(),
            max_episode_steps=steps,
            autoreset_mode="next_step" if mode == AutoresetMode.NEXT_STEP else "same_step",
        )
        self.single_observation_space = self._batch.observation_space
        self.single_action_space = self._batch.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._od = self._batch.obs_dim

    @serialised
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        n = self.num_envs
        mask, seed = self._reset_args(seed, options, "RollerRacerVectorEnv.reset")
        core = self._batch.core
        obs = np.empty((n, self._od), dtype=np.float32)
        info = self._batch.info_buffer()
        with self._batch.undone_if_refused(self, seeded=seed is not None):
            self._seed(seed, super().reset)
            if mask is not None:
                core.observe(obs)
            core.reset(obs, info, mask)
        self._batch.renderer.reset(self._batch.positions(info), mask)
        return obs, self._batch.info_arrays(info, np.zeros(n, dtype=bool))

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
        info = np.empty((self._batch.core.info_dim, n))  # one row per field
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        final = np.empty_like(obs) if same_step else None
        self._batch.core.step(a, obs, rew, term, trunc, info, final)
        renderer = self._batch.renderer
        if self.render_mode is not None:
            renderer.record(self._batch.positions(info))
        if not same_step:
            return obs, rew, term, trunc, self._batch.info_arrays(info, term)
        done = term | trunc
        if np.count_nonzero(done) == 0:  # (faster than done.any() on small arrays)
            return obs, rew, term, trunc, self._batch.info_arrays(info, term)
        if self.render_mode is not None:
            renderer.reset(np.zeros((n, 2)), done)
        # SAME_STEP: the ending envs' info is that of their reset; the last step's goes
        # to final_info, the last observation to final_obs, as Gymnasium's SyncVectorEnv.
        final_info = self._batch.info_arrays(info, term, mask=done, copy=True)
        info[:, done] = 0.0
        info[_SCORE, done] = np.nan  # a fresh episode has no score yet
        info[_BOUND, done] = self._batch.core.bounds()[done]  # the new vehicles' (NaN unmeasured)
        infos = self._batch.info_arrays(info, np.zeros(n, dtype=bool))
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
