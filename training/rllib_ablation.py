"""Which of RLlib's differences from SB3's PPO keep it from the bound (issue #30, item 1).

Each variant is `roller-racer rllib` with some of ``rllib.CHANGES`` made to RLlib's PPO: the
six together (``issue_six``), each one alone, and none (RLlib's PPO as it is, the config
shipped before the ablation); every variant runs 1.5M env steps (183 iterations of 16 envs x
512 steps) on 1 env runner, seed by seed. Resumable: a run whose result file is there is not
run again, and ``--commit`` commits each result file as it is written. ``--remeasure``
measures the results of before the evaluation's fix again from their checkpoints. The table
goes into docs/scale-out.md's section ``rllib-ablation``.

    python training/rllib_ablation.py --seeds 0,1 --commit      (in the rllib environment)
    python training/rllib_ablation.py --remeasure --commit
    python training/rllib_ablation.py --report-only
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "training" / "experiments" / "rllib"
PAGE = ROOT / "docs" / "scale-out.md"
ITERATIONS = 183  # 183 x 8192 = 1.5M env steps


def variants() -> dict[str, tuple[str, ...]]:
    """The six changes issue #30 names together, each change alone, and none (RLlib's PPO
    as it is, the config shipped before the ablation)."""
    from roller_racer.lab.rllib import CHANGES

    out: dict[str, tuple[str, ...]] = {"issue_six": tuple(CHANGES)}
    out |= {c: (c,) for c in CHANGES}
    return out | {"none": ()}


def run(variant: str, changes: tuple[str, ...], seed: int, runs: Path) -> dict[str, Any]:
    from roller_racer import analysis
    from roller_racer.lab import rllib
    from roller_racer.lab.grid import machine

    bound = analysis.optimal_stroke()["speed"]  # Table II's best stroke, the bound (m/s)

    argv = ["--iterations", str(ITERATIONS), "--seed", str(seed), "--num-cpus", "2"]
    argv += ["--out", str(runs / variant)]
    argv += ["--changes", ",".join(changes) or "none"]
    m = rllib.main(argv)
    return {
        "env": rllib.ENV_NORMALIZED if "normalize_reward" in changes else rllib.ENV,
        "backend": "rllib",
        "variant": variant,
        "changes": list(changes),
        "seed": seed,
        "iterations": ITERATIONS,
        "env_steps": m["env_steps"],
        "train_seconds": m["train_seconds"],
        "steady_speed": m["steady_speed"],
        "bound": bound,
        "of_bound": m["steady_speed"] / bound,
        "evaluation": EVALUATION,
        "checkpoint": str(runs / variant / str(seed) / "checkpoint"),
        "machine": machine(),
    }


#: the evaluation of every result: one episode of 200 s from rest, the speed over its last 60 s
EVALUATION = {"seconds": 200.0, "tail": 60.0}


def remeasure(path: Path) -> dict[str, Any] | None:
    """A result measured before the evaluation was fixed (RLlib had ignored the evaluation
    config: the speed was over [40, 100] s of a 100 s episode) measured again from its run's
    checkpoint with the fixed ``rllib.evaluate``; the first figure is kept beside it. None
    where its checkpoint is not on this machine."""
    import ray

    from roller_racer.lab import rllib
    from roller_racer.lab.grid import init_ray

    r = json.loads(path.read_text())
    ck = Path(r.get("checkpoint") or "/nonexistent")
    if not ck.is_dir():
        found = sorted(Path("runs").glob(f"rllib-ablation*/{r['variant']}/{r['seed']}/checkpoint"))
        if r["variant"] == "issue_six":  # (its runs' directory was named "all")
            found += sorted(Path("runs").glob(f"rllib-ablation*/all/{r['seed']}/checkpoint"))
        if not found:
            return None
        ck = found[0]
    init_ray(num_cpus=2)  # a Ray of its own, on loopback
    try:
        algo = rllib.ppo_config(seed=r["seed"], changes=tuple(r["changes"])).build_algo()
        algo.restore_from_path(str(ck.resolve()))
        speed = rllib.evaluate(algo)
        algo.stop()
    finally:
        ray.shutdown()
    first = {"steady_speed": r["steady_speed"], "of_bound": r["of_bound"], "episode_seconds": 100.0}
    r |= {"steady_speed": speed, "of_bound": speed / r["bound"], "evaluation": EVALUATION}
    r |= {"checkpoint": str(ck), "first_measurement": first}
    return r


def _first(r: dict[str, Any]) -> str:
    """The figure a result had before it was measured again ("-" where it was not)."""
    first = r.get("first_measurement")
    return f"{first['of_bound']:.3f}" if first else "-"


def report() -> None:
    from roller_racer.sections import fill_page

    rows = [
        "| variant | changes | seeds | steady speed (m/s), each seed | of the bound (median) |"
        " env steps | training s (median) | first figure, of the bound (100 s episode) |",
        "|---|---|---:|---|---:|---:|---:|---|",
    ]
    for variant, changes in variants().items():
        files = sorted((RESULTS / variant).glob("seed_*.json"))
        if not files:
            continue
        rs = [json.loads(f.read_text()) for f in files]
        speeds = ", ".join(f"{r['steady_speed']:.3f}" for r in rs)
        rows.append(
            f"| {variant} | {', '.join(changes) or '-'} | {len(rs)} | {speeds} | "
            f"{np.median([r['of_bound'] for r in rs]):.3f} | {rs[0]['env_steps']:,} | "
            f"{np.median([r['train_seconds'] for r in rs]):.0f} | "
            + (", ".join(_first(r) for r in rs))
            + " |"
        )
    fill_page(PAGE, {"rllib-ablation": "\n".join(rows)})
    print(f"wrote {PAGE}")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--variants", default=None, help="comma-separated (default: all)")
    ap.add_argument("--runs", default="runs/rllib-ablation")
    ap.add_argument("--commit", action="store_true")
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument(
        "--remeasure", action="store_true", help="measure the results of before the fix again"
    )
    args = ap.parse_args(argv)
    if args.remeasure:
        from roller_racer.files import write_json
        from roller_racer.lab.grid import commit

        for path in sorted(RESULTS.glob("*/seed_*.json")):
            if "evaluation" in json.loads(path.read_text()):
                continue
            r = remeasure(path)
            if r is None:
                print(f"[ablation] {path}: no checkpoint here, left as it is", flush=True)
                continue
            write_json(path, r)
            first = r["first_measurement"]["of_bound"]
            print(f"[ablation] {path}: {first:.3f} -> {r['of_bound']:.3f}", flush=True)
            if args.commit:
                commit(path, f"rllib ablation: {r['variant']} seed {r['seed']} measured again")
    elif not args.report_only:
        from roller_racer.files import write_json
        from roller_racer.lab.grid import commit

        chosen = variants()
        if args.variants:
            chosen = {v: chosen[v] for v in args.variants.split(",")}
        for seed in [int(s) for s in args.seeds.split(",")]:
            for variant, changes in chosen.items():
                path = RESULTS / variant / f"seed_{seed}.json"
                if path.is_file():
                    continue
                result = run(variant, changes, seed, Path(args.runs))
                write_json(path, result)
                print(f"[ablation] {variant} seed {seed}: {result['of_bound']:.3f}", flush=True)
                if args.commit:
                    commit(path, f"rllib ablation: {variant} seed {seed}")
    report()


if __name__ == "__main__":
    main()
