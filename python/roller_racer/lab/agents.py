"""Agent folders, and training configs in rl-zoo3's hyper-parameter format.

    roller-racer zoo-config --algo ppo                 (the zoo entry of configs/ppo.yaml)
    roller-racer zoo-config --config my.yaml --out hyperparams/ppo.yml

A folder holds an SB3 agent in one of three layouts, and ``locate`` reads all of them:

- a run of ``roller-racer train``: ``config.yaml``, ``model.zip`` and ``best_model.zip``
  with their ``vecnormalize.pkl`` and ``best_vecnormalize.pkl``;
- rl-zoo3's, as ``rl_zoo3.train`` writes it and ``rl_zoo3.enjoy`` /
  ``rl_zoo3.record_video`` read it: ``<algo>/<env id>_<id>/<env id>.zip``
  (and ``best_model.zip``) with ``<env id>/{config.yml, args.yml, vecnormalize.pkl}``;
- a committed agent (``training/agents``, written by ``roller-racer compare --export``):
  the zoo's layout plus this project's ``config.yaml`` and ``result.json``.

or an adaptive agent (``roller_racer.lab.adaptive``, and the student of
``roller_racer.lab.teacher``): ``config.yaml`` and ``identifier.npz``. ``load`` is the one
loader of all four: every command that drives an agent (compare, robustness, the benchmarks,
teacher) reads it through ``load``.

The zoo's entry of a config (``zoo_hyperparams``) carries the same algorithm settings, env
keywords (the episode length as ``max_episode_steps``), normalisation (the zoo gives
VecNormalize the algorithm's gamma, as ``roller-racer train`` does) and, as a zoo callback,
the same steady-speed evaluation. Nothing here imports rl_zoo3.
"""

from __future__ import annotations

import importlib
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import yaml

from roller_racer import files
from roller_racer.lab.cli import UserError, output_file, parse_dataclass
from roller_racer.tasks import ENV_IDS, GOAL_TASKS, TASKS

#: the task a config trains on when it names none
ENV_ID = ENV_IDS[0]
#: The zoo callback that evaluates the steady speed, as ``roller-racer train`` does.
EVAL_CALLBACK = "roller_racer.lab.train.SteadySpeedEval"
#: the on-policy algorithms (their policies are actor-critic policies)
ON_POLICY = ("ppo", "a2c", "ppo_lstm")
CONFIGS = Path(__file__).resolve().parent.parent / "configs"  # the package's, beside the library


def env_id_of(cfg: dict[str, Any]) -> str:
    """The registered task a training config trains on (its ``env_id``, default
    RollerRacer-v0); its ``env`` table overrides the task's keywords."""
    v = cfg.get("env_id", ENV_ID)
    if v not in TASKS and v not in GOAL_TASKS:  # (with those tasks.register added)
        raise UserError(f"env_id must be one of {', '.join(TASKS | GOAL_TASKS)}, got {v!r}")
    return str(v)


def episode_steps_of(cfg: dict[str, Any]) -> int:
    """The training episodes' length: the config's ``max_episode_steps``, else its task's."""
    v = cfg.get("max_episode_steps")
    return int(v) if v is not None else (TASKS | GOAL_TASKS)[env_id_of(cfg)].max_episode_steps


def env_kwargs_of(cfg: dict[str, Any]) -> dict[str, Any]:
    """The env keywords of a training config (its ``env`` table, without the unset ones)."""
    return {k: v for k, v in (cfg.get("env") or {}).items() if v is not None}


def measured_env_kwargs(cfg: dict[str, Any]) -> dict[str, Any]:
    """The env an agent is measured in: its training env without ``domain_randomization``
    (a randomised agent is measured on Table II; ``roller-racer robustness`` draws vehicles)."""
    return {k: v for k, v in env_kwargs_of(cfg).items() if k != "domain_randomization"}


def zoo_hyperparams(cfg: dict[str, Any]) -> dict[str, Any]:
    """The rl-zoo3 hyper-parameter entry of a ``roller-racer train`` config."""
    hyper = dict(cfg.get("hyperparams") or {})
    entry: dict[str, Any] = {
        "n_timesteps": int(cfg["total_timesteps"]),
        "n_envs": int(cfg["num_envs"]),
        "policy": cfg.get("policy", "MlpPolicy"),
        # gym.make's own keyword: the TimeLimit of the training episodes
        "env_kwargs": {"max_episode_steps": episode_steps_of(cfg)} | env_kwargs_of(cfg),
    }
    if cfg.get("normalize"):
        entry["normalize"] = dict(cfg["normalize"])
    if cfg.get("policy_kwargs"):
        entry["policy_kwargs"] = dict(cfg["policy_kwargs"])
    if (cfg.get("frame_stack") or 1) > 1:  # the zoo stacks after VecNormalize, as train does
        entry["frame_stack"] = int(cfg["frame_stack"])
    if "action_noise_sigma" in hyper:  # TD3's Gaussian exploration noise
        entry["noise_type"] = "normal"
        entry["noise_std"] = float(hyper.pop("action_noise_sigma"))
    entry.update(hyper)
    if cfg.get("reward_per_bound") is not None:  # the zoo's own hook for a VecEnv wrapper
        entry["vec_env_wrapper"] = [
            {"roller_racer.sb3.BoundRewardScale": dict(cfg["reward_per_bound"])}
        ]
    ev = cfg.get("eval") or {}
    callback: dict[str, Any] = {
        "every": int(ev.get("every", 50_000)),
        "seconds": float(ev.get("seconds", 200)),
        "tail": float(ev.get("tail", 60)),
    }
    if ev.get("robustness") is not None:
        callback["robustness"] = dict(ev["robustness"])
    if ev.get("task") is not None:  # the zoo's callback is given the task's id itself
        callback["task"] = {"id": env_id_of(cfg)} | dict(ev["task"])
    if ev.get("select") is not None:
        callback["select"] = str(ev["select"])
    entry["callback"] = [{EVAL_CALLBACK: callback}]
    return entry


def policy_of(cfg: dict[str, Any]) -> Any:
    """``policy``: SB3's ``"MlpPolicy"`` (the default), or the import path of a policy class,
    ``package.module.Class`` (rl-zoo3's form), e.g.
    ``roller_racer.policies.MirrorActorCriticPolicy``."""
    name = cfg.get("policy", "MlpPolicy")
    if not isinstance(name, str) or not name:
        raise UserError(f"policy must be MlpPolicy or module.Class, got {name!r}")
    if "." not in name:
        return name
    from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy

    module, _, attr = name.rpartition(".")
    try:
        cls = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError, ValueError) as e:  # ValueError: ".Class"
        raise UserError(f"policy {name!r}: {e}") from None
    if not isinstance(cls, type) or not issubclass(cls, BasePolicy):
        raise UserError(f"policy {name!r} is not an SB3 policy class")
    on_policy = cfg.get("algo") in ON_POLICY
    if issubclass(cls, ActorCriticPolicy) != on_policy:
        raise UserError(
            f"policy {name!r} is {'not ' if on_policy else ''}an actor-critic policy "
            f"(for {', '.join(ON_POLICY)}), and the algo is {cfg.get('algo')}"
        )
    return cls


def zoo_file(cfg: dict[str, Any], source: str) -> str:
    """A zoo hyper-parameter file (YAML, keyed by the env id) of one config; a UserError for
    a config the zoo would train otherwise than ``roller-racer train``: a mirror policy on
    normalised observations (the zoo's VecNormalize keeps its own, lopsided statistics,
    where ``train`` gives it ``MirrorRunningMeanStd``)."""
    if backend_of(cfg) != "sb3":
        raise UserError(
            f"backend {backend_of(cfg)}: rl-zoo3's files here train with SB3 (the sb3 backend)"
        )
    policy = str(cfg.get("policy", "MlpPolicy"))
    normalize = cfg.get("normalize") or {}
    if "." in policy and normalize and normalize.get("norm_obs", True):
        if getattr(policy_of(cfg), "mirrors_observations", False):
            raise UserError(
                f"policy {policy} with normalize.norm_obs: rl-zoo3 would normalise its "
                "observations by VecNormalize's own statistics, whose offsets break the "
                "mirror (roller-racer train mirrors them); set normalize.norm_obs: false"
            )
    env_id = env_id_of(cfg)
    header = (
        f"# rl-zoo3 hyper-parameters of {source} for {cfg['algo']} on {env_id}, written by\n"
        f"# `roller-racer zoo-config`. Train with:\n"
        f"#   python -m rl_zoo3.train --algo {cfg['algo']} --env {env_id} "
        f"--gym-packages roller_racer.lab.zoo --conf-file <this file>\n"
        "# (--gym-packages roller_racer: the same with the zoo's DummyVecEnv of single envs)\n"
    )
    return header + yaml.safe_dump({env_id: zoo_hyperparams(cfg)}, sort_keys=False)


def read_config(algo: str, path: str | None = None) -> dict[str, Any]:
    """A training config: the file, or the package's ``configs/<algo>.yaml``."""
    p = Path(path) if path else CONFIGS / f"{algo}.yaml"
    if not p.is_file():
        raise UserError(f"--config {path}: no such file" if path else f"no config for {algo}")
    cfg = check_tables(read_yaml(p), p)
    if "algo" not in cfg:
        raise UserError(f"{p} is not a training config (no algo)")
    for key in ("total_timesteps", "num_envs"):
        if key not in cfg:
            raise UserError(f"{p}: a training config needs {key}")
    return cfg


@dataclass
class Agent:
    """A trained agent found in a folder: its config (the ``roller-racer train`` format, at
    least ``algo`` and ``env``), the model and its VecNormalize statistics."""

    folder: Path
    cfg: dict[str, Any]
    model: Path
    vecnormalize: Path | None
    layout: str  # "run" or "zoo"


class _ZooLoader(yaml.SafeLoader):
    """PyYAML's safe loader, plus the two python tags rl-zoo3's config.yml and args.yml
    carry (an OrderedDict, a tuple), built as a dict and a list: an agent folder from
    elsewhere cannot run code through them, as it could through PyYAML's UnsafeLoader."""


def _ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict[Any, Any]:
    items = loader.construct_sequence(node, deep=True)  # type: ignore[arg-type]
    return dict(items[0]) if items else {}


_ZooLoader.add_constructor(
    "tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _ordered_dict
)
_ZooLoader.add_constructor(
    "tag:yaml.org,2002:python/tuple",
    lambda loader, node: loader.construct_sequence(node, deep=True),  # type: ignore[arg-type]
)


def read_yaml(path: Path, zoo: bool = False) -> dict[str, Any]:
    """A YAML mapping read from ``path`` (with ``zoo``, one of rl-zoo3's files), or a
    UserError naming the file and what is wrong in it."""
    try:
        text = path.read_text()
        data = yaml.load(text, Loader=_ZooLoader if zoo else yaml.SafeLoader)
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise UserError(f"{path}: not a readable YAML file ({' '.join(str(e).split())})") from None
    if not isinstance(data, dict):
        raise UserError(f"{path}: must hold a YAML mapping, got {type(data).__name__}")
    return data


def read_agent_config(path: Path) -> dict[str, Any]:
    """An agent's or a run's ``config.yaml``: a mapping with a known ``algo`` and an ``env``
    table (the env keywords are checked where the env is built)."""
    from roller_racer.sb3 import ALGOS

    cfg = check_tables(read_yaml(path), path)
    if cfg.get("algo") not in ALGOS:
        raise UserError(f"{path}: algo must be one of {', '.join(ALGOS)}, got {cfg.get('algo')!r}")
    return cfg


#: The tables of a training config, and its whole numbers.
TABLES = ("env", "hyperparams", "normalize", "eval", "policy_kwargs", "reward_per_bound")
COUNTS = ("total_timesteps", "num_envs", "max_episode_steps", "checkpoint_every", "frame_stack")


def check_tables(cfg: dict[str, Any], where: Path | str) -> dict[str, Any]:
    """The shape of a training config, checked where it is read (a UserError naming the
    file): each table a mapping (or unset), each count a whole number >= 1 (or unset), the
    algorithm and the policy strings. The values inside the tables are checked where they
    are used: the env keywords by the env, the hyper-parameters by the algorithm."""
    for table in TABLES:
        if cfg.get(table) is not None and not isinstance(cfg[table], dict):
            got = type(cfg[table]).__name__
            raise UserError(f"{where}: {table} must be a mapping of keywords, got {got}")
    for key in COUNTS:
        v = cfg.get(key)
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 1):
            raise UserError(f"{where}: {key} must be a whole number >= 1, got {v!r}")
    if cfg.get("env_id") is not None:
        try:
            env_id_of(cfg)
        except UserError as e:
            raise UserError(f"{where}: {e}") from None
    for key in ("algo", "policy"):
        if cfg.get(key) is not None and not isinstance(cfg[key], str):
            raise UserError(f"{where}: {key} must be a string, got {cfg[key]!r}")
    from roller_racer.sb3 import BACKENDS, GRAD_CLIPS, INITS

    if cfg.get("backend") is not None and cfg["backend"] not in BACKENDS:
        raise UserError(
            f"{where}: backend must be one of {', '.join(BACKENDS)}, got {cfg['backend']!r}"
        )
    if cfg.get("jax_cache") is not None and not isinstance(cfg["jax_cache"], bool):
        raise UserError(f"{where}: jax_cache must be true or false, got {cfg['jax_cache']!r}")
    if cfg.get("grad_clip") is not None and cfg["grad_clip"] not in GRAD_CLIPS:
        raise UserError(
            f"{where}: grad_clip must be one of {', '.join(GRAD_CLIPS)}, got {cfg['grad_clip']!r}"
        )
    if cfg.get("init") is not None and cfg["init"] not in INITS:
        raise UserError(f"{where}: init must be one of {', '.join(INITS)}, got {cfg['init']!r}")
    return cfg


def backend_of(cfg: dict[str, Any]) -> str:
    """The learner a config trains with (``roller_racer.sb3.BACKENDS``): its ``backend``,
    else ``sb3``."""
    return str(cfg.get("backend") or "sb3")


def check_model_file(path: Path, backend: str = "sb3") -> Path:
    """A saved SB3 model: a zip archive with SB3's ``data`` and ``policy.pth`` entries, or
    with ``backend="sbx"`` an SBX one (``data`` only: SBX pickles its JAX parameters there),
    checked without unpickling anything; else a UserError naming the file."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            bad = z.testzip()
    except (OSError, zipfile.BadZipFile) as e:
        raise UserError(f"{path}: not a saved model (not a readable zip archive: {e})") from None
    if backend == "sbx" and "data" not in names:
        raise UserError(f"{path}: not a saved SBX model (no data in the archive)")
    if backend != "sbx" and not {"data", "policy.pth"} <= names:
        raise UserError(f"{path}: not a saved SB3 model (no data and policy.pth in the archive)")
    if bad is not None:
        raise UserError(f"{path}: a saved model with a corrupt entry ({bad})")
    return path


def zoo_env_id(folder: Path) -> str | None:
    """The task of an rl-zoo3 layout in ``folder`` (its ``<id>.zip`` or ``<id>/config.yml``
    names it), None where the folder holds none; a folder with the files of two tasks is a
    UserError."""
    found = [
        i
        for i in TASKS | GOAL_TASKS
        if (folder / f"{i}.zip").is_file() or (folder / i / "config.yml").is_file()
    ]
    if len(found) > 1:
        raise UserError(f"{folder} holds the zoo files of {' and '.join(found)}: keep one")
    return found[0] if found else None


def locate(folder: Path, which: str = "best") -> Agent:
    """The agent in ``folder`` (any of the three layouts); ``which`` is ``best`` (the best
    model where the folder has one) or ``final``. A committed agent whose config names
    another task than its zoo files is a UserError saying so."""
    if which not in ("best", "final"):
        raise UserError(f"--which must be best or final, got {which!r}")
    env_id = zoo_env_id(folder)
    if env_id is not None:
        zoo_model, stats = folder / f"{env_id}.zip", folder / env_id
        if (folder / "config.yaml").is_file():
            cfg = read_agent_config(folder / "config.yaml")
            if env_id_of(cfg) != env_id:
                raise UserError(
                    f"{folder}: its config.yaml trains on {env_id_of(cfg)}, but its zoo files "
                    f"are {env_id}'s"
                )
        else:
            cfg = config_from_zoo(stats)
            if env_id != ENV_ID:
                cfg["env_id"] = env_id
        model = folder / "best_model.zip"
        if which == "final" or not model.is_file():
            model = zoo_model
        if not model.is_file():
            raise UserError(f"no {env_id}.zip or best_model.zip in {folder}")
        vn = stats / "vecnormalize.pkl"
        model = check_model_file(model, backend_of(cfg))
        return Agent(folder, cfg, model, vn if vn.is_file() else None, "zoo")
    if not (folder / "config.yaml").is_file():
        raise UserError(
            f"{folder} is not a run folder (it has no config.yaml) nor an rl-zoo3 one "
            f"(no <env id>.zip of {', '.join(ENV_IDS)})"
        )
    cfg = read_agent_config(folder / "config.yaml")
    names = [("best_model.zip", "best_vecnormalize.pkl")] if which == "best" else []
    names += [("model.zip", "vecnormalize.pkl")]
    for m, v in names:
        if (folder / m).is_file():
            vn = folder / v
            model = check_model_file(folder / m, backend_of(cfg))
            return Agent(folder, cfg, model, vn if vn.is_file() else None, "run")
    raise UserError(f"no model.zip or best_model.zip in {folder}")


class Loaded(NamedTuple):
    """An agent ready to drive."""

    #: ``predict(obs, state=None, episode_start=None, deterministic=False)``, as SB3's models
    policy: Any
    #: the env keywords it is measured in (``measured_env_kwargs``)
    env_kwargs: dict[str, Any]
    #: its config (the ``roller-racer train`` format, at least ``algo`` and ``env``)
    cfg: dict[str, Any]
    #: the file the policy came from: an SB3 model, or an adaptive agent's identifier.npz
    model: Path
    #: the SB3 agent's VecNormalize statistics, if it has them
    vecnormalize: Path | None
    #: the SB3 agent as ``locate`` found it; None for an adaptive agent
    agent: Agent | None


def is_adaptive(folder: Path) -> bool:
    """Whether ``folder`` holds an adaptive agent: its config.yaml's algo is one of
    ``roller_racer.lab.adaptive.ALGOS`` (a bad file is a UserError naming it)."""
    from roller_racer.lab.adaptive import ALGOS

    p = folder / "config.yaml"
    return p.is_file() and read_yaml(p).get("algo") in ALGOS


def load(folder: Path, which: str = "best") -> Loaded:
    """The agent in ``folder`` as a policy: an adaptive one (``is_adaptive``), or an SB3
    one in any of ``locate``'s layouts (``which``: ``best`` or ``final``) with its
    VecNormalize statistics. Anything wrong with the folder is a UserError naming it."""
    if is_adaptive(folder):
        return _load_adaptive(folder)
    from roller_racer import RollerRacerEnv, RollerRacerGoalEnv
    from roller_racer.sb3 import load_policy

    agent = locate(folder, which)
    env_kwargs = measured_env_kwargs(agent.cfg)
    goal = env_id_of(agent.cfg) in GOAL_TASKS
    try:  # its keywords, checked before its files are unpickled
        (RollerRacerGoalEnv if goal else RollerRacerEnv)(**env_kwargs)
    except (TypeError, ValueError) as e:
        raise UserError(f"{folder}: the agent's env: {e}") from None
    vn = str(agent.vecnormalize) if agent.vecnormalize else None
    policy = load_policy(
        str(agent.model),
        vn,
        agent.cfg["algo"],
        env_kwargs,
        goal,
        backend_of(agent.cfg),
        env_id_of(agent.cfg),
    )
    return Loaded(policy, env_kwargs, agent.cfg, agent.model, agent.vecnormalize, agent)


def _load_adaptive(folder: Path) -> Loaded:
    from roller_racer import RollerRacerVectorEnv
    from roller_racer.lab.adaptive import ALGOS, WINDOW, AdaptiveStroke, Identifier, StudentStroke

    cfg = check_tables(read_yaml(folder / "config.yaml"), folder / "config.yaml")
    path = folder / "identifier.npz"
    if not path.is_file():
        raise UserError(f"{folder}: an adaptive agent without its identifier.npz")
    try:
        ident = Identifier.load(path)
    except (ValueError, KeyError, OSError) as e:
        raise UserError(str(e) if str(path) in str(e) else f"{path}: {e}") from None
    env_kwargs = measured_env_kwargs(cfg)
    try:
        env = RollerRacerVectorEnv(1, **env_kwargs)
    except (TypeError, ValueError) as e:
        raise UserError(f"{folder}: the agent's env: {e}") from None
    if ident.n_inputs != WINDOW * int(np.prod(env.single_observation_space.shape or (0,))):
        raise UserError(f"{path} reads {ident.n_inputs} inputs; its env observes another size")
    cls = StudentStroke if cfg.get("algo") == ALGOS[1] else AdaptiveStroke
    policy = cls(ident, env.dt, env.limits, env.action_mode)
    return Loaded(policy, env_kwargs, cfg, path, None, None)


def config_from_zoo(stats: Path) -> dict[str, Any]:
    """The part of a training config that a zoo run's saved ``config.yml`` and ``args.yml``
    determine: the algorithm and the env keywords."""
    if not (stats / "args.yml").is_file():
        raise UserError(f"{stats} has no args.yml: not a folder rl_zoo3.train wrote")
    args = read_yaml(stats / "args.yml", zoo=True)
    hyper = read_yaml(stats / "config.yml", zoo=True) if (stats / "config.yml").is_file() else {}
    env = dict(args.get("env_kwargs") or hyper.get("env_kwargs") or {})
    max_steps = env.pop("max_episode_steps", 1000)
    env.pop("render_mode", None)
    return {
        "algo": args["algo"],
        "env": env,
        "max_episode_steps": max_steps,
        "seed": args.get("seed"),
        "zoo_hyperparams": dict(hyper),
    }


def export(dest: Path, agent: Agent, result: dict[str, Any]) -> None:
    """A committed agent in ``dest`` (``<folder>/<algo>/<env id>_<id>``, the env id of the
    task it trained on): the zoo's layout, loadable by ``rl_zoo3.enjoy -f <folder>`` and
    ``rl_zoo3.record_video``, with this project's ``config.yaml`` and ``result.json`` beside
    it for ``roller-racer compare``."""
    env_id = env_id_of(agent.cfg)
    stats = dest / env_id
    stats.mkdir(parents=True, exist_ok=True)
    shutil.copy(agent.model, dest / f"{env_id}.zip")
    if agent.vecnormalize is not None:
        shutil.copy(agent.vecnormalize, stats / "vecnormalize.pkl")
    files.write_yaml(dest / "config.yaml", agent.cfg)
    write_zoo_stats(stats, agent.cfg)
    files.write_json(dest / "result.json", result, indent=2)
    print(f"exported the agent to {dest}")


def write_zoo_stats(stats: Path, cfg: dict[str, Any]) -> None:
    """The zoo's ``config.yml`` and ``args.yml`` of an agent trained with ``cfg``."""
    entry = zoo_hyperparams(cfg) if "hyperparams" in cfg else dict(cfg.get("zoo_hyperparams", {}))
    # the zoo's enjoy renders in "human" mode unless the env keywords name a render mode,
    # and record_video reads the env keywords from args.yml only: both get them here
    env_kwargs = dict(entry.get("env_kwargs", {})) | {"render_mode": None}
    entry["env_kwargs"] = env_kwargs
    files.write_yaml(stats / "config.yml", entry)
    args = {
        "algo": cfg["algo"],
        "env": env_id_of(cfg),
        "env_kwargs": env_kwargs,
        "gym_packages": ["roller_racer"],
        "seed": cfg.get("seed", 0),
    }
    files.write_yaml(stats / "args.yml", args)


@dataclass
class Args:
    algo: str = "ppo"
    """the package config to convert (configs/<algo>.yaml: ppo, ppo-reference, sac, ...)"""
    config: str | None = None
    """convert this config file instead"""
    out: str | None = None
    """write the zoo file here (default: print it)"""


def main(argv: list[str] | None = None) -> str:
    args = parse_dataclass(Args, argv, __doc__, command="zoo-config")
    out = output_file(args.out, "--out") if args.out else None
    cfg = read_config(args.algo, args.config)
    text = zoo_file(cfg, args.config or f"roller_racer/configs/{args.algo}.yaml")
    if out is not None:
        files.write_text(out, text)
        print(f"wrote {args.out}")
    else:
        print(text, end="")
    return text
