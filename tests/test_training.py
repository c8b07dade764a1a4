"""The training scripts: a short run writes a run that loads; compare reproduces a committed
agent's recorded steady speed."""

from __future__ import annotations

import importlib
import json
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from stable_baselines3.common.vec_env import VecNormalize

from roller_racer import analysis
from roller_racer.lab import agents
from roller_racer.sb3 import (
    ALGOS,
    NormalizedPolicy,
    RollerRacerVecEnv,
    algorithm_class,
    load_policy,
)

from extras import need

ROOT = Path(__file__).resolve().parents[1]
AGENTS = ROOT / "training" / "agents"


def run_script(name: str, argv: list[str]):
    """The CLI command's own main (``roller_racer.<name>``), as `roller-racer <name>` runs it."""
    return importlib.import_module(f"roller_racer.{name}").main(argv)


@pytest.mark.parametrize("algo", ALGOS)
def test_a_short_training_run_writes_a_run_that_loads(tmp_path, algo):
    if algo in ("tqc", "crossq", "ppo_lstm"):  # sb3-contrib's
        need("sb3_contrib")
    run = run_script(
        "train",
        [
            "--algo",
            algo,
            "--total-timesteps",
            "2048",
            "--num-envs",
            "2",
            "--runs-dir",
            str(tmp_path),
            "--run-name",
            "short",
            "--no-progress-bar",
        ],
    )
    assert run == tmp_path / "short"
    for f in (
        "config.yaml",
        "model.zip",
        "vecnormalize.pkl",
        "metrics.json",
        "best_model.zip",
        "best_vecnormalize.pkl",
    ):
        assert (run / f).exists(), f
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["total_timesteps"] >= 2048 and metrics["algo"] == algo
    # the saved run loads as the policy SB3 itself would rebuild from the two files: its
    # model (trained for the run's steps) on observations normalised by its statistics
    policy = load_policy(str(run / "model.zip"), str(run / "vecnormalize.pkl"), algo)
    model = algorithm_class(algo).load(run / "model.zip", device="cpu")
    assert model.num_timesteps == metrics["total_timesteps"]
    vn = VecNormalize.load(str(run / "vecnormalize.pkl"), RollerRacerVecEnv(1))
    venv = RollerRacerVecEnv(4, seed=3)
    obs = [venv.reset()]
    rng = np.random.default_rng(0)
    for _ in range(30):
        obs.append(venv.step(rng.uniform(-1, 1, (4, 1)).astype(np.float32))[0])
    batch = np.concatenate(obs)
    expected = model.predict(vn.normalize_obs(batch), deterministic=True)[0]
    np.testing.assert_array_equal(policy.predict(batch, deterministic=True)[0], expected)
    assert list((run / "tb").iterdir()), "no TensorBoard logs"


def test_robustness_selection_keeps_the_model_with_the_best_score_on_vehicles(tmp_path):
    """A randomised run with each reward over its vehicle's bound, evaluated on vehicles and
    selected by their mean score: every evaluation records its vehicles' summary, the kept
    model is the one with the largest mean, and it is the model that scores so."""
    from roller_racer.lab import robustness

    run = run_script(
        "train",
        [
            "--total-timesteps",
            "3072",
            "--num-envs",
            "2",
            "--runs-dir",
            str(tmp_path),
            "--run-name",
            "rob",
            "--no-progress-bar",
            "--set",
            "hyperparams.n_steps=512,hyperparams.batch_size=256,env.domain_randomization=0.1,"
            "eval.every=1024,eval.seconds=20,eval.tail=10,eval.robustness.spread=0.1,"
            "eval.robustness.vehicles=3,eval.select=robustness.mean,reward_per_bound.floor=0.3,"
            "env.min_bound=0.1",
        ],
    )
    metrics = json.loads((run / "metrics.json").read_text())
    history = metrics["evaluations"]
    assert len(history) == 4 and metrics["select"] == "robustness.mean"
    means = [h["robustness"]["mean"] for h in history]
    assert all(h["robustness"]["n"] <= 3 for h in history)
    assert metrics["best_score"] == max(m for m in means if m == m)
    best = load_policy(str(run / "best_model.zip"), str(run / "best_vecnormalize.pkl"), "ppo")
    env_kwargs = {"domain_randomization": None, "min_bound": 0.1}  # the run's env's, as it saw it
    rob = robustness.evaluate(
        {"best": best},
        0.1,
        3,
        seed=100_000,
        env_kwargs=env_kwargs,
        seconds=20,
        tail=10,
        gaits=False,
    )
    assert rob["summary"]["best"]["mean"] == metrics["best_score"]


def committed_agents() -> list[Path]:
    return sorted(p.parent for p in AGENTS.glob("**/RollerRacer-v0_*/result.json"))


def perturbed_speeds(agent: Path, copies: int = 16, noise: float = 1e-6) -> np.ndarray:
    """The agent's steady speed (chord of P over the last 100 s of 300 s from rest) in
    ``copies`` runs, the first as it is and the others with relative noise of ``noise`` on
    their observations (16 float32 ulps): the spread rounding alone can make. One vector
    env, one batched forward pass a step."""
    a = agents.locate(agent)
    env_kwargs = agents.measured_env_kwargs(a.cfg)
    policy = load_policy(str(a.model), str(a.vecnormalize), a.cfg["algo"], env_kwargs)
    venv = RollerRacerVecEnv(copies, seed=0, max_episode_steps=10**9, **env_kwargs)
    obs = venv.reset()
    rng = np.random.default_rng(0)
    steps, tail = 300 * 50, 100 * 50
    assert venv.dt == 0.02
    xy = np.zeros((steps + 1, copies, 2))
    scale = np.full((copies, 1), noise)
    scale[0] = 0.0  # the first copy is the agent as it is
    for k in range(1, steps + 1):
        noisy = obs * (1 + scale * rng.standard_normal(obs.shape)).astype(np.float32)
        obs, _, _, infos = venv.step(policy.predict(noisy, deterministic=True)[0])
        xy[k] = [(i["x"], i["y"]) for i in infos]
    return np.linalg.norm(xy[-1] - xy[-1 - tail], axis=1) / (tail * venv.dt)


@pytest.mark.parametrize("agent", committed_agents(), ids=lambda p: str(p.relative_to(AGENTS)))
def test_a_committed_agents_recorded_steady_speed_is_what_it_does(agent):
    """The steady speed recorded with an agent (by ``compare --export``: the chord of P over
    the last 100 s of 300 s from rest, ``analysis.rollout`` and ``tail_speed``, as the next
    test shows compare measures it) is what the agent does. Where the gait is a stable cycle
    on a straight line, that figure is one number and the recorded one must match it within
    1%. Some agents' paths wander (the robust agent's heading swings with a 60 s period; an
    earlier SAC agent's random-walked), and where a wander goes depends on the last bits of
    the policy's float32 outputs, which differ between CPUs (MKL's AVX2 and AVX-512 paths
    gave that SAC agent 1.66 and 1.56 m/s). So the recorded figure must lie within 1% of the
    spread of the agent's steady speeds under rounding-level noise (``perturbed_speeds``);
    for a stable straight gait that spread is a point, and the check the 1% one."""
    recorded = json.loads((agent / "result.json").read_text())
    if recorded["algo"] in ("tqc", "crossq", "ppo_lstm"):
        need("sb3_contrib")
    m = recorded["measurement"]
    assert (m["seconds"], m["tail"], m["seed"]) == (300, 100, 0)
    speeds = perturbed_speeds(agent, copies=17)
    lo, hi = speeds.min(), speeds.max()
    assert 0.99 * lo <= recorded["steady_speed"] <= 1.01 * hi, (recorded["steady_speed"], lo, hi)


def test_compare_measures_the_chord_of_its_run_and_writes_its_report(tmp_path):
    """compare on a committed agent: its steady speed is the chord of P over the tail of the
    rollout it saves, the same figure as ``analysis.rollout`` and ``tail_speed`` give (what
    the test above checks of every agent over 300 s, the last 100 s: here 60 s, the last
    20 s), with the report, the GIF and the robustness figures on the vehicles it was asked
    for."""
    agent = AGENTS / "ppo" / "RollerRacer-v0_1"
    argv = [str(agent), "--out", str(tmp_path), "--gif-seconds", "1", "--robustness-vehicles", "3"]
    res = run_script("compare", [*argv, "--seconds", "60", "--tail", "20"])
    run = np.load(tmp_path / "learned.npz")
    t, x, y = run["t"], run["x"], run["y"]
    k = int(round(res["tail"] / (t[1] - t[0])))
    assert t[-1] == pytest.approx(res["seconds"]) and (res["seconds"], res["tail"]) == (60, 20)
    chord = np.hypot(x[-1] - x[-1 - k], y[-1] - y[-1 - k]) / (t[-1] - t[-1 - k])
    assert res["learned"]["steady_speed"] == pytest.approx(chord, rel=1e-12)
    a = agents.locate(agent)
    env_kwargs = agents.measured_env_kwargs(a.cfg)
    policy = load_policy(str(a.model), str(a.vecnormalize), a.cfg["algo"], env_kwargs)
    steady = analysis.tail_speed(analysis.rollout(policy, 60.0, env_kwargs, 0), 20.0)
    assert res["learned"]["steady_speed"] == steady
    assert (tmp_path / "report.md").exists() and (tmp_path / "learned.gif").exists()
    rob = json.loads((tmp_path / "robustness.json").read_text())
    assert rob["vehicles"] == 3 and res["robustness"]["summary"] == rob["summary"]
    assert "## On 3 vehicles within +-10% of Table II" in (tmp_path / "report.md").read_text()


def test_loading_an_agent_trained_with_n_step_returns_warns_of_nothing_it_ignores():
    """The committed TD3 agent trained with n-step returns; SB3 2.9 warns on loading it that
    n_steps is ignored, which is not so (the saved buffer keywords carry it): load_policy
    keeps that warning from the user, and the loaded model still has its n-step setting."""
    agent = agents.locate(AGENTS / "td3" / "RollerRacer-v0_1")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        policy = load_policy(str(agent.model), str(agent.vecnormalize), "td3")
    assert not [w for w in caught if "n_steps" in str(w.message)]
    assert policy.model.n_steps == 16
    assert policy.model.replay_buffer_kwargs == {"n_steps": 16, "gamma": 0.999}


def test_there_is_a_committed_agent():
    assert committed_agents(), "no agent committed under training/agents/"


def test_the_zoos_evaluation_callback_drives_the_nominal_vehicle_of_a_randomised_env():
    """Built as the zoo builds it (no env keywords): it reads the training env's keywords,
    keeps them but the randomisation, as ``train`` does."""
    from stable_baselines3 import PPO

    from roller_racer.lab.train import SteadySpeedEval
    from roller_racer.sb3 import RollerRacerVecEnv

    venv = RollerRacerVecEnv(2, seed=0, domain_randomization=0.1, heading_tau=20.0)
    cb = SteadySpeedEval(every=10, seconds=2, tail=1)
    cb.init_callback(PPO("MlpPolicy", venv, n_steps=64, batch_size=64, device="cpu"))
    assert cb.env_kwargs is not None
    assert "domain_randomization" not in cb.env_kwargs and cb.env_kwargs["heading_tau"] == 20.0


def test_the_algorithm_comes_from_the_config_when_no_algo_is_given(tmp_path):
    """``train --config F`` runs the algorithm F names; --algo, if given, must agree."""
    from roller_racer.lab.cli import UserError
    from roller_racer.lab.train import Args, load_config

    td3 = tmp_path / "td3.yaml"
    td3.write_text((ROOT / "python/roller_racer/configs/td3.yaml").read_text())
    cfg = load_config(Args(config=str(td3)))
    assert cfg["algo"] == "td3" and cfg["hyperparams"]["n_steps"] == 16
    assert load_config(Args(algo="td3", config=str(td3)))["algo"] == "td3"
    with pytest.raises(UserError, match="is a config for td3, not ppo"):
        load_config(Args(algo="ppo", config=str(td3)))
    assert load_config(Args())["algo"] == "ppo"  # neither: the package's ppo.yaml
    bad = tmp_path / "bad.yaml"
    bad.write_text("algo: nosuch\ntotal_timesteps: 10\n")
    with pytest.raises(UserError, match="algo must be one of .* got 'nosuch'"):
        load_config(Args(config=str(bad)))


def test_a_frame_stacked_policy_acts_as_sb3s_vecframestack_drives_it(tmp_path):
    """``frame_stack: 3``: the model sees the last three normalised observations. Driven by
    ``NormalizedPolicy`` on plain observations, it must act exactly as it does behind SB3's
    own ``VecNormalize`` + ``VecFrameStack`` (the oracle), across episode ends, where
    VecFrameStack zeroes the stack."""
    from stable_baselines3.common.vec_env import VecFrameStack, VecNormalize

    from roller_racer.lab.agents import zoo_hyperparams

    run = run_script(
        "train",
        ["--algo", "ppo", "--total-timesteps", "1024", "--num-envs", "2", "--set",
         "frame_stack=3,hyperparams.n_steps=256,hyperparams.batch_size=128",
         "--runs-dir", str(tmp_path), "--run-name", "fs", "--no-progress-bar"],
    )  # fmt: skip
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert zoo_hyperparams(cfg)["frame_stack"] == 3
    policy = load_policy(str(run / "model.zip"), str(run / "vecnormalize.pkl"), "ppo")
    assert policy.model.observation_space.shape == (18,) and policy.frames(6) == 3

    def env() -> RollerRacerVecEnv:  # short episodes: several resets in 70 steps
        return RollerRacerVecEnv(2, seed=5, max_episode_steps=25, reset_noise_scale=0.1)

    oracle = VecNormalize.load(str(run / "vecnormalize.pkl"), env())
    oracle.training = False
    oracle = VecFrameStack(oracle, 3)
    plain = env()
    stacked_obs, obs = oracle.reset(), plain.reset()
    state, start, resets = None, np.ones(2, dtype=bool), 0
    for _ in range(70):
        want, _ = policy.model.predict(stacked_obs, deterministic=True)
        got, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        np.testing.assert_array_equal(got, want)
        stacked_obs, _, dones, _ = oracle.step(want)
        obs, _, start, _ = plain.step(got)
        np.testing.assert_array_equal(start, dones)
        resets += int(dones.sum())
    assert resets >= 4
    # one env at a time, as the measurements drive it: env 0's action (to float32 rounding:
    # torch's matrix product of one row rounds differently from that of two)
    single = RollerRacerVecEnv(1, seed=5, max_episode_steps=25, reset_noise_scale=0.1)
    o1, s1 = single.reset()[0], None
    o2 = env().reset()
    a2, s2 = policy.predict(o2, episode_start=np.ones(2, dtype=bool))
    a1, s1 = policy.predict(o1, state=s1, episode_start=np.array([True]))
    assert a1.shape == (1,) and s1.shape == (1, 18)
    np.testing.assert_allclose(a1[0], a2[0, 0], rtol=1e-5)
    with pytest.raises(ValueError, match=r"the VecNormalize statistics are of .* \(6,\)"):
        policy.predict(np.zeros(4, np.float32))
    with pytest.raises(ValueError, match="observations of size 18, not a stack of frames of 4"):
        NormalizedPolicy(policy.model, None).predict(np.zeros(4, np.float32))
    with pytest.raises(ValueError, match=r"state must be the stack of 3 frames of 2 env\(s\)"):
        policy.predict(o2, state=np.zeros((2, 6), np.float32))


BENCHMARK = ROOT / "training" / "benchmark"


def benchmark_agents() -> list[tuple[Path, Path]]:
    """The committed agents that are a benchmark run's best model, with that run's result
    file: the run of the agent's algorithm's own entry with the agent's seed, trained with
    the agent's hyper-parameters (the export keeps the run's config)."""
    found = []
    for agent in committed_agents():
        a = agents.locate(agent)
        result = BENCHMARK / a.cfg["algo"] / f"seed_{a.cfg['seed']}.json"
        if agent.parent.name == a.cfg["algo"] and result.exists():
            if json.loads(result.read_text())["hyperparams"] == a.cfg["hyperparams"]:
                found.append((agent, result))
    return found


@pytest.mark.parametrize(
    ("agent", "result"), benchmark_agents(), ids=lambda p: str(p.relative_to(ROOT))
)
def test_a_committed_benchmark_record_is_what_its_best_model_does(agent, result):
    """The benchmark's result files are records of runs whose models are not committed,
    but the committed agents of five algorithms are such runs' best models (the PPO agent
    was trained before ppo.yaml took its current form, and no committed run holds it). Each
    is driven again as the benchmark measured it (``SteadySpeedEval``: one env reset with
    the run's evaluation seed, the deterministic policy, the steady speed over the last 60
    s of 200 s) and must give the recorded best speed and score. Where the two differ by
    more than 1e-6, the recorded figure must lie within the spread that rounding-level
    observation noise (1e-6, relative) makes over four runs: a wandering gait's speed
    depends on the last bits of the policy's float32 outputs, which differ between CPUs."""
    rec = json.loads(result.read_text())
    a = agents.locate(agent)
    if a.cfg["algo"] in ("tqc", "crossq", "ppo_lstm"):
        need("sb3_contrib")
    env_kwargs = agents.measured_env_kwargs(a.cfg)
    vecnormalize = str(a.vecnormalize) if a.vecnormalize else None
    policy = load_policy(str(a.model), vecnormalize, a.cfg["algo"], env_kwargs)
    seconds, tail = float(a.cfg["eval"]["seconds"]), float(a.cfg["eval"]["tail"])
    assert (seconds, tail) == (200.0, 60.0)

    def measure(p) -> float:
        return analysis.tail_speed(analysis.rollout(p, seconds, env_kwargs, rec["eval_seed"]), tail)

    speed = measure(policy)
    assert rec["best_score"] == pytest.approx(rec["best_steady_speed"] / rec["bound"], rel=1e-12)
    if speed == pytest.approx(rec["best_steady_speed"], rel=1e-6):
        return
    rng = np.random.default_rng(0)

    class Noisy:
        def predict(self, obs, **kw):
            noise = (1 + 1e-6 * rng.standard_normal(np.shape(obs))).astype(np.float32)
            return policy.predict(obs * noise, **kw)

    runs = [speed] + [measure(Noisy()) for _ in range(4)]
    assert 0.99 * min(runs) <= rec["best_steady_speed"] <= 1.01 * max(runs), (rec, runs)


def test_five_algorithms_have_a_committed_benchmark_record_to_check():
    assert sorted(a.parent.name for a, _ in benchmark_agents()) == [
        "a2c",
        "crossq",
        "sac",
        "td3",
        "tqc",
    ]


def test_a_config_trains_on_the_task_it_names(tmp_path):
    """``env_id`` picks the registered task: its keywords (here a vehicle drawn at every
    reset) under the config's own ``env`` table, its episode length unless the config sets
    one; the run records the task. An unknown id is refused naming the key."""
    from roller_racer.lab.cli import UserError
    from roller_racer.lab.train import Args, load_config

    cfg = tmp_path / "random.yaml"
    cfg.write_text(
        "algo: ppo\nenv_id: RollerRacerRandom-v0\ntotal_timesteps: 512\nnum_envs: 2\n"
        "max_episode_steps: 100\nenv:\n  heading_tau: 20.0\n"
        "hyperparams:\n  n_steps: 128\n  batch_size: 64\n"
        "eval:\n  every: 100000\n  seconds: 10\n  tail: 5\n"
    )
    run = run_script(
        "train",
        ["--config", str(cfg), "--runs-dir", str(tmp_path), "--run-name", "r", "--no-progress-bar"],
    )
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["env"] == "RollerRacerRandom-v0"
    assert metrics["env_kwargs"] == {"heading_tau": 20.0}
    # the environment it trained in: the task's keywords under the config's
    from roller_racer.lab import agents

    loaded = load_config(Args(config=str(cfg)))
    assert agents.env_id_of(loaded) == "RollerRacerRandom-v0"
    assert agents.episode_steps_of(loaded) == 100
    assert agents.episode_steps_of({"env_id": "RollerRacerRandom-v0"}) == 15000
    venv = RollerRacerVecEnv(2, seed=0, env_id="RollerRacerRandom-v0", heading_tau=20.0)
    assert venv.env_kwargs["domain_randomization"] == 0.1 and venv.env_kwargs["heading_tau"] == 20.0
    bad = tmp_path / "bad.yaml"
    bad.write_text("algo: ppo\nenv_id: RollerRacer-v9\ntotal_timesteps: 10\nnum_envs: 1\n")
    with pytest.raises(UserError, match="env_id must be one of .*RollerRacer-v9"):
        load_config(Args(config=str(bad)))


def test_an_agent_of_another_task_is_exported_under_its_own_id(tmp_path):
    """The zoo layout of an agent trained on RollerRacerRandom-v0 names that task (its model,
    statistics folder and args.yml, as rl-zoo3 names them), reads back as the same agent,
    and a folder whose config names another task than its zoo files is refused saying so."""
    from roller_racer.lab import agents
    from roller_racer.lab.cli import UserError

    run = run_script(
        "train",
        [
            "--total-timesteps",
            "256",
            "--num-envs",
            "2",
            "--runs-dir",
            str(tmp_path),
            "--run-name",
            "r",
            "--no-progress-bar",
            "--set",
            "env_id=RollerRacerRandom-v0,hyperparams.n_steps=128,hyperparams.batch_size=64,"
            "eval.every=100000,eval.seconds=10,eval.tail=5",
        ],
    )
    dest = tmp_path / "agents" / "ppo" / "RollerRacerRandom-v0_1"
    agents.export(dest, agents.locate(run), {"note": "test"})
    assert (dest / "RollerRacerRandom-v0.zip").is_file()
    assert (dest / "RollerRacerRandom-v0" / "vecnormalize.pkl").is_file()
    assert not (dest / "RollerRacer-v0.zip").exists()
    args = yaml.safe_load((dest / "RollerRacerRandom-v0" / "args.yml").read_text())
    assert args["env"] == "RollerRacerRandom-v0" and args["algo"] == "ppo"
    back = agents.locate(dest)
    assert back.layout == "zoo" and agents.env_id_of(back.cfg) == "RollerRacerRandom-v0"
    assert back.model.read_bytes() == (run / "best_model.zip").read_bytes()
    # without this project's config.yaml, the zoo's files name the task
    (dest / "config.yaml").rename(tmp_path / "config.yaml")
    assert agents.env_id_of(agents.locate(dest).cfg) == "RollerRacerRandom-v0"
    cfg = yaml.safe_load((tmp_path / "config.yaml").read_text())
    (dest / "config.yaml").write_text(yaml.safe_dump(cfg | {"env_id": "RollerRacer-v0"}))
    with pytest.raises(UserError, match="trains on RollerRacer-v0, but its zoo files are"):
        agents.locate(dest)
