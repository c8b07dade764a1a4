"""rl-zoo3: the hyper-parameter files, the native VecEnv hook (``roller_racer.lab.zoo``), the
committed agents in the zoo's layout. Needs the ``zoo`` extra."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

from extras import need  # noqa: E402, I001

rl_zoo3 = need("rl_zoo3")

import torch  # noqa: E402
from rl_zoo3.exp_manager import ExperimentManager  # noqa: E402
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor  # noqa: E402

import roller_racer  # noqa: E402, F401
from roller_racer.lab import agents, zoo  # noqa: E402, F401  (the import sets the zoo's hook)
from roller_racer.sb3 import RollerRacerVecEnv, load_policy, native_vec_env  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
HYPERPARAMS = ROOT / "training" / "hyperparams"
AGENTS = ROOT / "training" / "agents"
CONFIGS = Path(agents.CONFIGS)


@pytest.mark.parametrize("config", sorted(CONFIGS.glob("*.yaml")), ids=lambda p: p.stem)
def test_each_config_has_its_zoo_file_and_they_agree(config):
    cfg = yaml.safe_load(config.read_text())
    path = HYPERPARAMS / f"{config.stem}.yml"
    assert path.is_file(), f"no zoo file for {config.name}: roller-racer zoo-config --out {path}"
    entry = yaml.safe_load(path.read_text())[agents.ENV_ID]
    # an independent reading of the two formats, key by key
    assert entry["n_timesteps"] == cfg["total_timesteps"]
    assert entry["n_envs"] == cfg["num_envs"]
    assert entry["env_kwargs"]["max_episode_steps"] == cfg["max_episode_steps"]
    for k, v in (cfg.get("env") or {}).items():
        assert entry["env_kwargs"].get(k) == v
    assert entry["normalize"] == cfg["normalize"]
    assert entry["policy_kwargs"] == cfg["policy_kwargs"]
    assert entry["policy"] == cfg.get("policy", "MlpPolicy")
    for k, v in cfg["hyperparams"].items():
        if k == "action_noise_sigma":  # TD3's Gaussian noise, in the zoo's two keys
            assert (entry["noise_type"], entry["noise_std"]) == ("normal", v)
        else:
            assert entry[k] == v, k
    ev = entry["callback"][0][agents.EVAL_CALLBACK]
    assert ev == {k: cfg["eval"][k] for k in ("every", "seconds", "tail")}
    assert path.read_text() == agents.zoo_file(cfg, f"roller_racer/configs/{config.name}")


def test_native_vec_env_steps_as_the_zoos_dummy_vec_env(tmp_path):
    n, horizon = 3, 40
    kw = {"max_episode_steps": horizon, "ctrl_cost_weight": 0.5, "reset_noise_scale": 0.05}
    spec = gym.spec("RollerRacer-v0")

    def build(cls, d):
        return make_vec_env(
            lambda **k: spec.make(**k),
            n_envs=n,
            seed=7,
            env_kwargs=kw,
            monitor_dir=str(d),
            vec_env_cls=cls,
        )

    native, dummy = build(native_vec_env, tmp_path / "a"), build(DummyVecEnv, tmp_path / "b")
    assert isinstance(native, VecMonitor) and isinstance(native.venv, RollerRacerVecEnv)
    assert native.venv.max_episode_steps == horizon
    assert native.get_attr("spec")[0].kwargs["ctrl_cost_weight"] == 0.5
    np.testing.assert_array_equal(native.reset(), dummy.reset())
    rng = np.random.default_rng(0)
    episodes = 0
    for _ in range(3 * horizon + 5):
        a = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        o1, r1, d1, i1 = native.step(a)
        o2, r2, d2, i2 = dummy.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)
        for x, y in zip(i1, i2, strict=True):
            assert x.get("TimeLimit.truncated", False) == y.get("TimeLimit.truncated", False)
            if "terminal_observation" in y:
                np.testing.assert_array_equal(x["terminal_observation"], y["terminal_observation"])
                assert x["episode"]["r"] == pytest.approx(y["episode"]["r"], rel=1e-6)
                assert x["episode"]["l"] == y["episode"]["l"] == horizon
                episodes += 1
    assert episodes == 3 * n
    native.close()
    dummy.close()
    # the zoo's monitor statistics: the same episodes in the monitor files
    rows = {}
    for d in ("a", "b"):
        rows[d] = sorted(
            (round(float(r["r"]), 4), int(r["l"]))
            for f in sorted((tmp_path / d).glob("*.monitor.csv"))
            for r in csv.DictReader(line for line in f.open() if not line.startswith("#"))
        )
    assert len(rows["a"]) == 3 * n and rows["a"] == rows["b"]
    assert [p.name for p in (tmp_path / "a").glob("*.monitor.csv")] == ["0.monitor.csv"]


def test_importing_roller_racer_zoo_sets_the_zoos_vec_env_hook():
    assert ExperimentManager.default_vec_env_cls is native_vec_env


def test_native_vec_env_refuses_per_env_wrappers_and_passes_other_envs_on(tmp_path):
    spec = gym.spec("RollerRacer-v0")
    with pytest.raises(ValueError, match="ClipAction"):
        make_vec_env(
            lambda **k: spec.make(**k),
            n_envs=2,
            wrapper_class=gym.wrappers.ClipAction,
            vec_env_cls=native_vec_env,
        )
    other = make_vec_env("CartPole-v1", n_envs=2, vec_env_cls=native_vec_env)
    assert isinstance(other, DummyVecEnv)
    other.close()


def run_zoo_train(
    folder: Path, seed: int, native: bool, monkeypatch, hyperparams: tuple[str, ...] = ()
) -> Path:
    """rl_zoo3.train in this process (its flags in sys.argv), as the command line runs it;
    ``hyperparams``: more of the zoo's ``--hyperparams`` overrides (key:python-literal)."""
    from rl_zoo3.train import train

    argv = ["rl_zoo3.train", "--algo", "ppo", "--env", "RollerRacer-v0"]
    argv += ["--gym-packages", "roller_racer.lab.zoo" if native else "roller_racer"]
    argv += ["--conf-file", str(HYPERPARAMS / "ppo.yml"), "-n", "2048", "--seed", str(seed)]
    argv += ["--eval-freq", "-1", "--save-freq", "-1", "-f", str(folder), "--num-threads", "1"]
    argv += ["--hyperparams", "n_envs:2", *hyperparams, "--log-interval", "-2"]
    with monkeypatch.context() as m:
        m.setattr(sys, "argv", argv)
        m.setattr(
            ExperimentManager,
            "default_vec_env_cls",
            staticmethod(native_vec_env) if native else None,
        )
        train()
    (run,) = (folder / "ppo").iterdir()
    return run


def weights(path: Path) -> dict[str, torch.Tensor]:
    return PPO.load(path, device="cpu").policy.state_dict()


def test_the_zoo_trains_the_same_weights_as_roller_racer_train(tmp_path, monkeypatch):
    from roller_racer.lab import train

    ours = train.main(
        [
            "--algo",
            "ppo",
            "--total-timesteps",
            "2048",
            "--num-envs",
            "2",
            "--seed",
            "3",
            "--runs-dir",
            str(tmp_path),
            "--run-name",
            "ours",
            "--no-progress-bar",
        ]
    )
    ref = weights(ours / "model.zip")
    init = PPO("MlpPolicy", RollerRacerVecEnv(2), seed=3, device="cpu").policy.state_dict()
    for native in (True, False):
        run = run_zoo_train(tmp_path / f"zoo-{native}", 3, native, monkeypatch)
        w = weights(run / "RollerRacer-v0.zip")
        assert all(torch.equal(w[k], ref[k]) for k in ref), f"native={native}"
        # the VecNormalize statistics too
        a = agents.locate(run, "final")
        pa = load_policy(str(a.model), str(a.vecnormalize), "ppo")
        pb = load_policy(str(ours / "model.zip"), str(ours / "vecnormalize.pkl"), "ppo")
        np.testing.assert_array_equal(pa.vecnormalize.obs_rms.mean, pb.vecnormalize.obs_rms.mean)
        # the comparison can fail: training moved the weights, and another seed differs
        assert not all(torch.equal(init[k], ref[k]) for k in ref)
    other = weights(run_zoo_train(tmp_path / "seed4", 4, True, monkeypatch) / "RollerRacer-v0.zip")
    assert not all(torch.equal(other[k], ref[k]) for k in ref)
    # compare reads the zoo's run folder: its algorithm and env keywords
    cfg = agents.locate(tmp_path / "zoo-True" / "ppo" / "RollerRacer-v0_1").cfg
    assert cfg["algo"] == "ppo" and cfg["env"] == {"action_mode": "velocity"}
    assert cfg["max_episode_steps"] == 5000


def test_a_linear_schedule_trains_as_the_zoos_lin_schedule(tmp_path, monkeypatch):
    """``lin_<initial>`` in a config (``--set``) is the zoo's own notation: our run and the
    zoo's, which builds its schedules itself (``SimpleLinearSchedule``), train the same
    weights; and the schedule changes them (against the constant rates)."""
    from roller_racer.lab import train

    def ours(name: str, overrides: str | None) -> dict[str, torch.Tensor]:
        argv = ["--algo", "ppo", "--total-timesteps", "2048", "--num-envs", "2", "--seed", "3"]
        argv += ["--runs-dir", str(tmp_path), "--run-name", name, "--no-progress-bar"]
        run = train.main(argv + (["--set", overrides] if overrides else []))
        return weights(run / "model.zip")

    sched = ours("lin", "hyperparams.learning_rate=lin_1e-3,hyperparams.clip_range=lin_0.3")
    zoo_hp = ("learning_rate:'lin_1e-3'", "clip_range:'lin_0.3'")
    run = run_zoo_train(tmp_path / "zoo-lin", 3, True, monkeypatch, zoo_hp)
    w = weights(run / "RollerRacer-v0.zip")
    assert all(torch.equal(w[k], sched[k]) for k in sched)
    const = ours("const", None)
    assert not all(torch.equal(const[k], sched[k]) for k in sched)


def test_the_zoo_trains_the_mirror_policy_as_roller_racer_train(tmp_path, monkeypatch):
    """``policy: roller_racer.policies.MirrorActorCriticPolicy`` (the zoo file's form, which
    the zoo imports itself) with raw observations: the same weights as our run, and they are
    not those of SB3's MlpPolicy."""
    from roller_racer.lab import train
    from roller_racer.policies import MirrorActorCriticPolicy

    argv = ["--algo", "ppo", "--total-timesteps", "2048", "--num-envs", "2", "--seed", "3"]
    argv += ["--runs-dir", str(tmp_path), "--run-name", "ours", "--no-progress-bar"]
    policy = "roller_racer.policies.MirrorActorCriticPolicy"
    ours = train.main(argv + ["--set", f"policy={policy},normalize.norm_obs=false"])
    cfg = yaml.safe_load((ours / "config.yaml").read_text())
    assert agents.zoo_hyperparams(cfg)["policy"] == policy
    ref = PPO.load(ours / "model.zip", device="cpu")
    assert type(ref.policy) is MirrorActorCriticPolicy
    zoo_hp = (f"policy:'{policy}'", "normalize:dict(norm_obs=False,norm_reward=True)")
    run = run_zoo_train(tmp_path / "zoo-mirror", 3, True, monkeypatch, zoo_hp)
    model = PPO.load(run / "RollerRacer-v0.zip", device="cpu")
    assert type(model.policy) is MirrorActorCriticPolicy
    w, r = model.policy.state_dict(), ref.policy.state_dict()
    assert set(w) == set(r) and all(torch.equal(w[k], r[k]) for k in r)
    plain = weights(
        run_zoo_train(tmp_path / "zoo-plain", 3, True, monkeypatch) / "RollerRacer-v0.zip"
    )
    assert set(plain) != set(r)  # the mirror wraps the MLP: other parameter names


def test_the_command_line_zoo_uses_the_native_vec_env(tmp_path):
    """``python -m rl_zoo3.train --gym-packages roller_racer.lab.zoo``: the hook is set by the
    import the zoo does; the run's monitor file is the VecMonitor's single one."""
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "RollerRacer-v0"]
    cmd += ["--gym-packages", "roller_racer.lab.zoo", "--conf-file", str(HYPERPARAMS / "ppo.yml")]
    cmd += ["-n", "1024", "--eval-freq", "-1", "--save-freq", "-1", "-f", str(tmp_path)]
    cmd += ["--hyperparams", "n_envs:4", "--env-kwargs", "max_episode_steps:100"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    run = tmp_path / "ppo" / "RollerRacer-v0_1"
    assert sorted(p.name for p in run.glob("*.monitor.csv")) == ["0.monitor.csv"]
    lines = [x for x in (run / "0.monitor.csv").read_text().splitlines()[2:] if x]
    # PPO collects whole rollouts of n_steps per env until 1024 steps are done: each of the 4
    # envs runs rollouts * n_steps steps, whole 100-step episodes of them in the file
    n_steps = yaml.safe_load((HYPERPARAMS / "ppo.yml").read_text())[agents.ENV_ID]["n_steps"]
    per_env = -(-1024 // (4 * n_steps)) * n_steps
    assert len(lines) == 4 * (per_env // 100) and all(int(x.split(",")[1]) == 100 for x in lines)


def committed() -> list[Path]:
    return sorted(p.parent for p in AGENTS.glob("**/RollerRacer-v0_*/result.json"))


def test_committed_agents_are_in_the_zoos_layout():
    assert (AGENTS / "ppo" / "RollerRacer-v0_1" / "result.json").is_file()
    for run in committed():
        assert run.parent.name == yaml.safe_load((run / "config.yaml").read_text())["algo"]
        stats = run / "RollerRacer-v0"
        for f in ("config.yml", "args.yml", "vecnormalize.pkl"):
            assert (stats / f).is_file(), stats / f
        assert (run / "RollerRacer-v0.zip").is_file()
        a = agents.locate(run)
        assert a.layout == "zoo" and a.model == run / "RollerRacer-v0.zip"


def test_the_zoos_enjoy_and_record_video_load_the_committed_agent(tmp_path):
    enjoy = [sys.executable, "-m", "rl_zoo3.enjoy", "--algo", "ppo", "--env", "RollerRacer-v0"]
    enjoy += ["--gym-packages", "roller_racer", "-f", str(AGENTS), "-n", "300", "--no-render"]
    out = subprocess.run(enjoy, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "ppo/RollerRacer-v0_1/RollerRacer-v0.zip" in out.stdout
    video = [sys.executable, "-m", "roller_racer.lab.zoo", "record_video", "--algo", "ppo"]
    video += ["--env", "RollerRacer-v0", "-f", str(AGENTS), "-n", "50", "-o", str(tmp_path / "v")]
    out = subprocess.run(video, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    (mp4,) = (tmp_path / "v").glob("*.mp4")
    assert mp4.stat().st_size > 10_000


def test_a_per_bound_config_becomes_the_zoos_vec_env_wrapper():
    """training/configs/ppo_robust.yaml: its reward_per_bound is the zoo's vec_env_wrapper
    (read by the zoo's own get_wrapper_class), applied to the native VecEnv as the zoo applies
    it; the robustness evaluation goes to the callback."""
    from rl_zoo3.utils import get_wrapper_class

    from roller_racer.sb3 import BoundRewardScale

    cfg = yaml.safe_load((ROOT / "training" / "configs" / "ppo_robust.yaml").read_text())
    entry = agents.zoo_hyperparams(cfg)
    wrap = get_wrapper_class(entry, "vec_env_wrapper")
    spec = gym.spec(cfg["env_id"])
    venv = wrap(make_vec_env(lambda **k: spec.make(**k), n_envs=2, vec_env_cls=native_vec_env))
    assert isinstance(venv, BoundRewardScale) and venv.floor == cfg["reward_per_bound"]["floor"]
    assert isinstance(venv.unwrapped, RollerRacerVecEnv)
    ev = entry["callback"][0][agents.EVAL_CALLBACK]
    assert ev["robustness"] == cfg["eval"]["robustness"]
    venv.reset()
    assert venv.step(np.zeros((2, 1), np.float32))[1].shape == (2,)


def test_the_zoo_trains_on_the_random_task_with_its_shipped_file(tmp_path):
    """``training/hyperparams/ppo_random.yml`` is ``roller-racer zoo-config`` of
    ``training/configs/ppo_random.yaml``, keyed by its task; the zoo trains on the task
    (the native VecEnv of RollerRacerRandom-v0: a vehicle drawn at each reset)."""
    config = ROOT / "training" / "configs" / "ppo_random.yaml"
    path = HYPERPARAMS / "ppo_random.yml"
    cfg = yaml.safe_load(config.read_text())
    assert path.read_text() == agents.zoo_file(cfg, "training/configs/ppo_random.yaml")
    entry = yaml.safe_load(path.read_text())["RollerRacerRandom-v0"]
    assert entry["env_kwargs"]["max_episode_steps"] == cfg["max_episode_steps"]
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env"]
    cmd += [
        "RollerRacerRandom-v0",
        "--gym-packages",
        "roller_racer.lab.zoo",
        "--conf-file",
        str(path),
    ]
    cmd += ["-n", "512", "--eval-freq", "-1", "--save-freq", "-1", "-f", str(tmp_path)]
    cmd += ["--hyperparams", "n_envs:2", "n_steps:128", "batch_size:64", "callback:[]"]
    cmd += ["--env-kwargs", "max_episode_steps:100"]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    run = tmp_path / "ppo" / "RollerRacerRandom-v0_1"
    lines = [x for x in (run / "0.monitor.csv").read_text().splitlines()[2:] if x]
    assert len(lines) == 2 * (256 // 100)  # whole 100-step episodes of each env's 256 steps
    args = agents.read_yaml(run / "RollerRacerRandom-v0" / "args.yml", zoo=True)
    assert dict(args)["env"] == "RollerRacerRandom-v0"


def test_the_prototype_tasks_shipped_files_are_its_benchmark_entry():
    """``training/configs/ppo_prototype.yaml`` is the config of the prototype benchmark's
    ppo entry (the committed agent is its seed 0), and ``training/hyperparams/
    ppo_prototype.yml`` is ``roller-racer zoo-config`` of it, whose evaluation callback
    scores the task's own episodes."""
    from roller_racer.lab import benchmark

    config = ROOT / "training" / "configs" / "ppo_prototype.yaml"
    cfg = yaml.safe_load(config.read_text())
    path = HYPERPARAMS / "ppo_prototype.yml"
    assert path.read_text() == agents.zoo_file(cfg, "training/configs/ppo_prototype.yaml")
    entry = benchmark.entry_config("RollerRacerPrototype-v0", "ppo", 0)
    for key in ("algo", "env_id", "total_timesteps", "num_envs", "max_episode_steps"):
        assert cfg[key] == entry[key], key
    for key in ("reward_per_bound", "normalize", "policy_kwargs", "hyperparams"):
        assert cfg[key] == entry[key], key
    assert agents.env_kwargs_of(cfg) == agents.env_kwargs_of(entry)
    for key in ("every", "task", "select"):
        assert cfg["eval"][key] == entry["eval"][key], key
    shipped = yaml.safe_load(path.read_text())["RollerRacerPrototype-v0"]
    callback = shipped["callback"][0][agents.EVAL_CALLBACK]
    assert callback["task"] == {"id": "RollerRacerPrototype-v0", "episodes": 16}


@pytest.mark.parametrize(
    "algo, config",
    [("ppo", "ppo_goal"), ("sac", "sac_her_goal")],
)
def test_the_zoo_trains_on_the_goal_task_with_its_shipped_files(tmp_path, algo, config):
    """``training/hyperparams/ppo_goal.yml`` and ``sac_her_goal.yml`` are ``roller-racer
    zoo-config`` of their configs, keyed by the goal task; the zoo trains on the task's
    native VecEnv (Dict observations, the goal policy), SAC with HER's buffer (with n-step
    returns, ``roller_racer.her``, which ``roller_racer.lab.zoo`` names for the zoo)
    relabelling the dense reward; the run's model holds the goal policy, and its episodes
    are in the monitor file."""
    source = f"training/configs/{config}.yaml"
    cfg = yaml.safe_load((ROOT / source).read_text())
    path = HYPERPARAMS / f"{config}.yml"
    assert path.read_text() == agents.zoo_file(cfg, source)
    entry = yaml.safe_load(path.read_text())["RollerRacerGoal-v0"]
    assert entry["policy"] == cfg["policy"]
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", "RollerRacerGoal-v0"]
    cmd += ["--gym-packages", "roller_racer.lab.zoo", "--conf-file", str(path)]
    cmd += ["-n", "800", "--eval-freq", "-1", "--save-freq", "-1", "-f", str(tmp_path)]
    small = ["n_envs:2", "callback:[]"]
    small += ["n_steps:128", "batch_size:64"] if algo == "ppo" else ["learning_starts:300"]
    # (the zoo's --env-kwargs replace the file's: all of them, the episodes shortened)
    env = [f"{k}:{v!r}" for k, v in cfg["env"].items()]
    cmd += ["--hyperparams", *small, "--env-kwargs", "max_episode_steps:100", *env]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    run = tmp_path / algo / "RollerRacerGoal-v0_1"
    rows = list(csv.DictReader((run / "0.monitor.csv").read_text().splitlines()[1:]))
    assert len(rows) >= 2 and all(int(r["l"]) <= 100 for r in rows)  # whole episodes
    from stable_baselines3 import SAC

    from roller_racer.goal_policies import GoalFrameExtractor
    from roller_racer.sb3 import RollerRacerGoalVecEnv

    cls = PPO if algo == "ppo" else SAC
    env = RollerRacerGoalVecEnv(1, **cfg["env"])  # (HER's buffer is built with its env)
    model = cls.load(run / "RollerRacerGoal-v0.zip", env=env, device="cpu")
    assert type(model.policy).__name__ == cfg["policy"].rsplit(".", 1)[1]
    actor = model.policy if algo == "ppo" else model.policy.actor
    assert isinstance(actor.features_extractor, GoalFrameExtractor)
    if algo == "sac":  # the zoo read the file's NStepHerReplayBuffer by name
        from roller_racer.her import NStepHerReplayBuffer

        assert model.replay_buffer_class is NStepHerReplayBuffer
        assert model.replay_buffer_kwargs["n_steps"] == 16
        assert model.replay_buffer_kwargs["copy_info_dict"] is True
