"""Every layer against the kernel's keyword table (crates/roller-racer/src/batch/keywords.rs).

The table is the one home of the env's keywords: their names, order, kinds and defaults. The
bindings build the kernel's constructor and its defaults from it, and env.py its checks.
The layers people write (the env classes' signatures, the stub, the docstring table) are
checked against it here: a keyword added to the core and missing from one of them fails one
of these tests, naming the layer.
"""

from __future__ import annotations

import ast
import importlib.resources
import inspect
import re

import numpy as np
import pytest

import roller_racer
from roller_racer import (
    RollerRacerEnv,
    RollerRacerGoalEnv,
    RollerRacerGoalVectorEnv,
    RollerRacerVectorEnv,
    _core,
)
from roller_racer.env import _AUTORESET, ENV_DEFAULTS, GOAL_DEFAULTS, KEYWORDS
from roller_racer.goal_env import FIXED, GOAL_ENV_DEFAULTS

from extras import need

TABLE = _core.env_keywords()
NAMES = [k[0] for k in TABLE]
ENV_NAMES = [k[0] for k in TABLE if not (k[3] or k[4])]
GOAL_NAMES = [k[0] for k in TABLE if k[4]]
EPISODE_NAMES = [k[0] for k in TABLE if k[3]]
CORE_DEFAULTS = _core.default_env_config()


def test_the_table_is_what_the_python_side_reads():
    assert list(KEYWORDS) == NAMES
    assert list(ENV_DEFAULTS) == ENV_NAMES
    assert list(GOAL_DEFAULTS) == GOAL_NAMES
    assert GOAL_NAMES == ["goal_reward", "goal_min_distance", "goal_max_distance", "goal_radius"]
    assert EPISODE_NAMES == ["max_episode_steps", "autoreset_mode"]
    # the defaults of every single-valued keyword, and none for the dict-valued ones
    for name, kind, _, _, _ in TABLE:
        if kind in ("params", "limits", "spread"):
            assert name not in CORE_DEFAULTS
            assert ENV_DEFAULTS.get(name, "absent") is None
        else:
            assert name in CORE_DEFAULTS, name
    # the named options' choices are the names the kernel accepts: each builds a core,
    # and a name outside them is refused naming the keyword and every choice
    for name, kind, choices, _, goal in TABLE:
        if kind != "name":
            continue
        for c in choices:  # (a goal's frame is the start heading's)
            frame = {"reward_axis": "start_heading"} if goal else {}
            _core.BatchCore(1, 0, **{name: c}, **frame)
        with pytest.raises(ValueError, match=name) as e:
            _core.BatchCore(1, 0, **{name: "nonsense"})
        assert all(repr(c).strip("'") in str(e.value) for c in choices), e.value


def _parameters(f) -> dict[str, inspect.Parameter]:
    return dict(inspect.signature(f).parameters)


def test_the_env_classes_take_every_keyword_in_order_with_the_tables_defaults():
    single = _parameters(RollerRacerEnv.__init__)
    assert list(single) == ["self", *ENV_NAMES, "render_mode"]
    vector = _parameters(RollerRacerVectorEnv.__init__)
    assert list(vector) == ["self", "num_envs", *ENV_NAMES, "render_mode", *EPISODE_NAMES]
    for name in ENV_NAMES:
        for where, params in (("RollerRacerEnv", single), ("RollerRacerVectorEnv", vector)):
            assert params[name].default == ENV_DEFAULTS[name], (where, name)
    assert vector["max_episode_steps"].default == CORE_DEFAULTS["max_episode_steps"]
    # Gymnasium's enum for the kernel's default mode
    assert vector["autoreset_mode"].default == _AUTORESET[CORE_DEFAULTS["autoreset_mode"]]


def test_the_goal_env_classes_take_the_goal_keywords_in_order_with_their_defaults():
    # the nominal env's keywords but those the goal task fixes, then the goal's
    expected = [n for n in ENV_NAMES if n not in FIXED] + GOAL_NAMES
    assert list(GOAL_ENV_DEFAULTS) == expected
    assert set(FIXED) <= set(ENV_NAMES)
    single = _parameters(RollerRacerGoalEnv.__init__)
    assert list(single) == ["self", *expected, "render_mode"]
    vector = _parameters(RollerRacerGoalVectorEnv.__init__)
    assert list(vector) == ["self", "num_envs", *expected, "render_mode", *EPISODE_NAMES]
    for name in expected:
        # the table's defaults, but a goal env has a goal: dense by default
        want = "dense" if name == "goal_reward" else {**ENV_DEFAULTS, **GOAL_DEFAULTS}[name]
        assert GOAL_ENV_DEFAULTS[name] == want, name
        for params in (single, vector):
            assert params[name].default == want, name
    assert GOAL_DEFAULTS["goal_reward"] == "none"  # the kernel's: no goal


def test_the_sb3_vecenv_accepts_every_keyword_and_refuses_others():
    need("stable_baselines3")
    from roller_racer import sb3

    for name in ENV_NAMES:
        venv = sb3.RollerRacerVecEnv(2, seed=0, **{name: ENV_DEFAULTS[name]})
        assert venv.env_kwargs[name] == ENV_DEFAULTS[name]
        venv.close()
    with pytest.raises(ValueError, match="nonsense"):
        sb3.RollerRacerVecEnv(2, nonsense=1.0)


def test_the_stub_lists_the_cores_keywords_in_order():
    stub = importlib.resources.files(roller_racer).joinpath("_core.pyi").read_text()
    tree = ast.parse(stub)
    core = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "BatchCore")
    new = next(n for n in core.body if isinstance(n, ast.FunctionDef) and n.name == "__new__")
    assert [a.arg for a in new.args.args] == ["cls", "num_envs", "seed"]
    assert [a.arg for a in new.args.kwonlyargs] == NAMES
    # the module-level names the bindings export
    names = ("INFO_FIELDS", "GOAL_INFO_FIELDS", "OBS_FIELDS", "LIMIT_NAMES", "PARAM_NAMES")
    for name in (*names, "env_keywords"):
        assert hasattr(_core, name) and re.search(rf"\b{name}\b", stub), name


#: how the docstring writes the defaults of the dict-valued kinds
KIND_DEFAULTS = {"params": "Table II", "limits": "`Limits()`", "spread": "`None`"}


def _docstring_arguments(cls) -> list[tuple[str, str]]:
    doc = inspect.getdoc(cls)
    assert doc is not None
    part = doc.split("## Arguments", 1)[1].split("\n##", 1)[0]
    rows = re.findall(r"^\| `(\w+)` \| ([^|]+) \|", part, flags=re.M)
    return [(name, default.strip()) for name, default in rows]


def test_the_docstring_table_lists_every_keyword_with_its_default():
    rows = _docstring_arguments(RollerRacerEnv)
    assert [name for name, _ in rows] == [*ENV_NAMES, "render_mode"]
    for name, shown in rows:
        kind = KEYWORDS[name].kind if name in KEYWORDS else "render"
        if kind in KIND_DEFAULTS:
            assert shown == KIND_DEFAULTS[kind], (name, shown)
        else:
            expected = ENV_DEFAULTS.get(name)  # render_mode: None
            assert ast.literal_eval(shown.strip("`")) == expected, (name, shown)


def test_the_goal_docstring_table_lists_the_goal_keywords_with_their_defaults():
    rows = dict(_docstring_arguments(RollerRacerGoalEnv))
    assert list(rows) == GOAL_NAMES
    for name, shown in rows.items():
        assert ast.literal_eval(shown.strip("`")) == GOAL_ENV_DEFAULTS[name], (name, shown)


def test_the_info_and_observation_names_are_the_kernels():
    env = RollerRacerEnv(score_from=0.0)
    obs, _ = env.reset(seed=0)
    # every row the kernel writes reaches the info dict by its name (the score from the
    # first step after score_from on)
    _, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
    assert set(_core.INFO_FIELDS) <= set(info)
    assert info["numerical_failure"] is False
    assert len(_core.OBS_FIELDS) == len(obs) + 2 == env.observation_space.shape[0] + 2
    clock = RollerRacerEnv(phase_clock=1.0)
    assert clock.observation_space.shape == (len(_core.OBS_FIELDS),)
    # the limits' names are the Limits dataclass's fields and the observation bounds' source
    assert list(_core.LIMIT_NAMES) == list(env.limits.as_dict())
    assert env.observation_space.high[0] == np.float32(env.limits.phi_max)
    assert list(_core.PARAM_NAMES) == list(env.params.as_dict())


def test_an_unknown_core_keyword_is_a_type_error_naming_it_and_the_known_ones():
    with pytest.raises(TypeError, match="unexpected keyword argument 'nonsense'") as e:
        _core.BatchCore(1, 0, nonsense=1.0)
    assert all(name in str(e.value) for name in NAMES)
