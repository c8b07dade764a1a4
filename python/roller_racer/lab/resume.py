"""A training run that survives its process: ``roller-racer train`` writes a resume point
every ``checkpoint_every`` env steps, and ``roller-racer train --resume RUN_DIR`` continues
from the last one.

A resume point (``<run>/resume.pkl``, written whole or not at all) holds everything the
rest of the run depends on, taken at the start of a rollout (``on_rollout_start``, after
the rollout's gSDE noise was drawn):

- the model as SB3 saves it: the policy, the optimiser's state, the step count, the
  schedules' progress and the last observations and episode starts it acts from; an
  off-policy algorithm's replay buffer beside it;
- each VecEnv wrapper's state: the kernel's exact state of every env (dynamics, random
  stream, drawn vehicle, step counters), VecNormalize's statistics and the running return
  it normalises rewards by (which SB3's own pickle leaves out), VecMonitor's episode
  counters, the bounds ``BoundRewardScale`` divides by and the stacked frames;
- the random streams of torch, NumPy and Python, and the policy's gSDE exploration
  matrices;
- the evaluations so far (their history, the best score and the next evaluation's step).

On the deterministic path (one process, CPU, the sb3 backend) a run killed and resumed
ends with the same parameters as one that was not, to the bit (``tests/test_resume.py``).
What a resumed run does not carry over: wall-clock figures (its timing covers the part it
ran) and SB3's periodic checkpoints' numbering. The sbx backend (JAX's random keys live in
its model) is refused.
"""

from __future__ import annotations

import io
import pickle
import random
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv, VecFrameStack, VecMonitor, VecNormalize

from roller_racer import files
from roller_racer.sb3 import BoundRewardScale, TimedVecEnv, _KernelVecEnv

#: the resume point's file in a run folder
RESUME_FILE = "resume.pkl"
#: the state of each wrapper kind of the training env that is not its kernel's: attributes
_WRAPPER_STATE: dict[type, tuple[str, ...]] = {
    VecNormalize: ("obs_rms", "ret_rms", "returns", "old_obs", "old_reward"),
    VecMonitor: ("episode_returns", "episode_lengths", "episode_count"),
    BoundRewardScale: ("bound",),
    TimedVecEnv: ("seconds", "steps"),
}


def _chain(venv: VecEnv) -> list[VecEnv]:
    """The training env's layers, outermost first, down to the kernel's VecEnv."""
    out = [venv]
    while not isinstance(out[-1], _KernelVecEnv):
        inner = getattr(out[-1], "venv", None)
        if inner is None:
            raise ValueError(f"cannot resume through {type(out[-1]).__name__}")
        out.append(inner)
    return out


def _layer_state(layer: VecEnv) -> dict[str, Any]:
    if isinstance(layer, _KernelVecEnv):
        return {"kernel": layer.get_state()}
    if isinstance(layer, VecFrameStack):
        return {"stacked_obs": np.copy(layer.stacked_obs.stacked_obs)}
    for kind, attrs in _WRAPPER_STATE.items():
        if isinstance(layer, kind):
            return {a: pickle.loads(pickle.dumps(getattr(layer, a))) for a in attrs}
    raise ValueError(f"cannot resume through {type(layer).__name__}")


def _set_layer_state(layer: VecEnv, state: dict[str, Any]) -> None:
    if isinstance(layer, _KernelVecEnv):
        layer.set_state(state["kernel"])  # type: ignore[attr-defined]  # (both kernel VecEnvs)
    elif isinstance(layer, VecFrameStack):
        layer.stacked_obs.stacked_obs[...] = state["stacked_obs"]
    else:
        for k, v in state.items():
            setattr(layer, k, v)


def _dist(model: Any) -> Any:
    actor = getattr(model, "actor", None)  # the off-policy algorithms' actor
    return getattr(model.policy if actor is None else actor, "action_dist", None)


def _noise(model: Any) -> dict[str, Any]:
    """The policy's gSDE exploration matrices (drawn at a rollout's start), where it has."""
    dist = _dist(model)
    keep = ("exploration_mat", "exploration_matrices")
    return {k: getattr(dist, k).clone() for k in keep if hasattr(dist, k)}


def _set_noise(model: Any, noise: dict[str, Any]) -> None:
    dist = _dist(model)
    for k, v in noise.items():
        setattr(dist, k, v)


def _rng() -> dict[str, Any]:
    return {
        "torch": torch.get_rng_state(),
        "numpy": np.random.get_state(),  # noqa: NPY002 (SB3 draws from the global state)
        "python": random.getstate(),
    }


def _set_rng(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])  # noqa: NPY002
    random.setstate(state["python"])


def _evaluator_state(evaluator: Any) -> dict[str, Any]:
    return {
        "history": list(evaluator.history),
        "best": evaluator.best,
        "best_speed": evaluator.best_speed,
        "next": evaluator._next,
        "eval_seconds": evaluator.eval_seconds,
        "wall_seconds": time.perf_counter() - evaluator._t0,
    }


def _set_evaluator_state(evaluator: Any, state: dict[str, Any]) -> None:
    evaluator.history = list(state["history"])
    evaluator.best, evaluator.best_speed = state["best"], state["best_speed"]
    evaluator._next, evaluator.eval_seconds = state["next"], state["eval_seconds"]
    evaluator._t0 = time.perf_counter() - state["wall_seconds"]  # its wall clock goes on


class ResumePoints(BaseCallback):
    """Writes a resume point (``RESUME_FILE``) at the first rollout start at or after each
    multiple of ``every`` env steps (and none at step 0)."""

    def __init__(self, run_dir: Path, every: int, evaluator: Any) -> None:
        super().__init__()
        self.path = Path(run_dir) / RESUME_FILE
        self.every, self.evaluator = int(every), evaluator
        self._next = self.every

    def _on_training_start(self) -> None:
        while self._next <= self.num_timesteps:  # a resumed run: the points it has passed
            self._next += self.every

    def _on_rollout_start(self) -> None:
        if self.num_timesteps < self._next:
            return
        while self._next <= self.num_timesteps:
            self._next += self.every
        files.save(self.path, self._write)

    def _write(self, path: Path) -> None:
        model: Any = self.model
        buf = io.BytesIO()
        model.save(buf)
        replay = None
        if getattr(model, "replay_buffer", None) is not None:
            rb = io.BytesIO()
            model.save_replay_buffer(rb)  # (an off-policy algorithm's)
            replay = rb.getvalue()
        venv = model.get_env()
        assert venv is not None  # (a model that trains has its env)
        state = {
            "num_timesteps": int(model.num_timesteps),
            "model": buf.getvalue(),
            "replay_buffer": replay,
            "layers": [_layer_state(layer) for layer in _chain(venv)],
            "rng": _rng(),
            "noise": _noise(model),
            "evaluator": _evaluator_state(self.evaluator),
        }
        with open(path, "wb") as f:
            pickle.dump(state, f, protocol=pickle.HIGHEST_PROTOCOL)

    def _on_step(self) -> bool:
        return True


def read(run_dir: Path) -> dict[str, Any]:
    """The run's resume point; a ValueError naming the folder where it has none."""
    path = Path(run_dir) / RESUME_FILE
    if not path.is_file():
        raise ValueError(f"{run_dir} has no resume point ({RESUME_FILE}): nothing to resume")
    with open(path, "rb") as f:
        return dict(pickle.load(f))


def cut_off(run_dir: Path, cfg: dict[str, Any]) -> dict[str, Any] | None:
    """The resume point of a run in ``run_dir`` that was cut off (a point, no metrics.json)
    and trained the config ``cfg`` on the sb3 backend; None where there is none, or the
    folder's run trained another config (said on stdout: that run starts afresh). The
    benchmarks train a run with this: a grid killed in the middle of a run resumes it."""
    import yaml

    run_dir = Path(run_dir)
    if not (run_dir / RESUME_FILE).is_file() or (run_dir / "metrics.json").is_file():
        return None
    if (cfg.get("backend") or "sb3") != "sb3":  # (the sbx backend is not resumed)
        return None
    try:
        theirs = yaml.safe_load((run_dir / "config.yaml").read_text())
    except (OSError, yaml.YAMLError):
        theirs = None
    if theirs != yaml.safe_load(yaml.safe_dump(cfg)):
        print(f"{run_dir}: cut off, but with another config: trained afresh", flush=True)
        return None
    state = read(run_dir)
    print(f"{run_dir}: cut off at step {state['num_timesteps']}: resumed", flush=True)
    return state


def restore_model(cls: Any, state: dict[str, Any], venv: VecEnv) -> Any:
    """The model of a resume point, on ``venv`` (the training env built again), with its
    replay buffer and ``venv``'s layers as they were."""
    # force_reset=False: SB3 would drop the last observations and reset the env
    model = cls.load(io.BytesIO(state["model"]), env=venv, device="cpu", force_reset=False)
    if state["replay_buffer"] is not None:
        model.load_replay_buffer(io.BytesIO(state["replay_buffer"]))
    layers = _chain(model.get_env())
    if len(layers) != len(state["layers"]):
        raise ValueError("the run's training env is not the one its resume point was taken in")
    for layer, s in zip(layers, state["layers"], strict=True):
        _set_layer_state(layer, s)
    return model


class Resumed(BaseCallback):
    """At the resumed run's first rollout start (after its gSDE noise was drawn again), the
    random streams and the noise as the resume point had them, and the evaluator's state."""

    def __init__(self, state: dict[str, Any], evaluator: Any) -> None:
        super().__init__()
        self.state, self.evaluator, self.done = state, evaluator, False

    def _on_training_start(self) -> None:
        _set_evaluator_state(self.evaluator, self.state["evaluator"])

    def _on_rollout_start(self) -> None:
        if not self.done:
            _set_rng(self.state["rng"])
            _set_noise(self.model, self.state["noise"])
            self.done = True

    def _on_step(self) -> bool:
        return True
