"""The rllib-ppo benchmark's models driven again from several starts (issue #30, item 2).

Two of the entry's five runs had evaluations at 0 of the bound after they had reached it
(seed 4's final evaluation among them), between evaluations at 1.000. An evaluation is one
episode of the deterministic policy from rest, with the env's reset noise drawn anew each
time. This script evaluates each run's `best` and `final` checkpoints ``--evaluations``
times (each a new draw of the reset noise) and counts the episodes that reach 0.99 of the
bound: whether the zeros come from the start and not from the policy changing. One JSON
file per run in ``training/experiments/rllib-restarts/``, the table into
docs/scale-out.md's section ``rllib-restarts``.

    python training/rllib_restarts.py --seeds 1-4 --evaluations 8     (in the rllib environment)
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "training" / "experiments" / "rllib-restarts"
RUNS = ROOT / "runs" / "benchmark" / "rllib-ppo"
PAGE = ROOT / "docs" / "scale-out.md"


def measure(seed: int, evaluations: int) -> dict:
    import ray

    from roller_racer.analysis import bound_of
    from roller_racer.lab import rllib
    from roller_racer.lab.grid import init_ray, machine

    kx = bound_of({})
    out: dict = {
        "env": "RollerRacer-v0",
        "backend": "rllib",
        "entry": "rllib-ppo",
        "seed": seed,
        "evaluations": evaluations,
        "machine": machine(),
    }
    init_ray(num_cpus=2)  # a Ray of its own, on loopback
    try:
        for which in ("best", "final"):
            algo = rllib.ppo_config(seed=seed).build_algo()
            algo.restore_from_path(str((RUNS / f"seed_{seed}" / which).resolve()))
            scores = [rllib.evaluate(algo) / kx for _ in range(evaluations)]
            algo.stop()
            out[which] = scores
            print(f"[restarts] seed {seed} {which}: " + " ".join(f"{s:.3f}" for s in scores))
    finally:
        ray.shutdown()
    return out


def report() -> None:
    from roller_racer.sections import fill_page

    rows = [
        "| seed | checkpoint | episodes | at >= 0.99 of the bound | below 0.5 | scores |",
        "|---:|---|---:|---:|---:|---|",
    ]
    for path in sorted(RESULTS.glob("seed_*.json")):
        r = json.loads(path.read_text())
        for which in ("best", "final"):
            s = np.array(r[which])
            rows.append(
                f"| {r['seed']} | {which} | {len(s)} | {int((s >= 0.99).sum())} | "
                f"{int((s < 0.5).sum())} | {', '.join(f'{v:.3f}' for v in s)} |"
            )
    fill_page(PAGE, {"rllib-restarts": "\n".join(rows)})
    print(f"wrote {PAGE}")


def _seeds(text: str) -> list[int]:
    if "-" in text:
        lo, hi = text.split("-")
        return list(range(int(lo), int(hi) + 1))
    return [int(s) for s in text.split(",")]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1-4")
    ap.add_argument("--evaluations", type=int, default=8)
    ap.add_argument("--report-only", action="store_true")
    args = ap.parse_args(argv)
    if not args.report_only:
        from roller_racer.files import write_json

        for seed in _seeds(args.seeds):
            path = RESULTS / f"seed_{seed}.json"
            if path.is_file():  # resumes
                continue
            write_json(path, measure(seed, args.evaluations))
    report()


if __name__ == "__main__":
    main()
