"""Where a training run's seconds go, on SB3 and on SBX (issue #31, item 3).

Runs ``roller-racer train`` on a config (default: the package's sac.yaml) with timers
around the parts of SB3's loop, which SBX's algorithms share: the env (the native VecEnv's
step), the policy's actions while collecting (``_sample_action`` of an off-policy
algorithm; PPO's forward pass is inside its ``collect_rollouts`` and is not split here),
the replay buffer's writes, the gradient steps (the algorithm's ``train``), the
evaluations, the checkpoints, and the logger's dumps. The timers wrap the classes'
methods, not the model, so nothing of them is saved with it. One JSON file per run in
``training/experiments/profile/``; ``--report`` puts the table of every file there into
docs/performance.md's section ``learner-profile``.

    python training/profile_run.py --backend sb3 --seed 0
    python training/profile_run.py --backend sbx --seed 0
    python training/profile_run.py --report
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "training" / "experiments" / "profile"
PAGE = ROOT / "docs" / "performance.md"


class Timers:
    """Seconds and calls of each wrapped method, by part."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self.first: dict[str, float] = {}  # each part's first call (SBX's compiles its jit)
        self._undo: list[Callable[[], None]] = []
        self._inside = 0

    def wrap(self, cls: type, name: str, part: str) -> None:
        inner = cls.__dict__[name]
        fn = inner.__func__ if isinstance(inner, staticmethod | classmethod) else inner
        timers = self

        def timed(*args: Any, **kwargs: Any) -> Any:
            t = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                dt = time.perf_counter() - t
                timers.seconds[part] = timers.seconds.get(part, 0.0) + dt
                timers.calls[part] = timers.calls.get(part, 0) + 1
                timers.first.setdefault(part, dt)

        setattr(cls, name, timed)
        self._undo.append(lambda: setattr(cls, name, inner))

    def undo(self) -> None:
        for f in reversed(self._undo):
            f()


def run(backend: str, seed: int, config: str | None, total: int | None) -> dict[str, Any]:
    import torch
    from stable_baselines3.common.buffers import ReplayBuffer
    from stable_baselines3.common.callbacks import CheckpointCallback
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    from roller_racer.lab import train as train_mod
    from roller_racer.lab.agents import backend_of
    from roller_racer.lab.grid import machine
    from roller_racer.sb3 import algorithm_class

    argv = ["--backend", backend, "--seed", str(seed)]
    argv += ["--config", config] if config else ["--algo", "sac"]
    if total is not None:
        argv += ["--total-timesteps", str(total)]
    args = train_mod.parse_dataclass(train_mod.Args, argv, train_mod.__doc__)
    cfg = train_mod.load_config(args)
    env_kwargs = train_mod._check_config(cfg)
    torch.set_num_threads(args.torch_threads)
    cls = algorithm_class(cfg["algo"], backend_of(cfg))
    timers = Timers()
    timers.wrap(cls, "train", "gradient steps")
    if issubclass(cls, OffPolicyAlgorithm):
        timers.wrap(OffPolicyAlgorithm, "_sample_action", "actions while collecting")
        buffers: list[type] = [ReplayBuffer, *ReplayBuffer.__subclasses__()]  # NStepReplayBuffer
        for c in buffers:
            if "add" in c.__dict__:
                timers.wrap(c, "add", "replay buffer writes")
    timers.wrap(train_mod.SteadySpeedEval, "evaluate", "evaluations")
    timers.wrap(CheckpointCallback, "_on_step", "checkpoints")
    timers.wrap(Logger, "dump", "logging")
    run_dir = ROOT / "runs" / "profile" / f"{cfg['algo']}_{backend}_{seed}"
    try:
        m = train_mod.train(cfg, env_kwargs, run_dir, seed)
    finally:
        timers.undo()
    parts = dict(timers.seconds)
    parts["env"] = m["timing"]["env_seconds"]
    # the evaluations during training (train's own figure: the timer also saw the final one)
    parts["evaluations"] = m["timing"]["eval_seconds"]
    # (the parts do not overlap: each is a call the loop makes between the others)
    rest = m["train_seconds"] - sum(parts.values())
    out = {
        "backend": backend,
        "env": m["env"],
        "algo": cfg["algo"],
        "config": cfg["config_file"],
        "seed": seed,
        "total_timesteps": m["total_timesteps"],
        "train_seconds": m["train_seconds"],
        "parts": parts,
        "calls": timers.calls,
        "first_update_seconds": timers.first.get("gradient steps"),
        "rest": rest,
        "gradient_steps": m["timing"]["gradient_steps"],
        "gradient_steps_per_second": m["timing"]["gradient_steps_per_second"],
        "best_steady_speed": m["best_steady_speed"],
        "machine": machine(),
    }
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{cfg['algo']}_{backend}_{seed}.json"
    path.write_text(json.dumps(out, indent=2))
    print(f"wrote {path}")
    for k, v in sorted(parts.items(), key=lambda kv: -kv[1]):
        print(f"  {k:28s} {v:8.1f} s  {100 * v / m['train_seconds']:5.1f}%")
    print(f"  {'the rest':28s} {rest:8.1f} s  {100 * rest / m['train_seconds']:5.1f}%")
    return out


ORDER = (
    "gradient steps",
    "actions while collecting",
    "replay buffer writes",
    "env",
    "evaluations",
    "checkpoints",
    "logging",
)


def report() -> None:
    from roller_racer.sections import fill_page

    runs = [json.loads(p.read_text()) for p in sorted(RESULTS.glob("*.json"))]
    head = " | ".join(f"{k} (s, %)" for k in ORDER)
    rows = [
        f"| run | env steps | learn() s | {head} | the rest (s, %) | first update s |"
        " gradient steps/s | machine |",
        "|---|---:|---:|" + "---:|" * (len(ORDER) + 3) + "---|",
    ]
    for r in runs:
        total = r["train_seconds"]
        cells = []
        for k in ORDER:
            v = r["parts"].get(k)
            cells.append("-" if v is None else f"{v:.1f} ({100 * v / total:.0f}%)")
        m = r["machine"]
        first = "-" if r.get("first_update_seconds") is None else f"{r['first_update_seconds']:.2f}"
        rows.append(
            f"| {r['algo']}, {r['backend']}, seed {r['seed']} | {r['total_timesteps']:,} | "
            f"{total:.0f} | {' | '.join(cells)} | {r['rest']:.1f} ({100 * r['rest'] / total:.0f}%) "
            f"| {first} | {r['gradient_steps_per_second']:.0f} | {m['cpu']}, {m['cores']} cores |"
        )
    fill_page(PAGE, {"learner-profile": "\n".join(rows)})
    print(f"wrote {PAGE}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--backend", default="sb3", choices=("sb3", "sbx"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--config", default=None, help="a train config (default: sac.yaml)")
    p.add_argument("--total-timesteps", type=int, default=None)
    p.add_argument("--report", action="store_true", help="only write the table")
    a = p.parse_args()
    if a.report:
        report()
        return
    run(a.backend, a.seed, a.config, a.total_timesteps)


if __name__ == "__main__":
    main()
