"""The registered tasks: their ids, the vehicle's bound in info, the redraw of slow vehicles
and the score, each against an independent tally of the measure it claims to be."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import roller_racer
from roller_racer import RollerRacerEnv, RollerRacerVectorEnv, analysis, tasks
from roller_racer.gaits import StrokeGait

from extras import need

ROOT = Path(__file__).resolve().parents[1]

STEPS = tasks.TASKS["RollerRacerRandom-v0"].max_episode_steps  # 15000: 300 s
K0 = int(round(tasks.SCORE_FROM / 0.02))  # 10000: the scored part starts after this step


class Tally:
    """The score typed in from its definition (docs/tasks.md, `roller-racer robustness`):
    the displacement of P from step k0 to the end, projected on the plain mean of psi over
    steps k0 + 1 .. end (or, with ``start``, on each env's heading at reset), per second,
    over the bound given."""

    def __init__(self, n: int, k0: int = K0, start: np.ndarray | None = None) -> None:
        self.k0, self.start = k0, start
        self.xy0 = np.zeros((n, 2))
        self.psi_sum = np.zeros(n)
        self.samples = 0

    def mark(self, k: int, x: np.ndarray, y: np.ndarray, psi: np.ndarray) -> None:
        if k == self.k0:
            self.xy0 = np.stack([x, y], axis=1)
        elif k > self.k0:
            self.psi_sum = self.psi_sum + psi
            self.samples += 1

    def score(self, x: np.ndarray, y: np.ndarray, bound: np.ndarray | float) -> np.ndarray:
        h = self.psi_sum / self.samples if self.start is None else self.start
        d = np.stack([x, y], axis=1) - self.xy0
        return (d[:, 0] * np.cos(h) + d[:, 1] * np.sin(h)) / (self.samples * 0.02) / bound


def test_the_tasks_are_registered_with_their_episode_and_keywords():
    assert roller_racer.ENV_IDS == (
        "RollerRacer-v0",
        "RollerRacer-v1",
        "RollerRacerRandom-v0",
        "RollerRacerRandom-v1",
        "RollerRacerRandomSteadyAxis-v0",
        "RollerRacerPrototype-v0",
        "RollerRacerPrototype-v1",
    )
    v0, v1, rnd, rnd1, steady, proto, proto1 = (gym.spec(i) for i in roller_racer.ENV_IDS)
    assert v0.max_episode_steps == 1000 and v0.kwargs == {}  # unchanged
    assert v1.max_episode_steps == rnd.max_episode_steps == 15000  # 300 s of 0.02 s
    assert proto.max_episode_steps == 15000
    assert v1.kwargs == {"score_from": 200.0}
    assert rnd.kwargs == {"domain_randomization": 0.1, "score_from": 200.0, "min_bound": 0.1}
    # issue #28: the offset within +-0.02 rad per episode, Table II within +-5%, the
    # imperfections at docs/prototype.md's values, scored along the start heading over the
    # nominal bound
    assert proto.kwargs == {
        "domain_randomization": 0.05,
        "phi_offset_spread": 0.02,
        "backlash": 0.01,
        "obs_noise": 0.01,
        "action_delay": 1,
        "score_from": 200.0,
        "score_axis": "start_heading",
        "score_bound": "nominal",
        "min_bound": 0.1,
    }
    # issue #52: version 1 over each vehicle's best waisted stroke; the per-step learners'
    # heading_tau; the prototype rewarded along its score's axis, over its own vehicle
    assert rnd1.kwargs == rnd.kwargs | {"bound_gait": "waisted"}
    assert steady.kwargs == rnd1.kwargs | {"heading_tau": 20.0}
    assert proto1.kwargs == {k: v for k, v in proto.kwargs.items() if k != "score_bound"} | {
        "reward_axis": "start_heading",
        "bound_gait": "waisted",
    }
    assert rnd1.max_episode_steps == steady.max_episode_steps == proto1.max_episode_steps == 15000
    goal1 = gym.spec("RollerRacerGoal-v1")
    assert goal1.kwargs == {"phase_clock": 0.4867}
    assert goal1.max_episode_steps == gym.spec("RollerRacerGoal-v0").max_episode_steps
    for env_id in roller_racer.ENV_IDS:
        env = gym.make(env_id)
        assert isinstance(env.unwrapped, RollerRacerEnv)
        venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
        assert isinstance(venv.unwrapped, RollerRacerVectorEnv)


@pytest.mark.filterwarnings("ignore:.*infinity")
@pytest.mark.parametrize(
    "env_id", ["RollerRacer-v1", "RollerRacerRandom-v0", "RollerRacerPrototype-v0"]
)
def test_gymnasium_and_sb3_checkers_pass_on_the_scored_tasks(env_id):
    check_env(gym.make(env_id).unwrapped)
    need("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    sb3_check_env(gym.make(env_id), warn=True)


def test_version_1s_bound_is_the_vehicles_best_waisted_stroke_near_collocation():
    """``RollerRacerRandom-v1`` draws version 0's vehicles (``min_bound`` is on the best
    stroke) and reports each one's best waisted stroke: the speed of its gait as the Python
    ``WaistedStrokeGait`` draws it (an independent profile, sampled), never below the best
    stroke, and on the slow vehicles 20, 31 and 6 within 0.2% below the committed
    collocation optimum over every periodic gait (CasADi, docs/robustness.md) and not above
    it beyond the mesh's 1e-4."""
    from roller_racer import WaistedStrokeGait

    seeds = [20, 31, 6, 1]
    coll = json.loads(
        (ROOT / "training/experiments/RollerRacerRandom-v0/collocation_bounds.json").read_text()
    )["vehicles"]
    v0 = gym.make_vec("RollerRacerRandom-v0", num_envs=4, vectorization_mode="vector_entry_point")
    v1 = gym.make_vec("RollerRacerRandom-v1", num_envs=4, vectorization_mode="vector_entry_point")
    _, i0 = v0.reset(seed=seeds)
    _, i1 = v1.reset(seed=seeds)
    for k, seed in enumerate(seeds):
        p = v1.unwrapped.env_params(k)
        assert p == v0.unwrapped.env_params(k)
        o = analysis.optimal_waisted_stroke(p)
        assert i1["bound"][k] == o["speed"] and i0["bound"][k] == o["stroke_speed"]
        assert o["speed"] >= o["stroke_speed"]
        g = WaistedStrokeGait(o["amplitude"], o["rate"], o["waist"], 120.0)
        t = np.linspace(0.0, float(g.T), 4000, endpoint=False)
        kx = analysis.gait_regime(t, g.phi(t), g.phid(t), float(g.T), p)["kx"]
        assert kx == pytest.approx(o["speed"], rel=1e-4)
        c = coll[str(seed)]["collocation"]
        assert 0.998 * c <= o["speed"] <= c * (1 + 1e-4), (seed, o["speed"], c)
    slow = [analysis.optimal_waisted_stroke(v1.unwrapped.env_params(k)) for k in range(3)]
    assert all(o["speed"] > 1.15 * o["stroke_speed"] for o in slow)  # the waist matters there


def test_the_bound_is_the_vehicles_best_stroke_and_slow_vehicles_are_drawn_again():
    n, seed = 8, 100
    # the same draws without min_bound: two of these eight vehicles have no forward stroke
    # of 0.1 m/s, and the task draws them again
    plain = RollerRacerVectorEnv(n, domain_randomization=0.1, max_episode_steps=None)
    plain.reset(seed=seed)
    first = [plain.env_params(i) for i in range(n)]
    first_bound = [analysis.optimal_stroke(p)["speed"] for p in first]
    envs = gym.make_vec("RollerRacerRandom-v0", num_envs=n, vectorization_mode="vector_entry_point")
    _, info = envs.reset(seed=seed)
    assert "score" not in info and info["_bound"].all()
    redrawn = 0
    for i in range(n):
        p = envs.unwrapped.env_params(i)
        assert info["bound"][i] == analysis.optimal_stroke(p)["speed"]
        assert info["bound"][i] >= 0.1
        if first_bound[i] >= 0.1:
            assert p == first[i], f"vehicle {i} had a forward stroke but was drawn again"
        else:
            assert p != first[i]
            redrawn += 1
    assert redrawn == 2, first_bound
    # deterministic from the seed
    again = gym.make_vec(
        "RollerRacerRandom-v0", num_envs=n, vectorization_mode="vector_entry_point"
    )
    again.reset(seed=seed)
    assert [again.unwrapped.env_params(i) for i in range(n)] == [
        envs.unwrapped.env_params(i) for i in range(n)
    ]


def test_the_vector_task_scores_its_last_100_s_and_the_best_stroke_scores_about_1():
    n, seed = 3, 100
    envs = gym.make_vec("RollerRacerRandom-v0", num_envs=n, vectorization_mode="vector_entry_point")
    u = envs.unwrapped
    obs, info = envs.reset(seed=seed)
    best = [analysis.optimal_stroke(u.env_params(i)) for i in range(n)]
    bound = info["bound"].copy()
    gait = StrokeGait(
        np.array([b["amplitude"] for b in best]),
        np.array([b["rate"] for b in best]),
        best[0]["accel"],
        u.dt,
        u.limits,
        u.action_mode,
    )
    tally, state, start = Tally(n), None, np.ones(n, dtype=bool)
    for k in range(1, STEPS + 1):
        action, state = gait.predict(obs, state=state, episode_start=start, deterministic=True)
        start[:] = False
        obs, _, term, trunc, info = envs.step(np.asarray(action, dtype=np.float32))
        psi = np.array([u.state_dict(i)["psi"] for i in range(n)])
        tally.mark(k, info["x"], info["y"], psi)
        assert not term.any()
        assert ("score" in info) == (k > K0), k
        assert (trunc.all()) == (k == STEPS)
    want = tally.score(info["x"], info["y"], bound)
    np.testing.assert_allclose(info["score"], want, rtol=1e-12)
    assert info["_score"].all()
    # the bound's own gait, tracked at the env's step: 1 to within the tracking (0.990,
    # 1.0005 and 0.990 on these three; below 0.98 the measure or the regime would be off)
    assert np.all((info["score"] > 0.98) & (info["score"] < 1.002)), info["score"]
    # the next step starts the next episode: new vehicles, their bounds, no score yet
    before = [u.env_params(i) for i in range(n)]
    obs, _, _, _, info = envs.step(np.zeros((n, 1), dtype=np.float32))
    assert "score" not in info
    for i in range(n):
        assert u.env_params(i) != before[i]
        assert info["bound"][i] == analysis.optimal_stroke(u.env_params(i))["speed"]


def bang_bang(k: int) -> np.ndarray:
    """Full rate, reversing every 15 steps."""
    return np.array([1.0 if (k // 15) % 2 == 0 else -1.0], dtype=np.float32)


def test_the_single_env_is_scored_through_its_time_limit():
    env = gym.make("RollerRacer-v1")
    _, info = env.reset(seed=3)
    bound = info["bound"]
    assert bound == analysis.optimal_stroke()["speed"]  # the nominal vehicle's
    tally = Tally(1)
    for k in range(1, STEPS + 1):
        _, _, term, trunc, info = env.step(bang_bang(k))
        s = env.unwrapped.state_dict()
        tally.mark(k, np.array([info["x"]]), np.array([info["y"]]), np.array([s["psi"]]))
        assert ("score" in info) == (k > K0)
        assert trunc == (k == STEPS) and not term
    want = tally.score(np.array([info["x"]]), np.array([info["y"]]), np.array([bound]))[0]
    assert info["score"] == pytest.approx(want, rel=1e-12)
    assert 0.0 < info["score"] < 1.0  # a fixed bang-bang is a slower gait than the best stroke


def test_the_sb3_vec_env_builds_the_task_and_reports_its_score_at_the_end():
    need("stable_baselines3")
    from roller_racer.sb3 import RollerRacerVecEnv

    n = 2
    venv = RollerRacerVecEnv(n, seed=5, env_id="RollerRacerRandom-v0")
    assert venv.spec.id == "RollerRacerRandom-v0" and venv.max_episode_steps == STEPS
    ref = gym.make_vec("RollerRacerRandom-v0", num_envs=n, vectorization_mode="vector_entry_point")
    ref.reset(seed=5)
    venv.reset()
    for k in range(1, STEPS + 1):
        a = np.stack([bang_bang(k + 7 * i) for i in range(n)])
        _, _, dones, infos = venv.step(a)
        _, _, _, _, rinfo = ref.step(a)
        assert all(("score" in i) == (k > K0) for i in infos)
    assert dones.all()
    for i in range(n):
        assert infos[i]["score"] == rinfo["score"][i]  # the same vehicles, the same bits
        assert infos[i]["bound"] == rinfo["bound"][i]


def test_the_start_heading_score_is_the_progress_along_the_reset_heading_over_the_nominal_bound():
    """``score_axis="start_heading"``, ``score_bound="nominal"`` (the prototype task's): the
    displacement over the scored part projected on the heading psi each env had at its
    reset, per second, over the bound of the configured (nominal) vehicle, not the drawn
    one's. The same env with ``score_axis="mean_heading"`` projects on the mean heading."""
    n, k0, steps = 3, 100, 1600
    kw = dict(
        domain_randomization=0.05,
        phi_offset_spread=0.1,  # the widest offsets: the paths turn
        score_from=k0 * 0.02,
        max_episode_steps=steps,
        score_axis="start_heading",
        score_bound="nominal",
    )
    envs = RollerRacerVectorEnv(n, **kw)
    mean = RollerRacerVectorEnv(n, **{**kw, "score_axis": "mean_heading"})
    _, info = envs.reset(seed=9)
    mean.reset(seed=9)
    psi0 = np.array([envs.state_dict(i)["psi"] for i in range(n)])
    nominal = analysis.optimal_stroke()["speed"]  # Table II's best stroke
    own = [analysis.optimal_stroke(envs.env_params(i))["speed"] for i in range(n)]
    assert info["bound"].tolist() == own and nominal not in own  # info: the vehicle's own
    start, mean_tally = Tally(n, k0, start=psi0), Tally(n, k0)
    for k in range(1, steps + 1):
        a = np.stack([bang_bang(k + 5 * i) for i in range(n)])
        _, _, _, trunc, info = envs.step(a)
        _, _, _, _, minfo = mean.step(a)
        psi = np.array([envs.state_dict(i)["psi"] for i in range(n)])
        for t in (start, mean_tally):
            t.mark(k, info["x"], info["y"], psi)
    assert trunc.all()
    want = start.score(info["x"], info["y"], nominal)
    np.testing.assert_allclose(info["score"], want, rtol=1e-12, atol=1e-15)
    along_mean = mean_tally.score(info["x"], info["y"], nominal)
    np.testing.assert_allclose(minfo["score"], along_mean, rtol=1e-12, atol=1e-15)
    # the offsets turned the paths: their mean headings are off the start ones (0.10-1.11 rad)
    h = mean_tally.psi_sum / mean_tally.samples
    assert np.all(np.abs(h - psi0) > 0.05)


def test_a_state_taken_in_the_scored_part_continues_identically():
    envs = RollerRacerVectorEnv(2, max_episode_steps=60, score_from=0.6)
    envs.reset(seed=1)
    for k in range(40):
        envs.step(np.stack([bang_bang(k), bang_bang(k + 4)]))
    saved = envs.get_state()
    runs = []
    for _ in range(2):
        envs.set_state(saved)
        out = []
        for k in range(40, 70):
            _, _, _, _, info = envs.step(np.stack([bang_bang(k), bang_bang(k + 4)]))
            out.append((info.get("score", np.full(2, np.nan)).tobytes(), info["bound"].tobytes()))
        runs.append(out)
    assert runs[0] == runs[1]


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"score_from": 0.03}, "score_from"),  # not a whole number of 0.02 s steps
        ({"score_from": -1.0}, "score_from"),
        ({"score_from": "200"}, "score_from"),
        ({"min_bound": 0.0}, "min_bound"),
        ({"min_bound": 2.5}, "min_bound"),  # above Table II's own bound, 2.476 m/s
        ({"min_bound": float("nan")}, "min_bound"),
        ({"score_axis": "x"}, "score_axis"),
        ({"score_bound": "own"}, "score_bound"),
        ({"score_axis": 1}, "score_axis"),
    ],
)
def test_bad_task_keywords_are_refused_and_named(kwargs, named):
    for make in (RollerRacerEnv, RollerRacerVectorEnv):
        with pytest.raises(ValueError, match=named):
            make(**kwargs)


def test_along_the_start_heading_the_reward_sums_to_the_score():
    """``reward_axis="start_heading"`` rewards the progress along the heading of the reset,
    the axis ``score_axis="start_heading"`` scores along: the forward rewards of the scored
    part are the steps' displacements along that one axis, so their mean over the nominal
    bound telescopes to the score. The observation's heading is the heading turned since
    the reset."""
    n, k0, steps = 3, 50, 400
    kw = dict(
        domain_randomization=0.05,
        phi_offset_spread=0.1,  # the paths turn
        score_from=k0 * 0.02,
        max_episode_steps=steps,
        score_axis="start_heading",
        score_bound="nominal",
        reward_axis="start_heading",
    )
    envs = RollerRacerVectorEnv(n, **kw)
    obs, _ = envs.reset(seed=4)
    psi0 = np.array([envs.state_dict(i)["psi"] for i in range(n)])
    np.testing.assert_array_equal(obs[:, 4:6], np.tile([0.0, 1.0], (n, 1)))
    forward = np.zeros(n)
    for k in range(1, steps + 1):
        obs, _, _, _, info = envs.step(np.stack([bang_bang(k + 7 * i) for i in range(n)]))
        if k > k0:
            forward += info["reward_forward"]
        psi = np.array([envs.state_dict(i)["psi"] for i in range(n)])
        np.testing.assert_allclose(obs[:, 4], np.sin(psi - psi0), atol=1e-6)
        np.testing.assert_allclose(obs[:, 5], np.cos(psi - psi0), atol=1e-6)
    nominal = analysis.optimal_stroke()["speed"]
    np.testing.assert_allclose(info["score"], forward / (steps - k0) / nominal, rtol=1e-9)
    assert np.all(np.abs(psi - psi0) > 0.05)  # they turned: the axis did not follow


def test_task_scores_are_the_tasks_own_scores_of_the_same_episodes(monkeypatch):
    """``task_scores`` drives a policy on a scored task's episodes (reset seeds seed..) with
    the task's keywords over the policy's, and returns each episode's score at its end and
    the heading turned over the scored part per minute: both against a tally of the same
    episodes in an env built here, on a short task of the prototype's keywords."""
    from roller_racer.lab.task_score import task_kwargs, task_scores

    n, k0, steps, seed = 3, 100, 400, 7
    short = tasks.Task(
        "Short-v0", dict(tasks.TASKS["RollerRacerPrototype-v0"].kwargs, score_from=k0 * 0.02), steps
    )
    monkeypatch.setitem(tasks.TASKS, "Short-v0", short)
    stroke = analysis.optimal_stroke()
    gait = StrokeGait(stroke["amplitude"], stroke["rate"], stroke["accel"])
    # the policy's own keywords stay where the task sets none; the task's win where it does
    mine = {"action_mode": "velocity", "heading_tau": 5.0, "backlash": 0.0}
    kw = task_kwargs("Short-v0", mine)
    assert kw["heading_tau"] == 5.0 and kw["backlash"] == tasks.PROTOTYPE["backlash"]
    res = task_scores(gait, "Short-v0", episodes=n, seed=seed, env_kwargs=mine, window=1.0)

    envs = RollerRacerVectorEnv(n, max_episode_steps=steps, **kw)
    obs, info = envs.reset(seed=seed)
    psi0 = np.array([envs.state_dict(i)["psi"] for i in range(n)])
    tally, state = Tally(n, k0, start=psi0), None
    psis = []
    for k in range(1, steps + 1):
        action, state = gait.predict(obs, state=state, deterministic=True)
        obs, _, _, trunc, info = envs.step(np.asarray(action, dtype=np.float32))
        psi = np.array([envs.state_dict(i)["psi"] for i in range(n)])
        tally.mark(k, info["x"], info["y"], psi)
        psis.append(psi)
    assert trunc.all()
    nominal = stroke["speed"]
    np.testing.assert_allclose(res["score"], tally.score(info["x"], info["y"], nominal), 1e-12)
    # 50 steps (1 s) after step k0, and the last 50; their middles are 250 steps apart
    first, last = np.mean(psis[k0 : k0 + 50], axis=0), np.mean(psis[-50:], axis=0)
    np.testing.assert_allclose(res["drift"], (last - first) / (250 * 0.02 / 60), rtol=1e-9)
    np.testing.assert_array_equal(res["bound"], info["bound"])
    assert np.all(np.abs(res["drift"]) > 0.1)  # the offsets turn the open-loop stroke
    with pytest.raises(ValueError, match="no score"):
        task_scores(gait, "RollerRacer-v0")
    with pytest.raises(ValueError, match="episodes"):
        task_scores(gait, "Short-v0", episodes=0)
    with pytest.raises(ValueError, match="window"):
        task_scores(gait, "Short-v0", episodes=1, window=3.5)  # longer than half of 6 s


def test_the_registry_is_what_gymnasium_registered():
    """One record per registered id (issue #52): every task of ``tasks.all()`` is in
    Gymnasium's registry with the record's entry points, keywords and episode length, and
    every roller_racer id there has a record; ``tasks.get`` finds each, with or without the
    module prefix, and refuses an unknown id by listing the registered ones."""
    from gymnasium.envs.registration import registry

    records = tasks.all()
    ids = [t.id for t in records]
    assert len(set(ids)) == len(ids)
    ours = sorted(i for i, s in registry.items() if str(s.entry_point).startswith("roller_racer"))
    assert ours == sorted(ids)
    for t in records:
        spec = gym.spec(t.id)
        assert (spec.entry_point, spec.vector_entry_point) == (t.entry_point, t.vector_entry_point)
        assert spec.kwargs == t.kwargs and spec.max_episode_steps == t.max_episode_steps
        assert tasks.get(t.id) is t is tasks.get(f"roller_racer:{t.id}")
        assert f"{t.name}-v{t.version}" == t.id
    assert tasks.TASKS | tasks.GOAL_TASKS == {t.id: t for t in records}
    with pytest.raises(ValueError, match=r"'RollerRacer-v9' is not a registered task.*-v0"):
        tasks.get("RollerRacer-v9")
    with pytest.raises(ValueError, match="has no score"):
        tasks.get("RollerRacer-v0").scoring()


def test_a_scored_tasks_selection_instances_are_apart_from_its_held_out_ones():
    """A training run selects its model on instances it is not scored on: for every scored
    record the selection reset seeds and the held-out ones are disjoint, and its targets
    are statistics it reports (or the Table II figure)."""
    scored = [t for t in tasks.all() if t.score is not None]
    assert {t.id for t in scored} == {
        "RollerRacer-v1",
        "RollerRacerRandom-v0",
        "RollerRacerRandom-v1",
        "RollerRacerRandomSteadyAxis-v0",
        "RollerRacerPrototype-v0",
        "RollerRacerPrototype-v1",
        "RollerRacerGoal-v0",
        "RollerRacerGoal-v1",
    }
    for t in scored:
        s = t.scoring()
        assert s.held_out.count > 0 and s.selection.count > 0
        assert not set(s.held_out) & set(s.selection), t.id
        assert set(s.targets) <= {*s.statistics, "table_ii"}, t.id


def test_every_reference_of_a_record_is_a_committed_agent_or_a_named_gait():
    """A record's references are gaits of ``tasks.REFERENCE_GAITS`` or agents committed in
    rl-zoo3's layout under training/agents (``<algo>/<env id>_<n>``, or one folder)."""
    for t in tasks.all():
        for name, ref in t.references.items():
            if ref in tasks.REFERENCE_GAITS:
                continue
            folder = ROOT / "training" / "agents" / ref
            assert folder.is_dir() and any(folder.iterdir()), (t.id, name, ref)
            if "/" in ref:
                algo, _, run = ref.partition("/")
                env_id, _, n = run.rpartition("_")
                assert n.isdigit() and tasks.get(env_id).id == env_id, ref


def test_the_docs_task_tables_are_the_registrys():
    """README.md and docs/tasks.md show the table the registry makes (``roller-racer tasks
    --write README.md docs/tasks.md`` writes it); the command prints the same table, with a
    row for every registered id."""
    import subprocess
    import sys

    from roller_racer.sections import fill

    text = tasks.table()
    for page in ("README.md", "docs/tasks.md"):
        committed = (ROOT / page).read_text()
        assert fill(committed, "tasks-table", text) == committed, f"{page}: run roller-racer tasks"
    out = subprocess.run(
        [sys.executable, "-m", "roller_racer.lab.cli", "tasks"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert out.strip() == text
    rows = text.splitlines()[2:]
    assert [r.split(" | ")[0].strip("| `") for r in rows] == [t.id for t in tasks.all()]
