"""The JAX backend (``roller-racer train --backend sbx``: SBX's algorithms on the native VecEnv)."""

from __future__ import annotations

import importlib
import json
import math
import pickle
from pathlib import Path

import numpy as np
import pytest
import yaml

from extras import need

need("stable_baselines3")
sbx = need("sbx")

from roller_racer import tasks  # noqa: E402
from roller_racer.lab import agents, benchmark  # noqa: E402
from roller_racer.lab.cli import UserError  # noqa: E402
from roller_racer.lab.train import Args, _check_config, load_config  # noqa: E402
from roller_racer.sb3 import RollerRacerVecEnv, algorithm_class  # noqa: E402

# what each algorithm's config needs to train on SBX (no gSDE, no PyTorch policy class), and
# a budget in which the off-policy ones train: 2 envs, updates from 512 steps on
SBX_SETS = {
    "ppo": "hyperparams.use_sde=false",
    "ppo-gsde": "",  # the default config: gSDE, which the sbx backend ports to SBX's PPO
    "ppo-gsde-joint": "grad_clip=joint",  # and SB3's gradient clipping
    "sac": "hyperparams.learning_starts=512",
    "td3": "hyperparams.learning_starts=512",
    "tqc": "hyperparams.learning_starts=512",
    # crossq.yaml's own: its mirror actor (ported to SBX: roller_racer.jax_policies), raw obs
    "crossq": "hyperparams.learning_starts=512",
}
STEPS, ENVS = 2048, 2


def train(tmp_path: Path, case: str, backend: str, name: str = "short") -> Path:
    algo = case.split("-")[0]
    argv = ["--algo", algo, "--backend", backend, "--total-timesteps", str(STEPS)]
    argv += ["--num-envs", str(ENVS), "--set", SBX_SETS[case], "--runs-dir", str(tmp_path)]
    argv += ["--run-name", name, "--no-progress-bar"]
    return importlib.import_module("roller_racer.lab.train").main(argv)


def gradient_steps(cfg: dict) -> int:
    """The gradient steps of a run of ``cfg``, counted from the loop SB3 and SBX share: an
    off-policy algorithm collects ``train_freq`` steps of every env, then (once past
    ``learning_starts`` env steps) takes ``gradient_steps``; PPO collects ``n_steps`` of
    every env, then takes ``n_epochs`` passes over the rollout in minibatches."""
    h = cfg["hyperparams"]
    n = cfg["num_envs"]
    if cfg["algo"] == "ppo":
        rollout = h["n_steps"] * n
        return math.ceil(STEPS / rollout) * h["n_epochs"] * math.ceil(rollout / h["batch_size"])
    per_round = h["train_freq"] * n
    rounds = math.ceil(STEPS / per_round)
    trained = sum(1 for k in range(1, rounds + 1) if k * per_round > h["learning_starts"])
    return trained * h["gradient_steps"]


@pytest.mark.parametrize("case", list(SBX_SETS))
def test_each_sbx_algorithm_trains_a_run_that_loads_and_drives(tmp_path, case):
    algo = case.split("-")[0]
    if algo in ("tqc", "crossq"):
        need("sb3_contrib")  # (the SB3 side of the benchmark's pairs; SBX has its own)
    run = train(tmp_path, case, "sbx")
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    metrics = json.loads((run / "metrics.json").read_text())
    assert cfg["backend"] == metrics["backend"] == "sbx"
    assert metrics["timing"]["gradient_steps"] == gradient_steps(cfg) > 0
    model = algorithm_class(algo, "sbx").load(run / "model.zip")
    assert type(model).__module__.startswith("sbx.")
    gsde = type(model.policy).__name__ == "GsdePPOPolicy"
    mirror = type(model.policy).__name__ == "MirrorCrossQPolicy"  # crossq.yaml's, on JAX
    assert mirror == (algo == "crossq") and type(model.policy).__module__.startswith(
        "roller_racer.jax_policies" if mirror or gsde else "sbx."
    )
    assert gsde == bool(cfg["hyperparams"].get("use_sde")) == case.startswith("ppo-gsde")
    assert model.num_timesteps == metrics["total_timesteps"] >= STEPS
    if algo != "ppo":  # n-step returns: SB3's buffer, whose discounts SBX's targets read
        assert model.n_steps == 16 and type(model.replay_buffer).__name__ == "NStepReplayBuffer"
    # the run's agent, as compare and robustness load it, acts as the model does on
    # observations normalised by the formula of VecNormalize, typed in here
    loaded = agents.load(run, "final")
    with open(run / "vecnormalize.pkl", "rb") as f:
        vn = pickle.load(f)
    venv = RollerRacerVecEnv(3, seed=5)
    obs = [venv.reset()]
    rng = np.random.default_rng(1)
    for _ in range(20):
        obs.append(venv.step(rng.uniform(-1, 1, (3, 1)).astype(np.float32))[0])
    batch = np.concatenate(obs)
    if cfg["normalize"]["norm_obs"]:
        mean, var = vn.obs_rms.mean, vn.obs_rms.var
        normed = np.clip((batch - mean) / np.sqrt(var + 1e-8), -10.0, 10.0).astype(np.float32)
    else:
        normed = batch
    expected = model.predict(normed, deterministic=True)[0]
    np.testing.assert_allclose(loaded.policy.predict(batch)[0], expected, rtol=1e-6, atol=1e-6)
    # one observation at a time, as the evaluations drive it
    one = loaded.policy.predict(batch[0])[0]
    assert one.shape == (1,) and np.allclose(one, expected[0], rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_the_learner_timer_counts_the_gradient_steps_of_sb3_too(tmp_path, algo):
    run = train(tmp_path, algo, "sb3")
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    timing = json.loads((run / "metrics.json").read_text())["timing"]
    assert cfg["backend"] == "sb3" and timing["gradient_steps"] == gradient_steps(cfg)
    assert (
        0
        < timing["learner_seconds"]
        < json.loads((run / "metrics.json").read_text())["train_seconds"]
    )


def config(algo: str, backend: str, sets: str | None = None) -> dict:
    return load_config(Args(algo=algo, backend=backend, set=sets))


@pytest.mark.parametrize(
    ("algo", "sets", "message"),
    [
        ("tqc", "hyperparams.use_sde=true", "hyperparams.use_sde: SBX's tqc has no gSDE"),
        ("ppo", "policy_kwargs.use_expln=true", "use_expln: the gSDE port has SB3's default"),
        ("sac", "hyperparams.use_sde=true", "hyperparams.use_sde: SBX's sac has no gSDE"),
        (
            "ppo",
            "policy=roller_racer.policies.MirrorActorCriticPolicy",
            "policy roller_racer.policies.MirrorActorCriticPolicy: a PyTorch policy class",
        ),
        ("a2c", None, "a2c has no SBX counterpart: the sbx backend trains ppo, sac, td3"),
        ("ppo_lstm", None, "ppo_lstm has no SBX counterpart"),
    ],
)
def test_what_sbx_lacks_is_a_one_line_error_of_the_config_check(algo, sets, message):
    cfg = config(algo, "sbx", sets)
    with pytest.raises(UserError) as e:
        _check_config(cfg)
    assert message in str(e.value) and "\n" not in str(e.value)
    if algo in ("tqc", "crossq", "ppo_lstm"):
        need("sb3_contrib")
    _check_config(config(algo, "sb3", sets))  # on SB3 the same config is sound


def test_a_backend_that_is_not_one_is_refused_where_it_is_given(tmp_path):
    with pytest.raises(UserError, match="--backend must be one of sb3, sbx, got 'jax'"):
        load_config(Args(algo="sac", backend="jax"))
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump({"algo": "sac", "backend": "torch"}))
    with pytest.raises(UserError, match="backend must be one of sb3, sbx, got 'torch'"):
        load_config(Args(config=str(path)))
    with pytest.raises(ValueError, match="backend must be one of sb3, sbx, got 'tf'"):
        algorithm_class("sac", "tf")
    # the config's backend, unless the flag names another; sb3 where neither does
    path.write_text(
        yaml.safe_dump({"algo": "sac", "backend": "sbx", "total_timesteps": 8, "num_envs": 1})
    )
    assert load_config(Args(config=str(path)))["backend"] == "sbx"
    assert load_config(Args(config=str(path), backend="sb3"))["backend"] == "sb3"
    assert load_config(Args(algo="sac"))["backend"] == "sb3"
    # rl-zoo3's files train SB3's classes: an sbx config has none
    with pytest.raises(UserError, match="backend sbx: rl-zoo3's files here train with SB3"):
        agents.zoo_file(config("sac", "sbx"), "sac.yaml")


def dense_layers(params) -> dict:
    """A flax parameter tree's dense layers: {path: (kernel, bias)}."""
    out = {}

    def walk(node, path):
        if "kernel" in node:
            out[path] = (np.asarray(node["kernel"]), np.asarray(node["bias"]))
            return
        for k, v in node.items():
            if hasattr(v, "items"):
                walk(v, (*path, k))

    walk(params, ())
    return out


@pytest.mark.parametrize("algo", ["td3", "sac", "crossq"])
def test_init_torch_draws_each_dense_layer_as_torchs_linear_does(tmp_path, algo):
    """``init: torch``: every dense layer of the actor and the critics uniform within
    +-1/sqrt(fan_in), which is how torch's own nn.Linear draws (measured here from torch),
    and the targets a copy; the fan-ins from the spaces and net_arch, not from the model."""
    import torch as th
    from flax.training.train_state import TrainState

    from roller_racer.lab.train import make_model

    sets = SBX_SETS[algo] + ",init=torch"
    cfg = load_config(Args(algo=algo, backend="sbx", num_envs=ENVS, set=sets))
    cfg["policy_kwargs"]["net_arch"] = [64, 64]
    _check_config(cfg)
    venv = RollerRacerVecEnv(ENVS, action_mode="velocity")
    model = make_model(cfg, venv, tmp_path, seed=3)
    n_obs, n_act = venv.observation_space.shape[0], venv.action_space.shape[0]
    torch_bound = {}
    for fan_in in (n_obs, n_obs + n_act, 64):  # torch's own draw of a layer of each fan-in
        th.manual_seed(0)
        w = th.nn.Linear(fan_in, 4096).weight.detach().numpy()
        torch_bound[fan_in] = (np.abs(w).max(), w.std())
    states = {k: v for k, v in vars(model.policy).items() if isinstance(v, TrainState)}
    assert {"actor_state", "qf_state"} <= set(states)
    seen = set()
    for name, state in states.items():
        layers = dense_layers(state.params)
        assert layers, name
        for path, (kernel, bias) in layers.items():
            fan_in = kernel.shape[-2]
            assert fan_in in torch_bound, (name, path, kernel.shape)
            seen.add(fan_in)
            top, std = torch_bound[fan_in]
            b = 1 / math.sqrt(fan_in)
            assert top <= b and top > 0.99 * b  # torch's bound is 1/sqrt(fan_in)
            assert np.abs(kernel).max() <= b and np.abs(bias).max() <= b, (name, path)
            if kernel.size >= 4096:  # a uniform's spread, as torch's: b / sqrt(3)
                assert abs(kernel.std() - std) < 0.03 * std, (name, path)
                assert abs(kernel.std() - b / math.sqrt(3)) < 0.03 * b, (name, path)
            assert np.abs(bias).max() > 0.5 * b  # drawn, not flax's zeros
        if hasattr(state, "target_params"):
            flat = zip(
                dense_layers(state.params).values(),
                dense_layers(state.target_params).values(),
                strict=True,
            )
            for (k, b_), (tk, tb) in flat:
                np.testing.assert_array_equal(k, tk)
                np.testing.assert_array_equal(b_, tb)
    assert seen == {n_obs, n_obs + n_act, 64}  # the actor's input, the critics', the hidden
    if algo == "crossq":  # BatchRenorm's scales start at one, as flax drew them
        flat = str(jax_paths(states["qf_state"].params))
        assert "BatchRenorm" in flat
    before = dense_layers(model.policy.actor_state.params)
    model.learn(1024)  # the optimiser states still fit: it trains
    after = dense_layers(model.policy.actor_state.params)
    assert model._n_updates > 0
    assert any(not np.array_equal(before[p][0], after[p][0]) for p in before)


def jax_paths(tree) -> list:
    import jax

    return [p for p, _ in jax.tree_util.tree_flatten_with_path(tree)[0]]


@pytest.mark.parametrize(
    ("algo", "backend", "sets", "message"),
    [
        ("sac", "sb3", "init=torch", "init torch: an option of the sbx backend"),
        ("ppo", "sbx", "hyperparams.use_sde=false,init=torch", "policy_kwargs.ortho_init: true"),
        ("sac", "sbx", "grad_clip=joint", "grad_clip joint: an option of the sbx backend's PPO"),
        ("ppo", "sb3", "grad_clip=joint", "grad_clip joint: an option of the sbx backend's PPO"),
        (
            "sac",
            "sbx",
            "policy=roller_racer.policies.MirrorCrossQPolicy",
            "policy roller_racer.policies.MirrorCrossQPolicy: a policy for crossq, not sac",
        ),
    ],
)
def test_the_sbx_settings_are_refused_where_they_mean_nothing(algo, backend, sets, message):
    with pytest.raises(UserError, match=message):
        _check_config(config(algo, backend, sets))
    with pytest.raises(UserError, match="init must be one of flax, torch, got 'kaiming'"):
        config("sac", "sbx", "init=kaiming")
    with pytest.raises(UserError, match="grad_clip must be one of separate, joint, got 'both'"):
        config("ppo", "sbx", "grad_clip=both")


def test_a_warm_jax_cache_trains_the_same_model_as_a_cold_one(tmp_path):
    """``jax_cache``: the first run fills the cache (none at its start), the second starts
    with entries in it; both train the same weights (the cache holds the compiled
    programs, not results). Each run is its own process, as JAX's cache is set once per
    process; XDG_CACHE_HOME points it into the test's folder."""
    import os
    import subprocess
    import sys

    exe = Path(sys.executable).parent / "roller-racer"
    env = dict(os.environ, XDG_CACHE_HOME=str(tmp_path / "cache"))
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    runs = []
    for name in ("cold", "warm"):
        argv = [str(exe), "train", "--algo", "sac", "--backend", "sbx", "--total-timesteps"]
        argv += [str(STEPS), "--num-envs", str(ENVS), "--set", SBX_SETS["sac"] + ",jax_cache=true"]
        argv += ["--runs-dir", str(tmp_path), "--run-name", name, "--no-progress-bar"]
        r = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
        runs.append(json.loads((tmp_path / name / "metrics.json").read_text())["timing"])
    folder = tmp_path / "cache" / "roller-racer" / "jax"
    assert runs[0]["jax_cache_entries_at_start"] == 0
    assert 0 < runs[1]["jax_cache_entries_at_start"] <= len(list(folder.iterdir()))
    obs = np.random.default_rng(2).normal(size=(64, 6)).astype(np.float32)
    cold, warm = (
        algorithm_class("sac", "sbx").load(tmp_path / name / "model.zip")
        for name in ("cold", "warm")
    )
    np.testing.assert_array_equal(
        cold.policy.predict(obs, deterministic=True)[0],
        warm.policy.predict(obs, deterministic=True)[0],
    )
    with pytest.raises(UserError, match="jax_cache: an option of the sbx backend"):
        _check_config(config("sac", "sb3", "jax_cache=true"))
    with pytest.raises(UserError, match="jax_cache must be true or false, got 'yes please'"):
        config("sac", "sbx", "jax_cache=yes please")


def test_a_model_file_is_checked_as_its_backend_saves_it(tmp_path):
    """SB3 keeps a policy's weights in policy.pth; SBX pickles its JAX parameters into data
    and writes no policy.pth. Each is checked for its own entries."""
    import zipfile

    sbx_zip, sb3_zip = tmp_path / "sbx.zip", tmp_path / "sb3.zip"
    with zipfile.ZipFile(sbx_zip, "w") as z:
        z.writestr("data", "{}")
    with zipfile.ZipFile(sb3_zip, "w") as z:
        z.writestr("data", "{}")
        z.writestr("policy.pth", b"")
    assert agents.check_model_file(sbx_zip, "sbx") == sbx_zip
    assert agents.check_model_file(sb3_zip, "sb3") == sb3_zip
    with pytest.raises(UserError, match="not a saved SB3 model"):
        agents.check_model_file(sbx_zip, "sb3")
    with zipfile.ZipFile(tmp_path / "empty.zip", "w") as z:
        z.writestr("other", "")
    with pytest.raises(UserError, match="not a saved SBX model"):
        agents.check_model_file(tmp_path / "empty.zip", "sbx")


def test_each_sbx_entry_of_the_nominal_grid_passes_the_check():
    """Every ``backend=sbx`` entry of RollerRacer-v1's grid loads, builds and trains on the
    task as registered (the pairing with its SB3 entry: test_benchmark)."""
    grid = tasks.get("RollerRacer-v1").grid
    sbx = [e for e, entry in grid.items() if "backend=sbx" in entry.overrides]
    assert sorted(sbx) == sorted(f"{a}-sbx" for a in ("ppo", "sac", "td3", "tqc", "crossq"))
    assert {benchmark.entry_config("RollerRacer-v1", e, 0)["backend"] for e in sbx} == {"sbx"}
    benchmark.check_entries("RollerRacer-v1", sbx, None)


def test_a_grid_of_an_sbx_entry_runs_its_runs_afresh_and_records_the_backend(tmp_path):
    """JAX does not survive a fork, and the grid's check of an SBX entry starts it in the
    driver: the runs are spawned processes (which register the record they are given).
    Their result files name the backend and carry the run's timing."""
    from dataclasses import replace

    from small_tasks import small_nominal

    entry = tasks.get("RollerRacer-v1").grid["sac-sbx"]
    small_id = "RollerRacerSbxSmall-v0"
    sets = f"total_timesteps={STEPS},num_envs={ENVS},eval.seconds=4,eval.tail=2,"
    sets += "hyperparams.learning_starts=512"
    grid = {"sac-sbx": replace(entry, every=1024, overrides="backend=sbx," + sets)}
    small = small_nominal(small_id, grid)
    tasks.register(small)
    try:
        results = tmp_path / "results"
        argv = ["--task", small_id, "--results", str(results), "--runs-dir", str(tmp_path / "runs")]
        benchmark.main([*argv, "--report", str(tmp_path / "bench.md")])
        r = json.loads((results / "sac-sbx" / "seed_0.json").read_text())
        want = (small_id, "sbx", "sac-sbx", STEPS)
        assert (r["env"], r["backend"], r["entry"], r["budget"]) == want
        assert [e["timesteps"] for e in r["evaluations"]] == [1024, 2048]
        cfg = benchmark.entry_config(small_id, "sac-sbx", 0)
        assert r["timing"]["gradient_steps"] == gradient_steps(cfg)
        assert len(r["scores"]) == 2  # the held-out episodes, driven by the SBX agent
    finally:
        tasks.unregister(small_id)
