"""Every committed agent runs on its task exactly as registered (issue #52, item 6).

A committed agent lives in rl-zoo3's layout under the id it was trained on,
``training/agents/[<study>/]<algo>/<id>_<n>``. Driven on ``gym.make(id)`` it must meet
exactly the env it was trained and measured in: its config's task with its config's env
keywords over it. The check here is behavioural, not a comparison of dicts: the agent drives
both envs from the same reset seed and the two trajectories (observations, rewards, infos)
must be the same to the bit. An agent whose keywords its id lacks is refused by
``tasks.check_agent`` with the keywords and the id it runs on.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import roller_racer
from roller_racer import tasks

from extras import need

ROOT = Path(__file__).resolve().parents[1]
AGENTS = ROOT / "training" / "agents"
STEPS = 100
#: the algorithms of sb3-contrib (the benchmark extra), which the floors' lane does not install
CONTRIB = {"tqc", "crossq", "ppo_lstm"}


def committed() -> list[Path]:
    """Every committed agent folder named ``<id>_<n>`` for a registered id."""
    ids = {t.id for t in tasks.all()}
    found = []
    for cfg in sorted(AGENTS.rglob("config.yaml")):
        folder = cfg.parent
        env_id, _, n = folder.name.rpartition("_")
        if env_id in ids and n.isdigit():
            found.append(folder)
    return found


def test_every_task_id_of_a_committed_agent_is_registered_and_none_is_missed():
    """The agents found are the committed ones (none left out by a folder name that is not
    a registered id): each zoo-layout folder under training/agents names a registered id."""
    ids = {t.id for t in tasks.all()}
    zips = sorted(AGENTS.rglob("RollerRacer*.zip"))
    assert zips
    for z in zips:
        if z.parent.name.rpartition("_")[0] == z.stem:
            assert z.stem in ids, z
    assert len(committed()) >= 17


def _drive(policy, env, seed: int, goal: bool):
    obs, info = env.reset(seed=seed)
    out = [(obs, info)]
    state, start = None, np.ones(1, dtype=bool)
    for _ in range(STEPS):
        o = {k: v[None] for k, v in obs.items()} if goal else obs[None]
        action, state = policy.predict(o, state=state, episode_start=start, deterministic=True)
        start[:] = False
        obs, reward, terminated, truncated, info = env.step(np.asarray(action)[0])
        out.append((obs, reward, terminated, truncated, info))
        if terminated or truncated:
            break
    return out


def _same(a, b) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _same(a[k], b[k])
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _same(x, y)
    else:
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize("folder", committed(), ids=lambda p: str(p.relative_to(AGENTS)))
def test_a_committed_agent_runs_on_its_id_exactly_as_registered(folder):
    """The agent is accepted by ``tasks.check_agent`` for its folder's id, and from reset
    seed 7 it drives ``gym.make(id)`` through the same 100 steps, to the bit, as the env
    of its config (its task's keywords with its own env keywords over them, what it was
    trained in)."""
    need("stable_baselines3")
    from roller_racer.lab import agents

    if agents.read_yaml(folder / "config.yaml").get("algo") in CONTRIB:
        need("sb3_contrib")
    env_id = folder.name.rpartition("_")[0]
    loaded = agents.load(folder)
    cfg = loaded.cfg
    assert agents.env_id_of(cfg) == env_id
    own = agents.env_kwargs_of(cfg)
    tasks.check_agent(env_id, own)
    task = tasks.get(env_id)
    registered = gym.make(env_id)
    assert registered.spec is not None and registered.spec.kwargs == task.kwargs
    cls = roller_racer.RollerRacerGoalEnv if task.goal else roller_racer.RollerRacerEnv
    trained = gym.wrappers.TimeLimit(cls(**(task.kwargs | own)), task.max_episode_steps)
    assert registered.observation_space == trained.observation_space
    a = _drive(loaded.policy, registered, 7, task.goal)
    b = _drive(loaded.policy, trained, 7, task.goal)
    assert len(a) == len(b) == STEPS + 1
    if set(own) & tasks.REWARD_ONLY:
        # a control cost of its own: the same path, a reward that differs by that cost alone
        for x, y in zip(a[1:], b[1:], strict=True):
            ctrl = y[4]["reward_ctrl"] - x[4]["reward_ctrl"]
            assert y[1] - x[1] == pytest.approx(ctrl, rel=1e-6, abs=1e-12)
        a = [_without_reward(x) for x in a]
        b = [_without_reward(x) for x in b]
    _same(a, b)


def _without_reward(x: tuple) -> tuple:
    if len(x) == 2:
        return x
    obs, _, terminated, truncated, info = x
    info = {k: v for k, v in info.items() if k != "reward_ctrl"}
    return obs, terminated, truncated, info


def test_an_agent_is_refused_on_an_id_that_lacks_its_keywords_naming_the_one_it_runs_on():
    """The per-step agents of the randomised task were trained with ``heading_tau=20``, the
    prototype's with ``reward_axis="start_heading"``, the goal task's with the phase clock:
    on the ids without them each is a ValueError naming the keyword and its own id."""
    cases = [
        ("RollerRacerRandom-v1", {"heading_tau": 20.0}, "RollerRacerRandomSteadyAxis-v0"),
        ("RollerRacerPrototype-v0", {"reward_axis": "start_heading"}, "RollerRacerPrototype-v1"),
        ("RollerRacerGoal-v0", {"phase_clock": 0.4867}, "RollerRacerGoal-v1"),
    ]
    for env_id, kw, home in cases:
        with pytest.raises(ValueError) as e:
            tasks.check_agent(env_id, {"action_mode": "velocity", **kw})
        msg = str(e.value)
        assert env_id in msg and next(iter(kw)) in msg and f"it runs on {home}" in msg, msg
    # keywords of the reward alone, and the draw of a randomised task, are not refused
    tasks.check_agent("RollerRacer-v0", {"ctrl_cost_weight": 4.0})
    tasks.check_agent("RollerRacerRandom-v1", {"domain_randomization": 0.1})
    with pytest.raises(ValueError, match="no registered task has them"):
        tasks.check_agent("RollerRacer-v0", {"heading_tau": 3.0})


def test_compare_will_not_export_an_agent_under_an_id_it_does_not_run_on(tmp_path, capsys):
    """``compare --export`` files an agent under its config's id (the zoo's layout): one
    whose keywords the id lacks (here the committed prototype agent with ``heading_tau``
    added, which RollerRacerPrototype-v1 does not set) is a one-line error naming the
    keyword, before anything is measured or written."""
    import shutil

    import yaml

    from roller_racer.lab import cli

    src = AGENTS / "ppo" / "RollerRacerPrototype-v1_1"
    agent = tmp_path / "agent"
    shutil.copytree(src, agent)
    cfg = yaml.safe_load((agent / "config.yaml").read_text())
    cfg["env"]["heading_tau"] = 20.0
    (agent / "config.yaml").write_text(yaml.safe_dump(cfg))
    out = tmp_path / "exported"
    argv = ["compare", str(agent), "--export", str(out), "--out", str(tmp_path / "report")]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert "--export" in err and "heading_tau=20.0" in err and "RollerRacerPrototype-v1" in err
    assert not out.exists() or not any(out.iterdir())  # nothing exported
    assert not (tmp_path / "report" / "report.md").exists()
