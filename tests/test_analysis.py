"""The periodic regime, k_x and the family (5) optimum against independent computations."""

from __future__ import annotations

from math import comb, prod

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from roller_racer import NSharpGait, SinusoidGait
from roller_racer import analysis as A

from numpy_oracle import TABLE_II, Oracle, periodic_kx, reduced_rhs


def family(alpha: float, N: int, T: float):
    """The paper's eq. (5) typed in: phi, phid and phidd as functions of t (phi0 = 0)."""
    w = 2 * np.pi / T
    C = prod((2 * n + 1) / (2 * n) for n in range(1, N + 1))

    def phi(t):
        s = np.sin(w * t)
        return (
            alpha
            * C
            * sum((-1) ** j * comb(N, j) * s ** (2 * j + 1) / (2 * j + 1) for j in range(N + 1))
        )

    def phid(t):
        return alpha * C * w * np.cos(w * t) ** (2 * N + 1)

    def phidd(t):
        return -alpha * C * w**2 * (2 * N + 1) * np.cos(w * t) ** (2 * N) * np.sin(w * t)

    return phi, phid, phidd


def scipy_kx(alpha: float, N: int, T: float, dynamics: str = "derived") -> dict[str, float]:
    """k_x of the family (5) gait by the solve_ivp oracle (``numpy_oracle.periodic_kx``)."""
    return periodic_kx(*family(alpha, N, T), T, dynamics=dynamics)


@pytest.mark.parametrize(
    "alpha, N, T",
    [(0.3, 5, 1.0), (0.8, 2, 1.0), (0.5, 0, 0.7), (0.6, 3, 1.6), (0.27, 1, 1.0), (0.75, 8, 2.0)],
)
def test_kx_matches_a_scipy_oracle(alpha, N, T):
    ref = scipy_kx(alpha, N, T)
    got = A.periodic_regime(alpha, N, T)
    assert got["kx"] == pytest.approx(ref["kx"], rel=1e-6)
    assert got["v1_0"] == pytest.approx(ref["v1_0"], rel=1e-6)
    assert got["psi_star"] == pytest.approx(ref["psi_star"], rel=1e-6, abs=1e-9)
    assert A.periodic_speed(alpha, N, T) == got["kx"]


def test_printed_variant_matches_its_scipy_oracle():
    ref = scipy_kx(0.4, 1, 1.0, "printed")
    assert A.periodic_speed(0.4, 1, 1.0, dynamics="printed") == pytest.approx(ref["kx"], rel=1e-6)


@pytest.mark.parametrize("alpha, N", [(0.8, 2), (0.4, 5)])
def test_closed_form_eq_8_equals_the_monodromy(alpha, N):
    """Q(0) = 1 / (P(T) - 1) int_0^T Psi P, P = exp(int Phi), for v1' = -Phi v1 + Psi."""
    T = 1.0
    o = Oracle(TABLE_II)
    phi, phid, phidd = family(alpha, N, T)

    def Psi(t):
        return o.v1_dot(phi(t), phid(t), phidd(t), 0.0)

    def Phi(t):
        return Psi(t) - o.v1_dot(phi(t), phid(t), phidd(t), 1.0)

    # log P(t) = int_0^t Phi, as a dense solution
    logP = solve_ivp(
        lambda t, y: [Phi(t)],
        (0, T),
        [0.0],
        method="DOP853",
        rtol=1e-12,
        atol=1e-14,
        dense_output=True,
    ).sol

    def P(t):
        return np.exp(logP(t)[0])

    PT = P(T)
    assert PT > 1  # the paper's eq. (10)
    integral = quad(lambda t: Psi(t) * P(t), 0, T, epsabs=1e-12, epsrel=1e-11, limit=200)[0]
    q0 = integral / (PT - 1)
    got = A.periodic_regime(alpha, N, T)
    assert got["v1_0"] == pytest.approx(q0, rel=1e-7)
    assert got["lambda"] == pytest.approx(1 / PT, rel=1e-8)


def test_a_long_plain_simulation_converges_to_kx():
    alpha, N, T = 0.6, 3, 1.0
    f = reduced_rhs(*family(alpha, N, T))
    periods = 200
    ts = np.arange(periods + 1) * T
    sol = solve_ivp(
        f, (0, periods * T), [0.0] * 5, method="DOP853", rtol=1e-9, atol=1e-11, t_eval=ts
    )
    x, y = sol.y[2], sol.y[3]
    last = 80
    speed = np.hypot(x[-1] - x[-1 - last], y[-1] - y[-1 - last]) / (last * T)
    assert speed == pytest.approx(A.periodic_speed(alpha, N, T), rel=2e-3)


def test_phi0_turns_the_heading_and_phi0_zero_does_not():
    straight = A.periodic_regime(0.5, 2, 1.0, 0.0)
    assert abs(straight["heading_turn"]) < 1e-8 and straight["radius"] > 1e6
    turning = A.periodic_regime(0.5, 2, 1.0, 0.1)
    assert abs(turning["heading_turn"]) > 1e-3
    # solve_ivp from the periodic state the kernel reports (v1_0, psi = 0, P at the origin),
    # with the hinge at phi0 + eq. (5): each period turns the heading and moves P by what the
    # kernel says, and P's positions at the period boundaries lie on a circle of its radius
    phi, phid, phidd = family(0.5, 2, 1.0)
    f = reduced_rhs(lambda t: 0.1 + phi(t), phid, phidd)
    sol = solve_ivp(
        f, (0, 3), [turning["v1_0"], 0, 0, 0, 0], method="DOP853", rtol=1e-11, atol=1e-13,
        t_eval=[0, 1, 2, 3],
    )  # fmt: skip
    v1, psi, x, y, _ = sol.y
    assert v1[1:] == pytest.approx([turning["v1_0"]] * 3, rel=1e-7)  # periodic
    assert np.diff(psi) == pytest.approx([turning["heading_turn"]] * 3, rel=1e-7)
    assert (x[1], y[1]) == pytest.approx((turning["dx"], turning["dy"]), rel=1e-7)
    a, b, c = (np.array([x[k], y[k]]) for k in range(3))
    cross = (b - a)[0] * (c - a)[1] - (b - a)[1] * (c - a)[0]
    circumradius = np.linalg.norm(b - a) * np.linalg.norm(c - b) * np.linalg.norm(c - a)
    assert circumradius / (2 * abs(cross)) == pytest.approx(turning["radius"], rel=1e-6)
    mirrored = A.periodic_regime(0.5, 2, 1.0, -0.1)
    assert mirrored["heading_turn"] == pytest.approx(-turning["heading_turn"], rel=1e-8)


def test_the_papers_claims_on_kx():
    # at a fixed amplitude the speed grows with N (the paper's Fig. 3 and experiments)
    for alpha in (0.2, 0.4, 0.6, 0.8):
        speeds = [A.periodic_speed(alpha, N) for N in range(6)]
        assert np.all(np.diff(speeds) > 0), (alpha, speeds)
    # for N = 1, 3, 5 there is an optimal amplitude inside the range (up to 1 rad; beyond
    # about 1 rad the heading swings so far that k_x turns erratic in alpha)
    alphas = np.linspace(0.05, 1.0, 96)
    for N in (1, 3, 5):
        k = A.kx_curve(alphas, N)
        i = int(np.argmax(k))
        assert 0 < i < len(alphas) - 1, (N, alphas[i])
        assert k[i] > k[0] and k[i] > k[-1] + 0.1


def test_kx_curve_equals_pointwise_speeds():
    alphas = np.array([0.1, 0.45, 0.8])
    np.testing.assert_array_equal(A.kx_curve(alphas, 3), [A.periodic_speed(a, 3) for a in alphas])


def test_sampled_gait_regime_equals_the_closed_form():
    phi, phid, _ = family(0.7, 2, 1.0)
    t = np.linspace(0, 1, 500, endpoint=False)
    got = A.gait_regime(t, phi(t), phid(t), 1.0)
    assert got["kx"] == pytest.approx(A.periodic_speed(0.7, 2), rel=1e-6)


def test_env_gait_reaches_the_periodic_speed():
    """NSharpGait(0.8, N=2, T=1) through the env's 50 Hz control: within 3% of k_x."""
    s = A.steady_speed(NSharpGait(0.8, 2, 1.0))
    k = A.periodic_speed(0.8, 2, 1.0)
    assert s == pytest.approx(k, rel=0.03)
    # the sinusoid is the family's N = 0
    assert A.steady_speed(SinusoidGait(0.5), seconds=150, tail=50) == pytest.approx(
        A.periodic_speed(0.5, 0), rel=0.03
    )


def test_alpha_max_closed_forms():
    # N = 0, T = 1: rate 2 pi alpha <= 10 and accel (2 pi)^2 alpha <= 120 -> phi_max binds
    assert A.alpha_max(0, 1.0) == (0.8, "phi_max")
    # T = 0.5: accel (4 pi)^2 alpha <= 120 -> alpha <= 0.7599
    a, b = A.alpha_max(0, 0.5)
    assert b == "phidd_max" and a == pytest.approx(120 / (4 * np.pi) ** 2)
    # N = 2, T = 0.6: rate bound alpha C_2 w <= 10 with C_2 = 15/8
    a, b = A.alpha_max(2, 0.6, {"phi_max": 0.8, "phid_max": 10.0, "phidd_max": 1e6})
    assert b == "phid_max" and a == pytest.approx(10 * 0.6 / (2 * np.pi * 15 / 8))


def _grid_best(Ts, N_max, n_alpha):
    best = (-np.inf, None)
    for T in Ts:
        for N in range(N_max + 1):
            amax, _ = A.alpha_max(N, T)
            alphas = np.linspace(amax / n_alpha, amax, n_alpha)
            k = A.kx_curve(alphas, N, T)
            i = int(np.argmax(k))
            if k[i] > best[0]:
                best = (k[i], (N, alphas[i], T))
    return best


def test_optimizer_beats_a_dense_grid_at_fixed_period():
    grid, where = _grid_best([1.0], 8, 400)
    opt = A.optimize_family(T=1.0)
    assert opt["speed"] >= grid * (1 - 1e-9), (opt, grid, where)
    assert opt["T"] == 1.0
    assert opt["speed"] == pytest.approx(A.periodic_speed(opt["alpha"], opt["N"], 1.0), rel=1e-9)


def test_optimizer_beats_a_dense_grid_with_free_period():
    Ts = np.geomspace(0.15, 4.0, 40)
    grid, where = _grid_best(Ts, 4, 60)
    opt = A.optimize_family(N_max=4)
    assert opt["speed"] >= grid * (1 - 1e-9), (opt, grid, where)
    # the optimum respects the limits it reports
    amax, _ = A.alpha_max(opt["N"], opt["T"])
    assert opt["alpha"] <= amax * (1 + 1e-12)
    assert opt["binding"], "a free-period optimum sits on a limit"


def test_bad_analysis_input():
    with pytest.raises(ValueError, match="N"):
        A.periodic_speed(0.5, -1)
    with pytest.raises(ValueError, match="T"):
        A.periodic_speed(0.5, 1, T=0.0)
    with pytest.raises(ValueError, match="alpha"):
        A.periodic_speed(1.9, 1)  # past the S1 singularity at 1.837 rad
    with pytest.raises(ValueError, match="strictly"):
        A.gait_regime([0.0, 0.5, 0.5], [0, 1, 0], [0, 0, 0], 1.0)
    with pytest.raises(ValueError, match="tail"):
        A.steady_speed(NSharpGait(0.5, 1), seconds=10, tail=20)
    with pytest.raises(ValueError, match="acts every"):
        A.steady_speed(NSharpGait(0.5, 1, dt=0.01), seconds=10, tail=5)
