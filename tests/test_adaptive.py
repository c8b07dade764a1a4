"""The adaptive stroke (``roller_racer.lab.adaptive``): its probe is the full stroke, its windows
are the last observations, its switch is to the stroke it estimated, at a period boundary;
the identifier learns the best stroke (the kernel's closed form is the oracle); and the
committed agent meets issue #17's targets on vehicles it was not trained on."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from roller_racer import RollerRacerVectorEnv, analysis
from roller_racer.gaits import StrokeGait
from roller_racer.lab import agents, robustness
from roller_racer.lab.adaptive import (
    EVERY,
    FIRST_ESTIMATE,
    PROBE_STEPS,
    WINDOW,
    AdaptiveStroke,
    Identifier,
    fit,
    probe,
    probe_windows,
    targets,
)

ROOT = Path(__file__).resolve().parents[1]
AGENT = ROOT / "training" / "agents" / "robust10_adaptive"


def constant(amplitude: float, rate: float, n_obs: int = 6) -> Identifier:
    """An identifier that always answers (amplitude, rate): zero weights, that mean."""
    m = WINDOW * n_obs
    w = [(np.zeros((m, 4), np.float32), np.zeros(4, np.float32))]
    w.append((np.zeros((4, 2), np.float32), np.zeros(2, np.float32)))
    return Identifier(w, np.zeros(m), np.ones(m), np.array([amplitude, rate]), np.ones(2))


def envs(n: int = 4) -> RollerRacerVectorEnv:
    return RollerRacerVectorEnv(n, domain_randomization=0.1, max_episode_steps=None)


def drive(policy, steps: int, n: int = 4, seed: int = 7, log: dict | None = None):
    """Drives ``policy`` from rest; returns the observations it saw, its actions and its
    final state (``log`` gets each step's clock and switch flags)."""
    env = envs(n)
    obs, _ = env.reset(seed=seed)
    seen, actions, state = [], [], None
    start = np.ones(n, bool)
    for _ in range(steps):
        seen.append(obs.copy())
        a, state = policy.predict(obs, state, start)
        start[:] = False
        actions.append(np.array(a))
        if log is not None:
            log.setdefault("t", []).append(state.t.copy())
            log.setdefault("switched", []).append(state.switched.copy())
        obs, *_ = env.step(np.asarray(a, np.float32))
    return np.array(seen), np.array(actions), state


def test_the_probe_is_the_full_stroke_and_the_switch_is_to_the_estimate():
    env = envs(1)
    limits, dt = env.limits, env.dt
    ident = constant(0.6, 8.0)
    policy = AdaptiveStroke(ident, dt, limits)
    log: dict = {}
    seen, actions, state = drive(policy, PROBE_STEPS + 200, log=log)
    # the probe: exactly StrokeGait's full stroke at the rate limit on the same observations
    full = StrokeGait(limits.phi_max, limits.phid_max, limits.phidd_max, dt, limits)
    t, probe = None, []
    for k in range(PROBE_STEPS):
        a, t = full.predict(seen[k], t, np.full(4, k == 0))
        probe.append(a)
    np.testing.assert_array_equal(actions[:PROBE_STEPS], np.array(probe))
    # then the estimated stroke (the mean of 41 equal estimates: to rounding), StrokeGait's own,
    # from the first period boundary after the probe
    assert state.switched.all()
    own = StrokeGait(np.full(4, 0.6), np.full(4, 8.0), limits.phidd_max, dt, limits)
    for name in ("amplitude", "peak", "t_acc", "t_cruise", "t_stroke", "T", "gain"):
        np.testing.assert_allclose(getattr(state.gait, name), getattr(own, name), rtol=1e-12)
    switched = np.array(log["switched"])
    first = np.argmax(switched, axis=0)  # the step of each env's switch
    assert np.all((first >= PROBE_STEPS) & (first <= PROBE_STEPS + full.T / dt + 1)), first
    # the probe's clock crossed a period boundary there (phi = 0, rising), and the new
    # stroke's clock starts at that point: its phase is within one step past 0
    t = np.array(log["t"])
    before = t[first - 1, np.arange(4)]
    assert np.all(np.floor((before + dt) / full.T) > np.floor(before / full.T)), before
    phase = t[first, np.arange(4)]
    assert np.all((phase >= 0) & (phase < dt)), phase
    tail = seen[-100:, :, 0]
    assert np.all(np.abs(tail.max(axis=0) - 0.6) < 0.05), tail.max(axis=0)


def test_the_windows_are_the_last_observations_and_the_estimate_their_mean():
    env = envs(1)
    g = np.random.default_rng(0)
    m = WINDOW * 6
    w = [(g.normal(0, 0.05, (m, 8)).astype(np.float32), np.zeros(8, np.float32))]
    w.append((g.normal(0, 0.5, (8, 2)).astype(np.float32), np.zeros(2, np.float32)))
    ident = Identifier(w, np.zeros(m), np.ones(m), np.array([0.6, 7.0]), np.array([0.05, 0.5]))
    record: list = []
    policy = AdaptiveStroke(ident, env.dt, env.limits, record=record)
    seen, _, state = drive(policy, PROBE_STEPS + 120)
    ks = list(range(FIRST_ESTIMATE, PROBE_STEPS + 1, EVERY))
    assert len(record) == len(ks)
    for (rows, x), k in zip(record, ks, strict=True):
        np.testing.assert_array_equal(rows, np.arange(4))
        # step k (counted from 1) saw observation k - 1: the window is the WINDOW up to it
        expected = seen[k - WINDOW : k].transpose(1, 0, 2).reshape(4, -1)
        np.testing.assert_array_equal(x, expected.astype(np.float32))
    est = np.mean([ident(x) for _, x in record], axis=0)
    np.testing.assert_allclose(state.gait.amplitude, np.clip(est[:, 0], 0.1, 0.8), rtol=1e-12)
    np.testing.assert_allclose(state.gait.peak, np.clip(est[:, 1], 1.0, 10.0), rtol=1e-12)


def test_an_episode_start_restarts_that_envs_probe_only():
    env = envs(1)
    policy = AdaptiveStroke(constant(0.5, 6.0), env.dt, env.limits)
    seen, _, state = drive(policy, PROBE_STEPS + 100)
    before = state.gait.amplitude.copy()
    obs = seen[-1]
    _, state = policy.predict(obs, state, np.array([False, True, False, False]))
    assert state.k.tolist() == [PROBE_STEPS + 101, 1, PROBE_STEPS + 101, PROBE_STEPS + 101]
    assert state.gait.amplitude[1] == env.limits.phi_max and not state.switched[1]
    np.testing.assert_array_equal(state.gait.amplitude[[0, 2, 3]], before[[0, 2, 3]])


def test_the_identifier_learns_each_vehicles_best_stroke():
    """On held-out vehicles its amplitude error is well below a constant guess's (the
    training vehicles' mean), the best strokes being the kernel's closed form."""
    windows, _, best = probe_windows(0.1, 150, 5000)
    y, forward = targets(best)
    train, test = np.flatnonzero(forward[30:]) + 30, np.flatnonzero(forward[:30])
    e, _, m = windows.shape
    ident = fit(windows[:, train].reshape(-1, m), np.tile(y[train], (e, 1)), epochs=15)
    est = np.mean([ident(windows[j, test]) for j in range(e)], axis=0)
    err = np.median(np.abs(est[:, 0] - y[test, 0]))
    guess = np.median(np.abs(y[train, 0].mean() - y[test, 0]))
    assert err < 0.5 * guess, (err, guess)
    # the targets are the closed form's strokes
    s = analysis.optimal_stroke(robustness.draw(0.1, 1, 5000)[0])
    assert (s["amplitude"], s["rate"]) == tuple(y[0])


def test_an_identifier_survives_its_file_and_a_wrong_one_is_refused(tmp_path):
    g = np.random.default_rng(1)
    ident = constant(0.7, 9.0)
    ident.weights[0] = (g.normal(size=(300, 4)).astype(np.float32), np.ones(4, np.float32))
    ident.save(tmp_path / "i.npz")
    back = Identifier.load(tmp_path / "i.npz")
    x = g.normal(size=(5, 300))
    np.testing.assert_array_equal(back(x), ident(x))
    np.savez(tmp_path / "bad.npz", x_mean=np.zeros(3), x_std=np.ones(3), y_mean=np.zeros(2),
             y_std=np.ones(2), w0=np.zeros((4, 2)), b0=np.zeros(2))  # fmt: skip
    with pytest.raises(ValueError, match="not an identifier"):
        Identifier.load(tmp_path / "bad.npz")
    with pytest.raises(ValueError, match=r"shape \(n, 300\)"):
        ident(np.zeros((2, 299)))
    # a waisted stroke's identifier (three outputs) too; four are no stroke
    for k, ok in ((3, True), (4, False)):
        w = [(g.normal(size=(300, k)).astype(np.float32), np.zeros(k, np.float32))]
        wide = Identifier(w, np.zeros(300), np.ones(300), np.arange(k) + 1.0, np.ones(k))
        wide.save(tmp_path / f"k{k}.npz")
        if ok:
            back = Identifier.load(tmp_path / f"k{k}.npz")
            assert back.n_outputs == 3 and back.snap.shape == (3,)
            np.testing.assert_array_equal(back(x), wide(x))
        else:
            with pytest.raises(ValueError, match="not an identifier"):
                Identifier.load(tmp_path / f"k{k}.npz")


@pytest.mark.parametrize(
    "obs, match",
    [(np.zeros((2, 5)), "observations of 5 values"), (np.full((2, 6), np.nan), "finite")],
)
def test_bad_observations_are_value_errors(obs, match):
    policy = AdaptiveStroke(constant(0.6, 8.0))
    with pytest.raises(ValueError, match=match):
        policy.predict(obs)


def test_the_committed_adaptive_agent_meets_the_targets_on_vehicles_it_never_saw():
    """Issue #17's targets at +-10% (median >= 0.98, 10th percentile >= 0.95 of each
    vehicle's own bound) on 24 of the reported vehicles (reset seeds 0.., apart from its
    training vehicles 1000..), and >= 0.99 of the bound on Table II."""
    policy, env_kwargs, cfg = agents.load(AGENT)[:3]
    assert cfg["identifier"]["seed"] >= 64  # the reported vehicles are not training ones
    res = robustness.evaluate({"agent": policy}, 0.1, 24, env_kwargs=env_kwargs, gaits=False)
    s = res["summary"]["agent"]
    assert s["median"] >= 0.98 and s["p10"] >= 0.95, s
    nominal = robustness.evaluate({"agent": policy}, 0.0, 1, env_kwargs=env_kwargs, gaits=False)
    assert nominal["summary"]["agent"]["median"] >= 0.99, nominal["summary"]


def test_an_adaptive_agent_without_its_identifier_is_a_user_error(tmp_path):
    from roller_racer.lab.cli import UserError

    (tmp_path / "config.yaml").write_text((AGENT / "config.yaml").read_text())
    with pytest.raises(UserError, match="identifier.npz"):
        robustness.main([str(tmp_path), "--vehicles", "2"])


def test_the_stroke_speed_is_the_closed_forms_at_the_best_stroke():
    """``analysis.stroke_speed`` (the periodic regime of the tabulated stroke, with which
    the snap is chosen) against the kernel's closed form at each vehicle's best stroke."""
    limits = RollerRacerVectorEnv(1).limits
    for p in robustness.draw(0.1, 4, 11):
        s = analysis.optimal_stroke(p)
        speed = analysis.stroke_speed(s["amplitude"], s["rate"], p, limits)
        assert abs(speed - s["speed"]) <= 1e-3 * max(1.0, abs(s["speed"])), (speed, s)


def test_the_probes_windows_are_the_same_in_any_batch_and_the_vehicles_robustness_draws():
    """``probe`` in batches of 3 against one batch of 7: the same bits (each env's stream is
    its own), and the vehicles are the ones ``robustness.draw`` draws for those seeds."""
    whole, params = probe(0.1, 7, 40, {"action_mode": "velocity"})
    parts, params3 = probe(0.1, 7, 40, {"action_mode": "velocity"}, batch=3)
    assert np.array_equal(whole, parts) and params == params3
    assert whole.shape == ((PROBE_STEPS - FIRST_ESTIMATE) // EVERY + 1, 7, WINDOW * 6)
    assert params == robustness.draw(0.1, 7, 40)
