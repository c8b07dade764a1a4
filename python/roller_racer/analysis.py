"""The periodic regime of periodic gaits, k_x (the paper's eq. (22)), the best gait of the
control family (5) under the drive's limits, the optimal-control bound over every gait the
drive can make, and the steady speed of any policy in the env.

The mathematics runs in the kernel (``roller_racer._core``); see docs/dynamics.md §10.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from roller_racer import _core
from roller_racer.params import (
    Limits,
    RacerParams,
    _as_float,
    check_real,
    coerce_limits,
    coerce_params,
)
from roller_racer.tasks import EPISODE_SECONDS, TAIL_SECONDS

ParamsLike = RacerParams | dict[str, float] | None


def periodic_regime(
    alpha: float,
    N: int,
    T: float = 1.0,
    phi0: float = 0.0,
    params: ParamsLike = None,
    dynamics: str = "derived",
) -> dict[str, float]:
    """The periodic regime of the family (5) gait (alpha, N, T, phi0).

    Returns ``kx`` (m/s), ``psi_star`` (mean heading with psi(0) = 0), ``p0`` and ``v1_0``
    (momentum and speed at t = 0 on the periodic solution, the paper's Q(0)), ``lambda``
    (decay of a perturbation per period), ``dx``, ``dy`` (displacement of P per period),
    ``heading_turn`` (heading turned per period; 0 for phi0 = 0) and ``radius`` (of the
    circle P drifts on; inf when the heading does not turn).
    """
    return _core.periodic_regime(
        _as_float(alpha, "alpha"),
        _n(N),
        _as_float(T, "T"),
        _as_float(phi0, "phi0"),
        coerce_params(params).as_dict(),
        dynamics,
    )


def periodic_speed(
    alpha: float,
    N: int,
    T: float = 1.0,
    phi0: float = 0.0,
    params: ParamsLike = None,
    dynamics: str = "derived",
) -> float:
    """k_x of the family (5) gait: the drift speed of P in the periodic regime (m/s)."""
    return float(periodic_regime(alpha, N, T, phi0, params, dynamics)["kx"])


def kx_curve(
    alphas: Any, N: int, T: float = 1.0, params: ParamsLike = None, dynamics: str = "derived"
) -> np.ndarray:
    """k_x at each amplitude in ``alphas`` (phi0 = 0), computed in parallel by the kernel."""
    a = np.ascontiguousarray(alphas, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f"alphas must be one-dimensional, got shape {a.shape}")
    return _core.kx_curve(a, _n(N), _as_float(T, "T"), coerce_params(params).as_dict(), dynamics)


def gait_regime(
    t: Any,
    phi: Any,
    phid: Any,
    T: float,
    params: ParamsLike = None,
    dynamics: str = "derived",
) -> dict[str, float]:
    """The periodic regime of any periodic gait given by samples of phi and phid at times
    0 <= t_0 < ... < T (cubic Hermite interpolation, wrapped around the period)."""
    return _core.periodic_regime_samples(
        [float(x) for x in np.ravel(t)],
        [float(x) for x in np.ravel(phi)],
        [float(x) for x in np.ravel(phid)],
        _as_float(T, "T"),
        coerce_params(params).as_dict(),
        dynamics,
    )


def alpha_max(
    N: int, T: float, limits: Limits | dict[str, float] | None = None
) -> tuple[float, str]:
    """The largest amplitude of the family (5) gait (N, T) within the drive's limits, and
    the name of the limit that sets it (phi_max, phid_max or phidd_max)."""
    return _core.alpha_max(_n(N), _as_float(T, "T"), coerce_limits(limits).as_dict())


def optimize_family(
    params: ParamsLike = None,
    limits: Limits | dict[str, float] | None = None,
    T: float | None = None,
    N_max: int = 8,
    dynamics: str = "derived",
) -> dict[str, Any]:
    """The largest k_x of the family (5) with phi0 = 0 over N = 0..N_max, the amplitude and
    (when ``T`` is None) the period, subject to |phi| <= phi_max, peak rate <= phid_max and
    peak acceleration <= phidd_max. Returns dict(speed, N, alpha, T, binding)."""
    return _core.optimize_family(
        coerce_params(params).as_dict(),
        coerce_limits(limits).as_dict(),
        None if T is None else _as_float(T, "T"),
        _n(N_max),
        dynamics,
    )


def optimal_stroke(
    params: ParamsLike = None,
    limits: Limits | dict[str, float] | None = None,
    ctrl_cost_weight: float = 0.0,
    dynamics: str = "derived",
) -> dict[str, Any]:
    """The best stroke gait — phi from -A to +A and back at the acceleration limit, cruising
    at a rate — in closed form by the kernel (a fraction of a second): the optimal-control
    bound wherever its optimum has this shape, as at the default limits (``optimal_gait``
    checks it). Returns dict(speed, reward_rate, ctrl_cost, amplitude, rate, accel, T,
    binding, regime)."""
    return _core.optimal_stroke(
        coerce_params(params).as_dict(),
        coerce_limits(limits).as_dict(),
        _as_float(ctrl_cost_weight, "ctrl_cost_weight"),
        dynamics,
    )


def optimal_waisted_stroke(
    params: ParamsLike = None,
    limits: Limits | dict[str, float] | None = None,
    dynamics: str = "derived",
) -> dict[str, Any]:
    """The best waisted stroke (``gaits.WaistedStrokeGait``: the stroke with a slow waist,
    the shape collocation finds on slow vehicles) by the kernel, at the best stroke's
    amplitude: the bound of the tasks with ``bound_gait="waisted"`` (docs/tasks.md). Never
    slower than ``optimal_stroke`` (the stroke is its widest waist). Returns dict(speed,
    amplitude, rate, waist, peak, T, stroke_speed)."""
    return _core.optimal_waisted_stroke(
        coerce_params(params).as_dict(), coerce_limits(limits).as_dict(), dynamics
    )


def stroke_speed(
    amplitude: float,
    rate: float,
    params: ParamsLike = None,
    limits: Limits | dict[str, float] | None = None,
    dynamics: str = "derived",
) -> float:
    """k_x of the stroke gait (``optimal_stroke``'s shape) of ``amplitude`` cruising at
    ``rate``, at the drive's acceleration limit: the periodic regime of the exact gait."""
    lim = coerce_limits(limits)
    amplitude = check_real(amplitude, "amplitude", 0.0, lim.phi_max, True, " (the drive's phi_max)")
    rate = check_real(rate, "rate", 0.0, lim.phid_max, True, " (the drive's phid_max)")
    t, phi, phid, _ = (np.array(v) for v in _core.stroke_gait(amplitude, rate, lim.phidd_max, 2000))
    return float(gait_regime(t[:-1], phi[:-1], phid[:-1], t[-1], params, dynamics)["kx"])


def optimal_gait(
    params: ParamsLike = None,
    limits: Limits | dict[str, float] | None = None,
    dynamics: str = "derived",
    ctrl_cost_weight: float = 0.0,
    **kwargs: Any,
) -> Any:
    """The optimal-control bound: the fastest periodic gait under the drive's limits (with
    ``ctrl_cost_weight > 0``, the largest mean reward), by direct collocation with CasADi and
    IPOPT. Returns an ``roller_racer.optimal.OptimalGait`` (``speed``, ``reward_rate``,
    ``period``, ``t``, ``phi``, ``phid``, ``phidd``, ``binding``, ``policy()``); see that
    module for the problem and the keyword arguments. Needs the ``optimal`` extra."""
    from roller_racer.optimal import optimal_gait as solve

    return solve(params, limits, dynamics, ctrl_cost_weight, **kwargs)


class Policy(Protocol):
    """Anything with SB3's ``predict`` signature."""

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]: ...


def rollout(
    policy: Policy,
    seconds: float = EPISODE_SECONDS,
    env_kwargs: dict[str, Any] | None = None,
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """Runs ``policy`` in one ``RollerRacerEnv`` for ``seconds`` (no time limit) and returns
    arrays over the steps: t, x, y, phi, phid, v1, psi, action, reward."""
    from roller_racer.env import RollerRacerEnv

    env = RollerRacerEnv(**(env_kwargs or {}))
    dt = env.dt
    gait_dt = getattr(policy, "dt", None)
    if gait_dt is not None and abs(gait_dt - dt) > 1e-12:
        raise ValueError(f"the policy acts every {gait_dt} s but the env steps every {dt} s")
    steps = int(round(seconds / dt))
    if steps < 1:
        raise ValueError(f"seconds must cover at least one step of {dt} s, got {seconds}")
    obs, info = env.reset(seed=seed)
    out = {k: np.empty(steps + 1) for k in ("t", "x", "y", "phi", "phid", "v1", "psi")}
    out["action"] = np.zeros(steps + 1)
    out["reward"] = np.zeros(steps + 1)

    def record(k: int, obs: np.ndarray, info: dict[str, Any]) -> None:
        s = env.state_dict()
        out["t"][k] = k * dt
        out["x"][k], out["y"][k] = info["x"], info["y"]
        out["phi"][k], out["phid"][k], out["psi"][k] = s["phi"], s["phid"], s["psi"]
        out["v1"][k] = obs[2]

    record(0, obs, info)
    state = None
    start = np.array([True])
    for k in range(1, steps + 1):
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.array([False])
        obs, reward, terminated, _, info = env.step(np.asarray(action, dtype=np.float32).reshape(1))
        if terminated:
            raise RuntimeError(f"numerical failure at t = {k * dt:.2f} s")
        record(k, obs, info)
        out["action"][k] = float(np.asarray(action).ravel()[0])
        out["reward"][k] = reward
    return out


def steady_speed(
    policy: Policy,
    seconds: float = EPISODE_SECONDS,
    tail: float = TAIL_SECONDS,
    env_kwargs: dict[str, Any] | None = None,
    seed: int = 0,
) -> float:
    """The speed of ``policy`` in its periodic regime: the net displacement of P over the
    last ``tail`` seconds of a ``seconds``-long run, divided by ``tail`` (m/s). The friction
    time constant is about 20 s, so the default run is far past the transient."""
    if not 0 < tail <= seconds:
        raise ValueError(f"tail must be in (0, seconds], got tail={tail}, seconds={seconds}")
    return tail_speed(rollout(policy, seconds, env_kwargs, seed), tail)


def tail_speed(run: dict[str, np.ndarray], tail: float) -> float:
    """Net displacement of P over the last ``tail`` seconds of a rollout, over ``tail``."""
    dt = run["t"][1] - run["t"][0]
    k = int(round(tail / dt))
    if not 0 < k < len(run["t"]):
        raise ValueError(f"tail must be in (0, {run['t'][-1]}] s, got {tail}")
    dx = run["x"][-1] - run["x"][-1 - k]
    dy = run["y"][-1] - run["y"][-1 - k]
    return float(np.hypot(dx, dy) / (run["t"][-1] - run["t"][-1 - k]))


def _n(N: Any) -> int:
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 0:
        raise ValueError(f"N must be an int >= 0, got {N!r}")
    return int(N)


def best_strokes(
    params: list[dict[str, float]], env_kwargs: dict[str, Any] | None = None
) -> list[dict[str, Any]]:
    """Each vehicle's best stroke (``optimal_stroke``: speed, amplitude, rate, T, ...) under
    the limits and dynamics of ``env_kwargs``; the kernel releases the GIL, so two run at a
    time."""
    from concurrent.futures import ThreadPoolExecutor

    kw = env_kwargs or {}
    limits, dynamics = kw.get("limits"), kw.get("dynamics", "derived")
    with ThreadPoolExecutor(2) as pool:
        return list(pool.map(lambda p: optimal_stroke(p, limits, 0.0, dynamics), params))


def bound_of(env_kwargs: dict[str, Any]) -> float:
    """The optimal-control bound's k_x (m/s) of an env configuration's own vehicle (its
    ``params``, not the vehicles a randomisation draws around them): the kernel's
    ``info["bound"]``, the speed of the best stroke gait (or of the best waisted stroke, with
    ``bound_gait="waisted"``; the collocation over every gait agrees with it,
    docs/optimal.md)."""
    from roller_racer.env import RollerRacerEnv

    drop = ("domain_randomization", "min_bound", "render_mode", "score_from")
    kw = {k: v for k, v in env_kwargs.items() if k not in drop}
    return float(RollerRacerEnv(**kw, score_from=0.0).reset(seed=0)[1]["bound"])
