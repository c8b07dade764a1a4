"""The optimal-control bound: the collocation (CasADi), the kernel's closed form, and checks
of both that do not trust the solver (the kernel's monodromy, feasible hand-made gaits)."""

from __future__ import annotations

import numpy as np
import pytest

from roller_racer import RacerParams, analysis, dynamics
from roller_racer.gaits import BangBangFeedback
from roller_racer.optimal import OptimalGait, optimal_gait, reduced_v1_dot


@pytest.fixture(scope="module")
def bound() -> OptimalGait:
    return optimal_gait()


@pytest.mark.parametrize("variant", ["derived", "printed"])
def test_symbolic_reduced_equation_is_the_kernels(variant: str) -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        base = RacerParams().as_dict()
        p = RacerParams(**{k: v * rng.uniform(0.7, 1.3) for k, v in base.items()})
        phi, phid, phidd, v1 = rng.uniform([-1, -10, -120, -3], [1, 10, 120, 3])
        want = dynamics.v1_dot(phi, phid, phidd, v1, p, variant)
        got = reduced_v1_dot(phi, phid, phidd, v1, p, variant)
        assert got == pytest.approx(want, rel=1e-11, abs=1e-11)


def test_solver_objective_is_the_kernels_kx_of_its_gait(bound: OptimalGait) -> None:
    # speed is the kernel's monodromy k_x of the returned samples, objective the solver's
    assert bound.speed == pytest.approx(bound.objective, rel=1e-4)
    assert abs(bound.regime["heading_turn"]) < 1e-6  # the heading returns: no circle


def test_bound_respects_the_limits_and_reports_what_binds(bound: OptimalGait) -> None:
    lim = bound.limits
    assert np.abs(bound.phi).max() <= lim.phi_max * (1 + 1e-9)
    assert np.abs(bound.phid).max() <= lim.phid_max * (1 + 1e-9)
    assert np.abs(bound.phidd).max() <= lim.phidd_max * (1 + 1e-9)
    # phid is the integral of phidd between the nodes
    h = np.diff(bound.t)
    assert np.allclose(np.diff(bound.phid), bound.phidd * h, atol=1e-8)
    assert bound.binding == ("phi_max", "phid_max", "phidd_max")


def test_bound_is_not_below_any_hand_made_gait(bound: OptimalGait) -> None:
    fam = analysis.optimize_family()  # family (5) under the same limits
    assert bound.speed >= fam["speed"]
    # a trapezoid of phid: the stroke at 90% of the rate limit
    t = np.linspace(0, 1, 801)[:-1]
    for amp, rate in [(0.8, 9.0), (0.7, 10.0), (0.5, 6.0)]:
        acc = 120.0
        t_acc = rate / acc
        t_c = (2 * amp - rate * t_acc) / rate
        ts = 2 * t_acc + t_c
        T = 2 * ts
        tt = t * T
        tau = np.mod(tt, ts)
        dist = np.where(
            tau < t_acc,
            0.5 * acc * tau**2,
            np.where(
                tau < t_acc + t_c,
                0.5 * rate * t_acc + rate * (tau - t_acc),
                2 * amp - 0.5 * acc * (ts - tau) ** 2,
            ),
        )
        u = np.where(tau < t_acc, acc * tau, np.where(tau < t_acc + t_c, rate, acc * (ts - tau)))
        fwd = tt < ts
        phi = np.where(fwd, -amp + dist, amp - dist)
        phid = np.where(fwd, u, -u)
        kx = analysis.gait_regime(tt, phi, phid, T)["kx"]
        assert bound.speed >= kx - 1e-6, (amp, rate, kx)
    # the bang-bang feedback gait's periodic regime, measured in the env
    assert bound.speed >= analysis.steady_speed(BangBangFeedback(0.7), 150, 50) * (1 - 5e-4)


def test_collocation_agrees_with_the_closed_form_and_converges_under_refinement(
    bound: OptimalGait,
) -> None:
    closed = analysis.optimal_stroke()
    # the collocation's piecewise-constant phidd is a subset of all controls: from below
    assert bound.speed <= closed["speed"] * (1 + 1e-7)
    assert bound.speed == pytest.approx(closed["speed"], rel=2e-4)
    assert bound.period == pytest.approx(closed["T"], rel=1e-3)
    fine = optimal_gait(mesh=2 * bound.mesh, warm_start=bound)
    assert abs(fine.speed - bound.speed) < 1e-3 * bound.speed
    assert fine.speed >= bound.speed - 1e-7


@pytest.mark.parametrize(
    "limits", [{"phid_max": 6.0}, {"phidd_max": 60.0}, {"phi_max": 0.5, "phid_max": 20.0}]
)
def test_closed_form_against_collocation_at_other_limits(limits: dict[str, float]) -> None:
    g = optimal_gait(limits=limits, mesh=200)
    closed = analysis.optimal_stroke(limits=limits)
    # the closed form is feasible, so the collocation optimum is not below it (to the mesh)
    assert g.speed >= closed["speed"] * (1 - 1e-3)
    assert g.speed == pytest.approx(closed["speed"], rel=1e-3)


def test_control_cost_trades_speed_for_reward() -> None:
    w = 4.0
    g = optimal_gait(ctrl_cost_weight=w, mesh=200)
    closed = analysis.optimal_stroke(ctrl_cost_weight=w)
    assert g.reward_rate == pytest.approx(g.speed - w * g.ctrl_cost)
    assert g.reward_rate >= closed["reward_rate"] * (1 - 1e-3)
    full = analysis.optimal_stroke()  # the full stroke, scored with the same weight
    assert g.reward_rate > full["speed"] - w * full["ctrl_cost"]
    assert "phid_max" not in g.binding  # it no longer pays to run at the rate limit


def test_policy_tracks_the_bound_in_the_env(bound: OptimalGait) -> None:
    # the project's standard measurement: 300 s from rest, speed over the last 100 s (over
    # shorter windows the heading of the tracked 50 Hz gait wanders by a few tenths of a rad)
    speed = analysis.steady_speed(bound.policy())
    assert speed == pytest.approx(bound.speed, rel=2e-3)


def test_bad_arguments_are_refused() -> None:
    for kwargs in (
        {"ctrl_cost_weight": -1.0},
        {"ctrl_cost_weight": float("nan")},
        {"mesh": 3},
        {"mesh": 10.5},
        {"period_range": (1.0, 0.5)},
        {"dynamics": "other"},
        {"limits": {"phi_max": -1.0}},
    ):
        with pytest.raises(ValueError):
            optimal_gait(**kwargs)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="ctrl_cost_weight"):
        analysis.optimal_stroke(ctrl_cost_weight=-1.0)


def test_compares_bound_is_the_kernels_and_its_gait_reaches_it() -> None:
    """compare's optimal-control bound is the kernel's ``info["bound"]``: the closed form of
    the best stroke (for the nominal vehicle and for narrower limits), which the collocation
    over every gait confirms (``test_collocation_agrees_with_the_closed_form...``), and the
    stroke it tracks reaches it in the env."""
    from roller_racer.lab import compare

    for kw, limits in (({}, None), ({"limits": {"phid_max": 5.0}}, {"phid_max": 5.0})):
        b = compare.optimal_bound(kw)
        assert b["method"] == "the kernel's bound (best stroke gait)"
        assert b["kx_analytic"] == analysis.optimal_stroke(None, limits)["speed"]
        speed = analysis.steady_speed(b["policy"](0.02, "velocity"), env_kwargs=kw)
        assert speed == pytest.approx(b["kx_analytic"], rel=2e-3)
