"""Robustness: the stroke gait as a policy, the vehicles drawn, the forward-progress measure
against the kernel's periodic regime, the score statistics, and the command."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from roller_racer import RollerRacerVectorEnv, StrokeGait, WaistedStrokeGait, _core, analysis
from roller_racer.lab import robustness as rb
from roller_racer.params import RacerParams

from extras import need

ROOT = Path(__file__).resolve().parents[1]
AGENT = ROOT / "training" / "agents" / "ppo" / "RollerRacer-v0_1"


@pytest.mark.parametrize(
    "A, rate, accel",
    [(0.8, 10.0, 120.0), (0.3, 10.0, 120.0), (0.5, 3.0, 50.0), (0.05, 10.0, 120.0)],
)
def test_stroke_gait_is_the_kernels_stroke(A, rate, accel):
    # the kernel's StrokeGait (Rust) starts at phi = -A; ours half a stroke later, at phi = 0
    t, phi, phid, _ = (np.array(v) for v in _core.stroke_gait(A, rate, accel, 997))
    g = StrokeGait(A, rate, accel)
    assert g.T == pytest.approx(t[-1], rel=1e-12)
    shift = 0.5 * g.t_stroke
    np.testing.assert_allclose(g.phi(t - shift), phi, atol=1e-12)
    np.testing.assert_allclose(g.phid(t - shift), phid, atol=1e-9)
    assert g.phi(0.0) == pytest.approx(0.0, abs=1e-15)


def test_stroke_gait_batches_its_parameters():
    A, rate = np.array([0.8, 0.4, 0.6]), np.array([10.0, 10.0, 4.0])
    batched = StrokeGait(A, rate, 120.0)
    t = np.array([0.13, 0.29, 1.7])
    for i in range(3):
        single = StrokeGait(A[i], rate[i], 120.0)
        assert batched.phi(t)[i] == pytest.approx(float(single.phi(t[i])), abs=1e-15)
    obs = np.zeros((3, 6), dtype=np.float32)
    action, clock = batched.predict(obs)
    assert action.shape == (3, 1) and action.dtype == np.float32
    np.testing.assert_allclose(clock, 0.02)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(amplitude=-0.1, rate=10.0, accel=120.0), "amplitude"),
        (dict(amplitude=0.5, rate=np.array([10.0, np.nan]), accel=120.0), "rate"),
        (dict(amplitude=0.5, rate=10.0, accel=0.0), "accel"),
        (dict(amplitude=0.5, rate=10.0, accel=120.0, gain=2.0), "gain"),
        (dict(amplitude=0.5, rate=10.0, accel=120.0, action_mode="torque"), "action_mode"),
    ],
)
def test_stroke_gait_refuses_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        StrokeGait(**kwargs)


def waisted_oracle(A: float, rate: float, waist: float, accel: float, top: float, t):
    """An independent waisted stroke, from its rule alone: the upward stroke from rest at
    phi = -A as segments of constant acceleration (speed up at ``accel`` until the
    distance left to -``waist`` is what braking to ``rate`` takes, holding ``top`` if it is
    reached; ``rate`` across the waist; the same backwards to rest at +A), each integrated
    exactly in turn; (phi, phid) at times ``t`` (0 <= t <= the stroke's duration) and the
    duration."""
    outer = A - waist
    # the peak p: p^2 / (2 accel) up and (p^2 - rate^2) / (2 accel) down cover the outer part
    p = min(np.sqrt(accel * outer + rate**2 / 2), top)
    hold = (outer - p**2 / (2 * accel) - (p**2 - rate**2) / (2 * accel)) / p
    segs = [(p / accel, accel), (hold, 0.0), ((p - rate) / accel, -accel), (2 * waist / rate, 0.0)]
    segs += [((p - rate) / accel, accel), (hold, 0.0), (p / accel, -accel)]
    phi, phid = np.empty_like(t), np.empty_like(t)
    x, v, t0 = -A, 0.0, 0.0
    for k, (dur, acc) in enumerate(segs):
        m = (t >= t0) & ((t <= t0 + dur) | (k == len(segs) - 1))
        s = t[m] - t0
        phi[m], phid[m] = x + v * s + 0.5 * acc * s**2, v + acc * s
        x, v, t0 = x + v * dur + 0.5 * acc * dur**2, v + acc * dur, t0 + dur
    return phi, phid, t0


@pytest.mark.parametrize(
    "A, rate, waist",
    [(0.8, 2.813, 0.214), (0.8, 4.335, 0.105), (0.6, 5.0, 0.0), (0.8, 7.0, 0.3)],
)
def test_a_waisted_stroke_follows_its_rule_against_a_segment_oracle(A, rate, waist):
    """The gait's phi and phid over its upward stroke against the rule integrated segment
    by segment from -A (the gait evaluates each instant from the nearer end), and what the
    shape must satisfy: phi within [-A, A] and reaching both ends, phid = rate across the
    waist, the acceleration and rate limits, phid the derivative of phi, and a period of two
    strokes."""
    accel, top = 120.0, 10.0
    g = WaistedStrokeGait(A, rate, waist, accel)
    t = np.linspace(0.0, float(g.t_stroke), 1001)
    phi, phid, duration = waisted_oracle(A, rate, waist, accel, top, t)
    assert float(g.t_stroke) == pytest.approx(duration, rel=1e-12)
    # the oracle's clock starts at -A; the gait's a quarter period later, at phi = 0
    shift = 0.25 * float(g.T)
    np.testing.assert_allclose(g.phi(t - shift), phi, atol=1e-12)
    np.testing.assert_allclose(g.phid(t - shift), phid, atol=1e-9)
    tt = np.linspace(0.0, 2 * float(g.T), 40001)
    phi, phid = g.phi(tt), g.phid(tt)
    assert phi.max() == pytest.approx(A, abs=1e-12) and phi.min() == pytest.approx(-A, abs=1e-12)
    inside = np.abs(phi) < waist - 1e-6
    np.testing.assert_allclose(np.abs(phid[inside]), rate, rtol=1e-12)
    assert np.abs(phid).max() <= top + 1e-12
    h = tt[1] - tt[0]
    assert np.abs(np.diff(phid)).max() <= accel * h * (1 + 1e-9)
    np.testing.assert_allclose(np.gradient(phi, tt)[1:-1], phid[1:-1], atol=accel * h)
    np.testing.assert_allclose(g.phi(tt + float(g.T)), phi, atol=1e-12)


def test_the_widest_waist_is_the_stroke_to_the_bit_and_a_narrower_one_is_faster_where_slow():
    """At its widest waist the gait is StrokeGait's, bit for bit (the probe of the students
    that drive it); on vehicle 6 at +-10%, whose best stroke is at the joint limit, the
    waisted gait of collocation's shape is faster than the best stroke (both by the kernel's
    periodic regime of the gait's samples; the best stroke by its closed form)."""
    t = np.linspace(-1.0, 4.0, 2501)
    for A, rate in ((0.8, 10.0), (0.8, 6.0), (0.5, 4.0)):
        widest = float(WaistedStrokeGait.widest(np.array(A), np.array(rate), 120.0))
        g, s = WaistedStrokeGait(A, rate, widest, 120.0), StrokeGait(A, rate, 120.0)
        assert np.array_equal(g.phi(t), s.phi(t)) and np.array_equal(g.phid(t), s.phid(t))
        assert g.T == s.T
    p = rb.draw(0.1, 1, seed=6)[0]
    best = analysis.optimal_stroke(p)
    g = WaistedStrokeGait(0.8, 4.335, 0.105, 120.0)
    ts = np.linspace(0.0, float(g.T), 4000, endpoint=False)
    kx = analysis.gait_regime(ts, g.phi(ts), g.phid(ts), float(g.T), p)["kx"]
    assert best["amplitude"] == 0.8 and kx > 1.15 * best["speed"]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(amplitude=0.8, rate=6.0, waist=0.7), "waist"),
        (dict(amplitude=0.8, rate=6.0, waist=-0.1), "waist"),
        (dict(amplitude=0.1, rate=9.0, waist=0.0), "out of reach"),
        (dict(amplitude=0.8, rate=np.array([6.0, 5.0]), waist=np.zeros(3)), "one shape"),
    ],
)
def test_a_waisted_stroke_refuses_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        WaistedStrokeGait(accel=120.0, **kwargs)


def test_vehicle_i_is_the_one_the_reset_with_seed_plus_i_draws():
    params = rb.draw(0.1, 5, seed=7)
    table2 = RacerParams().as_dict()
    for i, p in enumerate(params):
        one = RollerRacerVectorEnv(1, domain_randomization=0.1, max_episode_steps=None)
        one.reset(seed=7 + i)
        assert one.env_params(0) == p
        for k, v in p.items():
            assert abs(v / table2[k] - 1) <= 0.1 + 1e-12, k
    assert len({p["I1"] for p in params}) == 5
    assert all(p == table2 for p in rb.draw(0.0, 3))


def test_summary_against_a_hand_computation():
    s = rb.summary(np.arange(20, 0, -1) / 20)  # 0.05, 0.10, ..., 1.00, shuffled order
    assert s["worst"] == pytest.approx(0.05)
    assert s["cvar10"] == pytest.approx((0.05 + 0.10) / 2)  # the worst ceil(20 / 10) = 2
    assert s["median"] == pytest.approx((0.50 + 0.55) / 2)
    # the 10th percentile, interpolated between order statistics 1.9 of 0..19
    assert s["p10"] == pytest.approx(0.10 + 0.9 * 0.05)
    assert s["mean"] == pytest.approx(0.525) and s["n"] == 20
    one = rb.summary(np.array([0.3]))
    assert one["worst"] == one["cvar10"] == one["median"] == 0.3
    assert math.isnan(rb.summary(np.array([]))["median"])


def _stroke_kx(A: float, rate: float, accel: float, params: dict[str, float]) -> float:
    t, phi, phid, _ = (np.array(v) for v in _core.stroke_gait(A, rate, accel, 4000))
    return analysis.gait_regime(t[:-1], phi[:-1], phid[:-1], t[-1], params)["kx"]


def test_forward_speed_is_the_kernels_k_x_with_its_sign():
    """The env-driven, tracked full stroke against the kernel's periodic regime of the exact
    stroke (monodromy, no time stepping), vehicle by vehicle: forwards and backwards, and on
    vehicles whose heading swings by more than half a turn."""
    n = 24
    params = rb.draw(0.1, n, seed=0)
    kx = np.array([_stroke_kx(0.8, 10.0, 120.0, p) for p in params])
    assert (kx < -0.5).any() and (kx > 0.5).any(), "the draw should hold both directions"
    run = rb.drive(StrokeGait(0.8, 10.0, 120.0), 0.1, n, seed=0)
    assert run["speed"].shape == (n,)
    # at the full stroke the joint limit does the braking, so the tracking is exact to the
    # drive's substeps: within 1% of k_x on every vehicle that moves
    moving = np.abs(kx) > 0.5
    np.testing.assert_allclose(run["speed"][moving], kx[moving], rtol=0.01)
    # the displacement is a chord at least as long as its projection
    assert np.all(run["chord"] >= np.abs(run["speed"]) - 1e-12)


def test_drive_measures_what_a_single_env_rollout_measures():
    # vehicle 3 of the batch = a single env reset with seed 3 (same draw, same reset noise)
    policy = StrokeGait(0.8, 10.0, 120.0)
    batch = rb.drive(policy, 0.1, 4, seed=0, seconds=60.0, tail=20.0)
    run = analysis.rollout(policy, 60.0, {"domain_randomization": 0.1}, seed=3)
    assert batch["chord"][3] == pytest.approx(analysis.tail_speed(run, 20.0), rel=1e-9)
    k = int(round(20.0 / 0.02))
    psi = run["psi"][-k:].mean()
    dx, dy = run["x"][-1] - run["x"][-1 - k], run["y"][-1] - run["y"][-1 - k]
    forward = (dx * np.cos(psi) + dy * np.sin(psi)) / 20.0
    assert batch["speed"][3] == pytest.approx(forward, rel=1e-6)
    assert batch["heading_drift"][3] == pytest.approx(run["psi"][-1] - run["psi"][-1 - k])


def test_drive_measures_the_kernels_score_and_the_kernels_bound_is_the_closed_forms():
    """``drive``'s speed is the kernel's score over the tail times the bound it divides by
    (``score_bound="nominal"``, so that it is defined on every vehicle), and the forward
    progress of the positions as the oracle computes it from a single env's rollout: with
    the tail the whole run, and on a vehicle whose every stroke goes backwards (its bound is
    negative). The bound the kernel reports of each drawn vehicle (``info["bound"]``) is the
    best stroke's closed form that ``robustness.bounds`` divides by."""
    from roller_racer import RollerRacerVectorEnv

    policy = StrokeGait(0.8, 10.0, 120.0)
    kw = dict(max_episode_steps=None, score_from=0.0, score_bound="nominal")
    kernel = RollerRacerVectorEnv(3, domain_randomization=0.1, **kw)
    obs, info = kernel.reset(seed=0)
    want = [b["speed"] for b in rb.bounds(rb.draw(0.1, 3, seed=0))]
    np.testing.assert_allclose(info["bound"], want, rtol=1e-12)
    assert info["bound"][2] < 0  # reset seed 2 draws a vehicle with no forward stroke
    nominal = RollerRacerVectorEnv(1, **kw).reset()[1]["bound"][0]
    assert nominal == pytest.approx(analysis.optimal_stroke(None)["speed"], rel=1e-12)
    state = None
    for _ in range(200):
        action, state = policy.predict(obs, state=state)
        obs, _, _, _, info = kernel.step(action)
    batch = rb.drive(policy, 0.1, 3, seed=0, seconds=4.0, tail=4.0)
    np.testing.assert_allclose(batch["speed"], info["score"] * nominal, rtol=1e-9)
    for i in range(3):
        run = analysis.rollout(policy, 4.0, {"domain_randomization": 0.1}, seed=i)
        psi = run["psi"][1:].mean()
        dx, dy = run["x"][-1] - run["x"][0], run["y"][-1] - run["y"][0]
        assert batch["speed"][i] == pytest.approx((dx * np.cos(psi) + dy * np.sin(psi)) / 4.0)


def test_each_vehicles_own_stroke_reaches_its_bound():
    """Each vehicle's best stroke, driven by StrokeGait's tracking in the env, against the
    closed-form bound of the exact stroke. Nothing here is learned: the scores are the
    kernel's and the gait's, the same on every CPU to rounding. Measured on these 8 vehicles
    (7 with a forward stroke): median 0.9922, worst 0.9611 (vehicle 6, the slowest, 0.38
    m/s, the only one whose best stroke cruises below the drive's rate limit, at 8.1 rad/s:
    there the gait's tracking at 50 Hz, not the limit, holds the rate). The thresholds sit
    0.002 below those figures: a change to the tracking or the bound that costs more than
    that fails here."""
    res = rb.evaluate({}, spread=0.1, vehicles=8, seed=0)
    assert res["policies"] == list(rb.GAITS)
    s = res["summary"]["own_stroke"]
    assert s["n"] == 7 and s["median"] >= 0.990 and s["worst"] >= 0.959, s
    for row in res["table"]:
        assert row["forward"] == (row["bound"] >= res["min_bound"])
        assert (row["own_stroke"]["score"] is None) == (not row["forward"])
        # the bound is the best stroke: no amplitude of the scan beats it
        if row["forward"]:
            best = max(_stroke_kx(a, 10.0, 120.0, row["params"]) for a in (0.5, 0.6, 0.7, 0.8))
            assert row["bound"] >= best - 1e-6
    assert res["no_forward"] == [r["vehicle"] for r in res["table"] if not r["forward"]]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(spread=1.5), "spread"),
        (dict(spread=float("nan")), "spread"),
        (dict(vehicles=0), "vehicles"),
        (dict(replicas=-1), "replicas"),
        (dict(replicas=1.5), "replicas"),
        (dict(noise=float("nan")), "noise"),
        (dict(noise=-1e-6), "noise"),
    ],
)
def test_evaluate_refuses_bad_arguments(kwargs, match):
    args = dict(spread=0.1, vehicles=2) | kwargs
    with pytest.raises(ValueError, match=match):
        rb.evaluate({}, **args)


def test_the_command_on_the_committed_agent(tmp_path):
    need("stable_baselines3")
    argv = [
        str(AGENT),
        "--vehicles",
        "4",
        "--seconds",
        "40",
        "--tail",
        "10",
        "--out",
        str(tmp_path),
    ]
    res = rb.main(argv)
    saved = json.loads((tmp_path / "robustness.json").read_text())
    assert (tmp_path / "robustness.png").stat().st_size > 0
    assert saved["policies"] == ["agent", *rb.GAITS] and len(saved["table"]) == 4
    for name in saved["policies"]:
        scores = [r[name]["score"] for r in saved["table"] if r["forward"]]
        assert saved["summary"][name]["worst"] == pytest.approx(min(scores))
    assert res["summary"]["agent"]["n"] == sum(r["forward"] for r in saved["table"])


ROBUST = ROOT / "training/agents/robust10_bound/ppo/RollerRacerRandomSteadyAxis-v0_1"


def test_replicas_repeat_the_run_without_noise_and_range_its_statistics_with_it():
    """Replicas without noise are the unperturbed run, bit for bit; with noise they move
    (the robust agent's strokes do not saturate, so its observations reach its actions), and
    each statistic's range is the one the test computes from the per-vehicle scores."""
    need("stable_baselines3")
    from roller_racer.lab import agents

    policy, env_kwargs = agents.load(ROBUST)[:2]
    kw = dict(spread=0.1, vehicles=6, env_kwargs=env_kwargs, seconds=40, tail=10, gaits=False)
    quiet = rb.evaluate({"agent": policy}, replicas=2, noise=0.0, **kw)
    rows = [r["agent"] for r in quiet["table"] if r["forward"]]
    assert rows and all(r["replica_scores"] == [r["score"]] * 2 for r in rows)
    res = rb.evaluate({"agent": policy}, replicas=3, **kw)
    assert res["replicas"] == 3 and res["noise"] == 1e-6
    rows = [r["agent"] for r in res["table"] if r["forward"]]
    runs = np.array([[r["score"], *r["replica_scores"]] for r in rows]).T  # (4 runs, vehicles)
    assert not np.array_equal(runs[0], runs[1])
    stats = {
        "median": np.median(runs, axis=1),
        "p10": np.quantile(runs, 0.1, axis=1),
        "worst": runs.min(axis=1),
        "mean": runs.mean(axis=1),
    }
    for k, v in stats.items():
        r = res["summary"]["agent"]["replicas"][k]
        assert (r["min"], r["median"], r["max"]) == pytest.approx(
            (v.min(), np.median(v), v.max()), rel=1e-12
        ), k
    assert "replicas" not in rb.evaluate({"agent": policy}, **kw)["summary"]["agent"]
    assert "3 replicas with relative observation noise 1e-06" in rb.format_summary(res)


def test_the_command_refuses_a_bad_spread(capsys):
    from roller_racer.lab.cli import main

    assert main(["robustness", str(AGENT), "--spread", "1.5"]) == 2
    assert "spread" in capsys.readouterr().err


def test_collocation_refines_the_bound_where_it_finds_a_faster_gait():
    need("casadi")
    # the vehicle of reset seed 6 at +-10%: a slow one, its best stroke at the joint limit
    res = rb.evaluate({}, spread=0.1, vehicles=1, seed=6, gaits=False, collocation=True)
    assert res["bound_method"] == "best stroke and collocation"
    for row in res["table"]:
        if not row["forward"]:
            assert row["bound_collocation"] is None
            continue
        # the stroke is one of the gaits collocation searches: never better than it
        assert row["bound_collocation"] >= row["bound_stroke"] * (1 - 1e-4)
        assert row["bound"] == max(row["bound_stroke"], row["bound_collocation"])
    (six,) = res["table"]
    assert six["reset_seed"] == 6 and six["forward"]
    assert six["bound_collocation"] > 1.1 * six["bound_stroke"]


def test_the_command_measures_on_a_task_and_refuses_an_agent_of_another(tmp_path, capsys):
    """``--task``: the task's vehicles (its spread and floor); an agent trained on another
    task is a one-line error naming both, unless ``--any-task``."""
    need("stable_baselines3")
    from roller_racer.lab import cli

    random_agent = ROOT / "training" / "agents" / "ppo" / "RollerRacerRandomSteadyAxis-v0_1"
    short = ["--vehicles", "2", "--seconds", "20", "--tail", "10"]
    res = rb.main(
        [
            str(random_agent),
            "--task",
            "RollerRacerRandomSteadyAxis-v0",
            *short,
            "--spread",
            "0.3",
            "--out",
            str(tmp_path / "a"),
        ]
    )
    assert (res["spread"], res["min_bound"]) == (0.1, 0.1)  # the task's, not --spread's
    argv = ["robustness", str(AGENT), "--task", "RollerRacerRandom-v0", *short]
    assert cli.main([*argv, "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert "trained on RollerRacer-v0, not RollerRacerRandom-v0" in err and "\n" not in err
    assert cli.main([*argv, "--any-task", "--out", str(tmp_path / "c")]) == 0
    assert json.loads((tmp_path / "c" / "robustness.json").read_text())["spread"] == 0.1
    capsys.readouterr()
    nominal = ["robustness", str(random_agent), "--task", "RollerRacer-v1", *short]
    assert cli.main(nominal) == 2
    err = capsys.readouterr().err
    assert "trained on RollerRacerRandomSteadyAxis-v0, not RollerRacer-v1" in err
    assert cli.main(["robustness", str(AGENT), "--any-task"]) == 2
    assert "--any-task goes with --task" in capsys.readouterr().err
    assert cli.main(["robustness", str(AGENT), "--task", "RollerRacer-v9"]) == 2
    assert "--task must be one of" in capsys.readouterr().err
