"""The teacher and its student (``roller_racer.lab.teacher``): the action's strokes, the
teacher's observation, its env (one episode of the task per step, paid the env's reward),
the student's policy and its loading, and the committed agents against issue #27's targets
on vehicles none of them was trained or selected on."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from roller_racer import RollerRacerVectorEnv, WaistedStrokeGait, analysis
from roller_racer.lab import adaptive, agents, robustness, teacher
from roller_racer.params import RacerParams

ROOT = Path(__file__).resolve().parents[1]
AGENTS = sorted(
    (ROOT / "training" / "agents" / "ppo_teacher_student").glob("RollerRacerRandom-v0_*")
)
WAIST_AGENTS = sorted(
    (ROOT / "training" / "agents" / "ppo_teacher_waist").glob("RollerRacerRandom-v0_*")
)
#: each reported vehicle's collocation optimum (CasADi and IPOPT, training/experiments/
#: collocation.py): an oracle apart from the kernel's stroke and the env
COLLOCATION = ROOT / "training" / "experiments" / "RollerRacerRandom-v0" / "collocation_bounds.json"
LIMITS = RollerRacerVectorEnv(1).limits


def test_an_action_names_a_stroke_within_the_drives_limits():
    amp, rate = teacher.strokes(
        np.array([[0.0, 0.0], [1.0, 1.0], [-1.0, -1.0], [9.0, -9.0]]), LIMITS
    )
    # the centres, the ends of the ranges, and beyond them the limits and the floors
    assert amp[0] == pytest.approx(teacher.AMP_CENTRE) and rate[0] == pytest.approx(
        teacher.RATE_CENTRE
    )
    assert amp[1] == pytest.approx(min(teacher.AMP_CENTRE + teacher.AMP_HALF, LIMITS.phi_max))
    assert rate[1] == pytest.approx(min(teacher.RATE_CENTRE + teacher.RATE_HALF, LIMITS.phid_max))
    assert amp[2] == pytest.approx(teacher.AMP_CENTRE - teacher.AMP_HALF)
    assert rate[2] == pytest.approx(teacher.RATE_CENTRE - teacher.RATE_HALF)
    assert amp[3] == LIMITS.phi_max and rate[3] == teacher.RATE_MIN
    # Table II's best stroke (the full stroke at the rate limit) is within reach
    assert teacher.AMP_CENTRE + teacher.AMP_HALF >= LIMITS.phi_max
    assert teacher.RATE_CENTRE + teacher.RATE_HALF >= LIMITS.phid_max


def test_a_three_number_action_names_a_waisted_stroke_within_its_limits():
    """``--waist``: the amplitude as before, the waist's rate over its own range (down to
    the floor beyond it, and within reach of the amplitude), the waist's share of the
    widest waist (-1: none; 1: the widest, the stroke)."""
    act = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [-1.0, -1.0, -1.0], [9.0, -9.0, 9.0]])
    amp, rate, waist = teacher.strokes(act, LIMITS)
    a = LIMITS.phidd_max
    assert amp[0] == pytest.approx(teacher.AMP_CENTRE)
    assert rate[0] == pytest.approx(teacher.WAIST_RATE_CENTRE)
    # half the widest waist: A - rate^2 / (2 accel), the stroke's cruise
    assert waist[0] == pytest.approx(0.5 * (amp[0] - rate[0] ** 2 / (2 * a)))
    assert amp[1] == LIMITS.phi_max and rate[1] == LIMITS.phid_max
    assert waist[1] == pytest.approx(LIMITS.phi_max - LIMITS.phid_max**2 / (2 * a))
    # the smallest amplitude's reach caps the rate: sqrt(2 accel A)
    assert amp[2] == pytest.approx(teacher.AMP_CENTRE - teacher.AMP_HALF)
    assert rate[2] == pytest.approx(
        min(teacher.WAIST_RATE_CENTRE - teacher.WAIST_RATE_HALF, np.sqrt(2 * a * amp[2]))
    )
    assert waist[2] == 0.0
    assert amp[3] == LIMITS.phi_max and rate[3] == teacher.RATE_MIN
    assert waist[3] == pytest.approx(LIMITS.phi_max - teacher.RATE_MIN**2 / (2 * a))
    # the slow vehicles' best gaits (2.8-5.5 rad/s across the waist) are within the range
    assert teacher.WAIST_RATE_CENTRE - teacher.WAIST_RATE_HALF <= 2.8
    # every action gives a gait the drive can follow
    g = np.random.default_rng(0).uniform(-2, 2, (200, 3))
    teacher.gait_of(teacher.strokes(g, LIMITS), 0.02, LIMITS, "velocity")


def test_a_waisted_student_probes_with_the_stroke_and_switches_to_its_waisted_stroke():
    """A student of three outputs: the probe is the full stroke at the rate limit, bit for
    bit the stroke student's, and after it each env drives ``strokes`` of its estimate."""
    m = adaptive.WINDOW * 6

    def ident(y):
        k = len(y)
        w = [(np.zeros((m, k), np.float32), np.zeros(k, np.float32))]
        return adaptive.Identifier(w, np.zeros(m), np.ones(m), np.array(y), np.ones(k))

    three, two = ident([0.9, -0.5, -0.4]), ident([0.9, -0.5])
    env = RollerRacerVectorEnv(2, domain_randomization=0.1, max_episode_steps=None)
    runs = []
    for student in (teacher.StudentStroke(three, env.dt, env.limits),
                    teacher.StudentStroke(two, env.dt, env.limits)):  # fmt: skip
        obs, _ = env.reset(seed=3)
        state, acts = None, []
        for _ in range(adaptive.PROBE_STEPS + 100):
            a, state = student.predict(obs, state)
            acts.append(a)
            obs, *_ = env.step(a)
        runs.append((np.array(acts), state, student))
    (a3, s3, p3), (a2, _, _) = runs
    probe = adaptive.PROBE_STEPS
    assert np.array_equal(a3[:probe], a2[:probe])
    assert s3.switched.all()
    want = teacher.strokes(np.array([[0.9, -0.5, -0.4]]), env.limits)
    got = p3.strokes(s3)
    for name, w in zip(("amplitude", "rate", "waist"), want, strict=True):
        np.testing.assert_allclose(got[name], w[0], rtol=1e-12)
    assert got["waist"][0] < WaistedStrokeGait.widest(want[0], want[1], 120.0)[0]


def test_the_teachers_observation_is_each_parameters_relative_offset_over_the_spread():
    p0 = dataclasses.asdict(RacerParams())
    assert teacher.PARAMS == tuple(p0)
    heavy = dict(p0, m1=p0["m1"] * 1.1, k2=p0["k2"] * 0.95)
    x = teacher.privileged([p0, heavy], 0.1)
    assert x.shape == (2, len(p0)) and np.all(x[0] == 0)
    i, j = teacher.PARAMS.index("m1"), teacher.PARAMS.index("k2")
    assert x[1, i] == pytest.approx(1.0) and x[1, j] == pytest.approx(-0.5)
    assert np.count_nonzero(x[1]) == 2


def test_driving_the_full_stroke_on_table_ii_approaches_its_closed_form_speed():
    """The mean reward of the nominal vehicle's best stroke, driven from rest through the
    env, over the task's scored part (200-300 s), against the kernel's closed form of the
    periodic regime (an independent computation: the regime is solved, not stepped). The
    reward's axis is a moving average of the heading, which wobbles with the heading's
    swing by its 1/tau share: a slow axis (100 s) keeps that below the tolerance."""
    env = RollerRacerVectorEnv(1, max_episode_steps=None, heading_tau=100.0, reset_noise_scale=0.0)
    obs, _ = env.reset(seed=0)
    speed = teacher.drive(env, obs, np.array([0.8]), np.array([10.0]), 15000, 5000)
    bound = analysis.optimal_stroke(None)["speed"]
    assert speed[0] == pytest.approx(bound, rel=1e-3)


def test_the_bandit_is_one_episode_per_step_paid_its_mean_reward():
    """Each step drives every env's stroke over a (shortened) episode and pays the mean
    reward of its scored part over Table II's bound; every step ends every episode; the
    next observation is the next vehicle's; two bandits of one seed draw the same."""
    kw = {"episode_seconds": 4.0, "score_from": 2.0}
    a, b = (teacher.make_bandit(3, 0.1, 5, **kw) for _ in range(2))
    oa, ob = a.reset(), b.reset()
    assert oa.shape == (3, len(teacher.PARAMS)) and np.array_equal(oa, ob)
    assert np.all(np.abs(oa) <= 1.0 + 1e-6) and a.observation_space.contains(oa[0])
    act = np.array([[1.0, 1.0], [0.0, 0.0], [-0.5, 0.3]], np.float32)
    # the oracle: the same vehicles driven by ``drive`` in an env of their own
    env = RollerRacerVectorEnv(
        3, domain_randomization=0.1, max_episode_steps=None, heading_tau=20.0
    )
    obs, _ = env.reset(seed=5)
    amp, rate = teacher.strokes(act, env.limits)
    want = teacher.drive(env, obs, amp, rate, 200, 100) / analysis.optimal_stroke(None)["speed"]
    obs2, reward, done, infos = a.step(act)
    assert np.allclose(reward, want, rtol=1e-6) and done.all()
    assert all(np.array_equal(i["terminal_observation"], o) for i, o in zip(infos, oa, strict=True))
    assert not np.array_equal(obs2, oa)  # new vehicles
    assert np.array_equal(obs2, b.step(act)[0])


def test_relative_advantages_divide_by_the_critics_floored_value():
    """``--relative``: a vehicle's advantage over its expected reward, which is floored; the
    floor is RELATIVE_FLOOR m/s in the reward's unit (Table II's bound)."""
    adv = np.array([[0.1, -0.2, 0.05, 0.3]])
    values = np.array([[0.5, 1.0, 0.01, -0.4]])
    got = teacher.relative_advantages(adv, values, 0.1)
    np.testing.assert_array_equal(got, [[0.1 / 0.5, -0.2 / 1.0, 0.05 / 0.1, 0.3 / 0.1]])


def test_the_student_drives_the_stroke_of_the_teachers_action():
    ident = adaptive.Identifier(
        [(np.zeros((300, 2), np.float32), np.zeros(2, np.float32))],
        np.zeros(300), np.ones(300), np.array([1.2, -0.4]), np.ones(2),
    )  # fmt: skip
    policy = teacher.StudentStroke(ident, limits=LIMITS)
    est = ident(np.zeros((1, 300)))
    amp, rate = teacher.strokes(est, LIMITS)
    assert np.array_equal(policy.stroke(est), np.stack([amp, rate], axis=1))
    assert policy.stroke(est)[0, 0] == LIMITS.phi_max  # beyond the range: the limit


def test_the_command_refuses_bad_arguments_in_one_line(tmp_path, capsys):
    from roller_racer.lab import cli

    for flags, what in (
        (["--spread", "2"], "--spread"),
        (["--num-envs", "64", "--teacher-episodes", "8"], "--teacher-episodes"),
        (["--student-vehicles", "3"], "--student-vehicles"),
    ):
        assert cli.main(["teacher", str(tmp_path / "a"), *flags]) == 2
        err = capsys.readouterr().err.strip()
        assert what in err and "\n" not in err
    assert not (tmp_path / "a").exists()


def test_a_student_agent_loads_as_its_policy_and_names_its_task():
    names = [f"RollerRacerRandom-v0_{i}" for i in (1, 2, 3)]
    assert [p.name for p in AGENTS] == names and [p.name for p in WAIST_AGENTS] == names
    for folder in AGENTS + WAIST_AGENTS:
        policy, env_kwargs, cfg = agents.load(folder)[:3]
        assert isinstance(policy, teacher.StudentStroke)
        waisted = cfg["teacher"]["strokes"].get("gait") == "waisted"
        assert waisted == (folder in WAIST_AGENTS) and policy.n_out == (3 if waisted else 2)
        assert cfg["env_id"] == "RollerRacerRandom-v0" and "domain_randomization" not in env_kwargs
        # the student's vehicles are none of the reported ones (reset seeds 0..63)
        assert cfg["identifier"]["seed"] >= 64


@pytest.mark.parametrize("folder", AGENTS, ids=lambda p: p.name)
def test_each_committed_student_meets_the_targets_on_vehicles_it_never_saw(folder):
    """Issue #27's targets at +-10% (median >= 0.98, 10th percentile >= 0.95 of each
    vehicle's own bound) on 24 of the reported vehicles, and >= 0.99 on Table II."""
    policy, env_kwargs, cfg = agents.load(folder)[:3]
    res = robustness.evaluate({"agent": policy}, 0.1, 24, env_kwargs=env_kwargs, gaits=False)
    s = res["summary"]["agent"]
    assert s["median"] >= 0.98 and s["p10"] >= 0.95, s
    nominal = robustness.evaluate({"agent": policy}, 0.0, 1, env_kwargs=env_kwargs, gaits=False)
    assert nominal["summary"]["agent"]["median"] >= 0.99, nominal["summary"]


@pytest.mark.parametrize("folder", WAIST_AGENTS, ids=lambda p: p.name)
def test_each_committed_waisted_student_meets_the_targets_and_reaches_past_the_stroke(folder):
    """The targets as above, and issue #27 item 3's point: on the slow vehicles among the
    24 (reset seeds 6 and 20, whose fastest gaits are no stroke) the waisted student scores
    >= 0.9 of the collocation optimum, where a stroke reaches at most 0.83 and 0.44 of it."""
    import json

    policy, env_kwargs, cfg = agents.load(folder)[:3]
    res = robustness.evaluate({"agent": policy}, 0.1, 24, env_kwargs=env_kwargs, gaits=False)
    s = res["summary"]["agent"]
    assert s["median"] >= 0.98 and s["p10"] >= 0.95, s
    colloc = json.loads(COLLOCATION.read_text())["vehicles"]
    for row in res["table"]:
        if row["reset_seed"] in (6, 20):
            c = colloc[str(row["reset_seed"])]
            assert c["stroke"] == pytest.approx(row["bound_stroke"], rel=1e-12)
            assert c["collocation"] > 1.2 * c["stroke"]
            assert row["agent"]["speed"] >= 0.9 * c["collocation"], (row["reset_seed"], c)
    nominal = robustness.evaluate({"agent": policy}, 0.0, 1, env_kwargs=env_kwargs, gaits=False)
    assert nominal["summary"]["agent"]["median"] >= 0.99, nominal["summary"]
