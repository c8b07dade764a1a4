"""The optimal-control bound: the fastest periodic gait any drive within the limits can make.

``optimal_gait`` solves the periodic optimal-control problem of the reduced equation
(docs/dynamics.md §2, §3, §10) by direct multiple shooting with CasADi and IPOPT:

    maximise   k_x - ctrl_cost_weight * mean((phid / phid_max)^2)
    over       the period T and phidd(t), piecewise constant on a uniform mesh of K intervals
    subject to phi' = phid, phid' = phidd, the reduced equation for v1, the reconstruction
               for psi, x, y (each interval integrated by RK4), periodic phi, phid, v1, psi
               (the heading returns: a drifting heading is a circle, no progress),
               mean psi = 0 (so k_x = x(T) / T: the displacement along the mean heading),
               |phi| <= phi_max, |phid| <= phid_max, |phidd| <= phidd_max.

The objective is the env's mean reward per step in the periodic regime: the forward term is
the speed along the axis, the control cost ``ctrl_cost_weight * a^2`` with a = phid / phid_max
(the velocity-mode action that commands the rate). The problem is not convex (phi = 0 is a
stationary point, and strokes of different shapes are local optima), so it is solved from
several starts — stroke gaits from the kernel's closed form (``roller_racer._core.
optimal_stroke``), sinusoids, two strokes per period — on a coarse mesh, and the best is
refined on the full mesh.

CasADi needs the reduced equation as a symbolic expression, so this module writes it once
more (``reduced_v1_dot``), from docs/dynamics.md; the tests check it against the kernel's to
rounding, and every result is verified by the kernel itself: the solver's phi(t) is re-run
through the monodromy of ``analysis.gait_regime`` (``speed`` is the kernel's value,
``objective`` the solver's).

CasADi is an optional dependency: ``pip install "roller-racer[optimal]"``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from roller_racer import _core
from roller_racer.params import Limits, RacerParams, coerce_limits, coerce_params

#: Names of the limits, in the order they are reported.
LIMIT_NAMES = ("phi_max", "phid_max", "phidd_max")
#: A limit binds when the gait comes within this fraction of it.
BINDING_RTOL = 1e-4


def reduced_v1_dot(
    phi: Any,
    phid: Any,
    phidd: Any,
    v1: Any,
    params: RacerParams,
    dynamics: str = "derived",
    sin: Callable[[Any], Any] = np.sin,
    cos: Callable[[Any], Any] = np.cos,
) -> Any:
    """dv1/dt of the reduced equation (docs/dynamics.md §2, §4) for any arithmetic type:
    floats and arrays with numpy's sin and cos, CasADi expressions with CasADi's."""
    p = params
    j1 = p.I1 + p.I2 + p.m1 * p.a1**2 + p.m2 * (p.a2**2 + p.c1**2 - p.c2**2)
    j2 = p.I2 + p.m2 * (p.a2**2 - p.c2**2)
    if dynamics == "derived":
        delta, eps, sigma = p.c1 * p.a2 * p.m2 - p.c2 * p.a1 * p.m1, p.m1 * p.a1 - p.c1 * p.m2, -1
    elif dynamics == "printed":
        delta, eps, sigma = p.c1 * p.a2 * p.m2 + p.c2 * p.a1 * p.m1, p.m1 * p.a1 + p.c1 * p.m2, 1
    else:
        raise ValueError(f"dynamics must be 'derived' or 'printed', got {dynamics!r}")
    s, c = sin(phi), cos(phi)
    s1 = p.c1 * c + p.c2
    s2 = p.c1 + p.c2 * c
    den = j1 * s**2 + (p.m1 + p.m2) * s1**2
    a = -phid * s * (j1 * s2 + delta * s1) / (s1 * den)
    b1 = phidd * s * (j1 * p.c2 - j2 * s1) / den
    b2 = (
        phid**2 * (j1 * p.c1 * p.c2 * s**2 - s1 * (p.c1 * delta * c + eps * p.c2 * s1)) / (s1 * den)
    )
    kb = p.b1**2 * p.k1 + p.b2**2 * p.k2
    cf = 2 * (kb * s**2 + p.k1 * s1**2 + p.k2 * s2**2) / den
    d = (
        2
        * phid
        * s
        * (p.c1 * p.k2 * (p.b2**2 - p.c2**2) * c - p.c2 * (p.b1**2 * p.k1 + p.c1**2 * p.k2))
        / den
    )
    # derived: -B + D with B = B1 + B2; printed: + B1 + B2 - D (with delta', eps')
    return (a - cf) * v1 + sigma * (b1 + b2) - sigma * d


@dataclass(frozen=True)
class OptimalGait:
    """A solution of the periodic optimal-control problem (see the module docs).

    ``t`` holds the K + 1 mesh nodes of one period (t[0] = 0, t[K] = T), ``phi`` and ``phid``
    the gait at them, ``phidd`` the K piecewise-constant accelerations between them.
    """

    speed: float
    """k_x of the gait (m/s), computed by the kernel's monodromy from the samples."""
    reward_rate: float
    """speed - ctrl_cost_weight * ctrl_cost: the env's mean reward per step on the gait."""
    ctrl_cost: float
    """mean((phid / phid_max)^2) over the period."""
    period: float
    """The period T (s)."""
    t: np.ndarray
    phi: np.ndarray
    phid: np.ndarray
    phidd: np.ndarray
    binding: tuple[str, ...]
    """The limits the gait reaches (within BINDING_RTOL)."""
    objective: float
    """The solver's own value of the objective (its RK4 integration of the mesh)."""
    ctrl_cost_weight: float
    params: RacerParams
    limits: Limits
    dynamics: str
    mesh: int
    regime: dict[str, float]
    """The kernel's periodic regime of the gait (kx, psi_star, lambda, heading_turn, ...)."""
    starts: list[dict[str, Any]] = field(default_factory=list)
    """Each start: its label, the solver's status and objective on the coarse mesh."""
    solve_seconds: float = 0.0
    solution: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)
    """The solver's mesh solution (states X, controls U, period T), for warm starts."""

    def phi_at(self, t: Any) -> np.ndarray:
        """phi at any time(s) t (periodic), exact between the nodes (phidd is constant there)."""
        return _piecewise_quadratic(self, np.asarray(t, dtype=float))

    def policy(self, dt: float = 0.02, action_mode: str = "velocity") -> Any:
        """A closed-loop policy with SB3's ``predict`` signature that tracks the gait in the
        env (commanded rate (phi_gait(t + dt) - phi_observed) / dt, as ``NSharpGait``)."""
        from roller_racer.gaits import TabulatedGait

        return TabulatedGait(self.phi_at, self.period, dt, self.limits, action_mode)

    def summary(self) -> str:
        """One line: the bound, the objective when there is a control cost, what binds."""
        cost = (
            f", reward rate {self.reward_rate:.4f} (ctrl_cost_weight {self.ctrl_cost_weight:g})"
            if self.ctrl_cost_weight
            else ""
        )
        return (
            f"k_x = {self.speed:.4f} m/s{cost}, T = {self.period:.4f} s, "
            f"max |phi| {np.abs(self.phi).max():.4f} rad, max |phid| "
            f"{np.abs(self.phid).max():.3f} rad/s; binding limits: "
            f"{', '.join(self.binding) or 'none'}"
        )


def _piecewise_quadratic(g: OptimalGait, t: np.ndarray) -> np.ndarray:
    tt = np.mod(t, g.period)
    h = g.period / g.mesh
    k = np.clip((tt / h).astype(int), 0, g.mesh - 1)
    tau = tt - g.t[k]
    return g.phi[k] + g.phid[k] * tau + 0.5 * g.phidd[k] * tau**2


def optimal_gait(
    params: RacerParams | dict[str, float] | None = None,
    limits: Limits | dict[str, float] | None = None,
    dynamics: str = "derived",
    ctrl_cost_weight: float = 0.0,
    mesh: int = 400,
    start_mesh: int = 100,
    period_range: tuple[float, float] = (0.05, 5.0),
    warm_start: OptimalGait | None = None,
    tol: float = 1e-10,
    verbose: bool = False,
) -> OptimalGait:
    """The fastest periodic gait under the drive's limits (the optimal-control bound), or with
    ``ctrl_cost_weight > 0`` the gait of the largest mean reward. See the module docs.

    ``mesh`` is the number of intervals of the final solve, ``start_mesh`` that of the starts;
    ``warm_start`` adds a previous solution as a start (continuation over a parameter).
    Raises ValueError for bad arguments and RuntimeError when no start converges.
    """
    ca = _casadi()
    p = coerce_params(params)
    lim = coerce_limits(limits)
    w = float(ctrl_cost_weight)
    if not (np.isfinite(w) and w >= 0):
        raise ValueError(f"ctrl_cost_weight must be finite and >= 0, got {ctrl_cost_weight!r}")
    for name, k in (("mesh", mesh), ("start_mesh", start_mesh)):
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 20 <= k <= 20000:
            raise ValueError(f"{name} must be an int in [20, 20000], got {k!r}")
    lo, hi = (float(x) for x in period_range)
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"period_range must be (lo, hi) with 0 < lo < hi, got {period_range!r}")
    if dynamics not in ("derived", "printed"):
        raise ValueError(f"dynamics must be 'derived' or 'printed', got {dynamics!r}")
    t_start = time.perf_counter()
    coarse = int(start_mesh)
    problem = _Problem(ca, p, lim, dynamics, w, lo, hi, tol, verbose)
    found: list[tuple[float, dict[str, np.ndarray]]] = []
    starts: list[dict[str, Any]] = []
    for label, guess in _starts(p, lim, dynamics, w, warm_start, lo, hi):
        status, value, sol = problem.solve(coarse, problem.start(guess(coarse)))
        starts.append({"start": label, "status": status, "objective": value})
        if status == "ok":
            found.append((value, sol))
    if not found:
        raise RuntimeError(f"no start of the optimal-control problem converged: {starts}")
    # Refine the best coarse solutions in turn. Their controls, repeated, are feasible on
    # a mesh that is a multiple of the coarse one, so a refinement that ends lower than
    # its start has left for another local optimum: then the next one is refined.
    found.sort(key=lambda r: -r[0])
    refined: tuple[float, dict[str, Any]] | None = None
    for value0, sol0 in found[:3]:
        status, value, sol = problem.solve(int(mesh), problem.resample(sol0, int(mesh)))
        if status == "ok" and (refined is None or value > refined[0]):
            refined = (value, sol)
        if status == "ok" and value >= value0 - 1e-6 * abs(value0):
            break
    if refined is None:
        raise RuntimeError(f"the refinement on {mesh} intervals did not converge")
    value, sol = refined
    return _result(sol, value, p, lim, dynamics, w, int(mesh), starts, t_start)


def _casadi() -> Any:
    try:
        import casadi
    except ImportError as e:  # pragma: no cover - depends on the installation
        raise ImportError(
            'optimal_gait needs CasADi: pip install "roller-racer[optimal]" (or casadi)'
        ) from e
    return casadi


class _Problem:
    """The NLP on a mesh of K intervals, built once per K."""

    def __init__(
        self,
        ca: Any,
        p: RacerParams,
        lim: Limits,
        dynamics: str,
        w: float,
        lo: float,
        hi: float,
        tol: float,
        verbose: bool,
    ) -> None:
        self.ca, self.p, self.lim, self.dynamics = ca, p, lim, dynamics
        self.w, self.lo, self.hi, self.tol, self.verbose = w, lo, hi, tol, verbose
        self.step = self._rk4(substeps=2)
        self._built: dict[int, Any] = {}

    def _rhs(self, x: Any, u: Any) -> Any:
        ca, p = self.ca, self.p
        phi, phid, v1, psi = x[0], x[1], x[2], x[3]
        s1 = p.c1 * ca.cos(phi) + p.c2
        omega = -(v1 * ca.sin(phi) + p.c2 * phid) / s1
        v2 = -p.c1 * omega
        return ca.vertcat(
            phid,
            u,
            reduced_v1_dot(phi, phid, u, v1, p, self.dynamics, ca.sin, ca.cos),
            omega,
            v1 * ca.cos(psi) - v2 * ca.sin(psi),
            v1 * ca.sin(psi) + v2 * ca.cos(psi),
            psi,
            (phid / self.lim.phid_max) ** 2,
        )

    def _rk4(self, substeps: int) -> Any:
        ca = self.ca
        x, u, h = ca.SX.sym("x", 8), ca.SX.sym("u"), ca.SX.sym("h")
        y, hh = x, h / substeps
        for _ in range(substeps):
            k1 = self._rhs(y, u)
            k2 = self._rhs(y + hh / 2 * k1, u)
            k3 = self._rhs(y + hh / 2 * k2, u)
            k4 = self._rhs(y + hh * k3, u)
            y = y + hh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return ca.Function("rk4", [x, u, h], [y])

    def _build(self, K: int) -> Any:
        if K in self._built:
            return self._built[K]
        ca, lim = self.ca, self.lim
        opti = ca.Opti()
        X = opti.variable(8, K + 1)
        U = opti.variable(1, K)
        T = opti.variable()
        opti.subject_to(X[:, 1:] == self.step.map(K)(X[:, :-1], U, T / K))
        opti.subject_to(X[0:4, K] == X[0:4, 0])  # periodic phi, phid, v1, psi
        opti.subject_to(X[4:8, 0] == 0)  # x, y, integral of psi, integral of a^2
        opti.subject_to(X[6, K] == 0)  # mean heading 0: k_x = x(T) / T
        opti.subject_to(X[1, 0] == 0)  # phase: t = 0 at a turning point,
        opti.subject_to(X[0, 0] <= 0)  # the lower one
        opti.subject_to(opti.bounded(-lim.phi_max, X[0, :], lim.phi_max))
        opti.subject_to(opti.bounded(-lim.phid_max, X[1, :], lim.phid_max))
        opti.subject_to(opti.bounded(-lim.phidd_max, U, lim.phidd_max))
        opti.subject_to(opti.bounded(self.lo, T, self.hi))
        J = (X[4, K] - self.w * X[7, K]) / T
        opti.minimize(-J)
        opti.solver(
            "ipopt",
            {"print_time": False, "expand": True},
            {
                "print_level": 5 if self.verbose else 0,
                "sb": "yes",
                # the bound must be feasible: no relaxation of |phi|, |phid|, |phidd| <= max
                "bound_relax_factor": 0.0,
                # the starts sit on the limits (bang-bang phidd, full strokes): a small
                # initial barrier keeps the first steps from throwing them far inside
                "mu_init": 1e-4,
                "max_iter": 3000,
                "tol": self.tol,
            },
        )
        self._built[K] = (opti, X, U, T, J)
        return self._built[K]

    def solve(self, K: int, guess: dict[str, np.ndarray]) -> tuple[str, float, dict[str, Any]]:
        opti, X, U, T, J = self._build(K)
        opti.set_initial(X, guess["X"])
        opti.set_initial(U, guess["U"])
        opti.set_initial(T, guess["T"])
        try:
            sol = opti.solve()
            status = "ok"
        except RuntimeError:
            sol = opti.debug
            status = str(sol.stats().get("return_status", "failed"))
        out = {
            "X": np.asarray(sol.value(X)),
            "U": np.atleast_1d(np.asarray(sol.value(U))).reshape(-1),
            "T": float(sol.value(T)),
        }
        return status, float(sol.value(J)), out

    def resample(self, sol: dict[str, Any], K: int) -> dict[str, np.ndarray]:
        """A solution moved to a mesh of K intervals: its controls sampled piecewise and the
        states integrated from its initial state, so that the guess obeys the dynamics."""
        return self.start({"x0": sol["X"][:, 0], "U": _controls_on(sol["U"], K), "T": sol["T"]})

    def start(self, guess: dict[str, Any]) -> dict[str, np.ndarray]:
        """States integrated from x0 under the controls U: a guess that obeys the dynamics
        (periodic up to the mesh's integration error when x0 is the periodic state)."""
        U, T = np.asarray(guess["U"], dtype=float), float(guess["T"])
        K = len(U)
        X = np.empty((8, K + 1))
        X[:, 0] = guess["x0"]
        X[:, 1:] = np.asarray(self.step.mapaccum(K)(X[:, 0], U[None, :], T / K))
        return {"X": X, "U": U, "T": np.array(T)}


def _starts(
    p: RacerParams,
    lim: Limits,
    dynamics: str,
    w: float,
    warm: OptimalGait | None,
    lo: float,
    hi: float,
) -> list[tuple[str, Callable[[int], dict[str, np.ndarray]]]]:
    """Initial gaits as functions of the mesh size (strokes, sinusoids, the warm start)."""
    out: list[tuple[str, Callable[[int], dict[str, np.ndarray]]]] = []
    pd, ld = p.as_dict(), lim.as_dict()

    def stroke(amp: float, rate: float) -> Callable[[int], dict[str, np.ndarray]]:
        def make(K: int) -> dict[str, np.ndarray]:
            t, phi, phid, _ = (np.array(v) for v in _core.stroke_gait(amp, rate, lim.phidd_max, K))
            return _guess(p, lim, dynamics, float(t[-1]), t, phi, phid)

        return make

    best = _core.optimal_stroke(pd, ld, w, dynamics)
    out.append(
        (
            f"stroke A={best['amplitude']:.3f} rate={best['rate']:.2f}",
            stroke(best["amplitude"], best["rate"]),
        )
    )
    for fa, fr in ((1.0, 1.0), (0.6, 0.6), (1.0, 0.4)):
        out.append(
            (f"stroke {fa:g} phi_max, {fr:g} phid_max", stroke(fa * lim.phi_max, fr * lim.phid_max))
        )
    for strokes, fa in ((1, 0.9), (2, 0.9), (1, 0.5)):
        amp = fa * lim.phi_max
        # the fastest sinusoid of this amplitude within the rate and acceleration limits
        w_max = min(lim.phid_max / amp, np.sqrt(lim.phidd_max / amp))
        period = float(np.clip(strokes * 2 * np.pi / w_max * 1.1, lo, hi))

        def sinus(
            K: int, amp: float = amp, period: float = period, strokes: int = strokes
        ) -> dict[str, np.ndarray]:
            t = np.linspace(0.0, period, K + 1)
            om = 2 * np.pi * strokes / period
            return _guess(
                p, lim, dynamics, period, t, -amp * np.cos(om * t), amp * om * np.sin(om * t)
            )

        out.append((f"sinusoid A={amp:.2f}, {strokes} per period", sinus))
    if warm is not None:
        sol = warm.solution
        out.append(
            (
                "warm start",
                lambda K: {"x0": sol["X"][:, 0], "U": _controls_on(sol["U"], K), "T": sol["T"]},
            )
        )
    return out


def _guess(
    p: RacerParams,
    lim: Limits,
    dynamics: str,
    period: float,
    t: np.ndarray,
    phi: np.ndarray,
    phid: np.ndarray,
) -> dict[str, Any]:
    """A start from samples of a gait: the controls are the slopes of phid, the initial
    state is the gait's periodic state from the kernel (v1(0) = Q(0), psi(0) set so that
    the mean heading is 0); the problem integrates the states from it (``Problem.start``)."""
    reg = _core.periodic_regime_samples(
        list(t[:-1]), list(phi[:-1]), list(phid[:-1]), period, p.as_dict(), dynamics
    )
    x0 = np.array([phi[0], phid[0], reg["v1_0"], -reg["psi_star"], 0.0, 0.0, 0.0, 0.0])
    return {"x0": x0, "U": np.diff(phid) / np.diff(t), "T": np.array(period)}


def _controls_on(U: np.ndarray, K: int) -> np.ndarray:
    """Piecewise-constant controls moved to a uniform mesh of K intervals (each new interval
    takes the control of the old one its midpoint falls in: exact when K is a multiple)."""
    k0 = len(U)
    mid = (np.arange(K) + 0.5) / K
    return U[np.clip((mid * k0).astype(int), 0, k0 - 1)]


def _result(
    sol: dict[str, Any],
    value: float,
    p: RacerParams,
    lim: Limits,
    dynamics: str,
    w: float,
    K: int,
    starts: list[dict[str, Any]],
    t_start: float,
) -> OptimalGait:
    X, U, T = sol["X"], sol["U"], sol["T"]
    t = np.linspace(0.0, T, K + 1)
    regime = _core.periodic_regime_samples(
        list(t[:-1]), list(X[0, :-1]), list(X[1, :-1]), T, p.as_dict(), dynamics
    )
    ctrl = float(X[7, -1] / T)
    binding = tuple(
        name
        for name, v, m in (
            ("phi_max", np.abs(X[0]).max(), lim.phi_max),
            ("phid_max", np.abs(X[1]).max(), lim.phid_max),
            ("phidd_max", np.abs(U).max(), lim.phidd_max),
        )
        if v >= m * (1 - BINDING_RTOL)
    )
    return OptimalGait(
        speed=float(regime["kx"]),
        reward_rate=float(regime["kx"]) - w * ctrl,
        ctrl_cost=ctrl,
        period=T,
        t=t,
        phi=X[0].copy(),
        phid=X[1].copy(),
        phidd=U.copy(),
        binding=binding,
        objective=value,
        ctrl_cost_weight=w,
        params=p,
        limits=lim,
        dynamics=dynamics,
        mesh=K,
        regime=dict(regime),
        starts=starts,
        solve_seconds=time.perf_counter() - t_start,
        solution=sol,
    )
