"""RLlib's sampling and learning throughput with 1, 2 and 4 env runners (issue #30, item 2).

Each setting is `roller-racer rllib` (the shipped config) for ``--iterations`` iterations of
16 envs in all (1 x 16, 2 x 8, 4 x 4: the same 8192-step batch, so the same learning work per
iteration), on a local Ray with a logical CPU per runner (4 runners on a 2-core machine share
the cores: the table says how many the machine has). Per iteration, after the first: the
sampling time (RLlib's ``env_runners/sample`` timer) and the rest of the iteration (the
learner's update and the weights' sync). One JSON file per setting in
``training/experiments/rllib-throughput/``, the table into docs/scale-out.md's section
``rllib-throughput``; all settings in one run, one after another, so that they compare.

    python training/rllib_throughput.py --iterations 10      (in the rllib environment)
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "training" / "experiments" / "rllib-throughput"
PAGE = ROOT / "docs" / "scale-out.md"
SETTINGS = ((1, 16), (2, 8), (4, 4))


def measure(runners: int, envs: int, iterations: int) -> dict:
    from roller_racer.lab import rllib
    from roller_racer.lab.grid import machine

    with tempfile.TemporaryDirectory() as out:
        argv = ["--iterations", str(iterations), "--num-env-runners", str(runners)]
        argv += ["--num-envs-per-env-runner", str(envs), "--num-cpus", str(max(2, runners))]
        argv += ["--eval-seconds", "70", "--out", out]
        m = rllib.main(argv)
    h = m["history"][1:]  # the first iteration builds and warms up
    steps = runners * envs * 512
    sample = np.array([r["sample_seconds"] for r in h])
    rest = np.array([r["iteration_seconds"] for r in h]) - sample
    return {
        "env": rllib.ENV_NORMALIZED,
        "backend": "rllib",
        "num_env_runners": runners,
        "num_envs_per_env_runner": envs,
        "iterations": iterations,
        "steps_per_iteration": steps,
        "median_iteration_seconds": float(np.median(sample + rest)),
        "median_sample_seconds": float(np.median(sample)),
        "median_learn_seconds": float(np.median(rest)),
        "env_steps_per_second": steps / float(np.median(sample + rest)),
        "sampling_env_steps_per_second": steps / float(np.median(sample)),
        "machine": machine(),
    }


def report() -> None:
    from roller_racer.sections import fill_page

    rows = [
        "| env runners x envs | iteration (s) | sampling (s) | learning and sync (s) |"
        " env steps/s overall | env steps/s while sampling | machine |",
        "|---|---:|---:|---:|---:|---:|---|",
    ]
    for runners, envs in SETTINGS:
        path = RESULTS / f"runners_{runners}.json"
        if not path.is_file():
            continue
        r = json.loads(path.read_text())
        rows.append(
            f"| {runners} x {envs} | {r['median_iteration_seconds']:.2f} | "
            f"{r['median_sample_seconds']:.2f} | {r['median_learn_seconds']:.2f} | "
            f"{r['env_steps_per_second']:,.0f} | {r['sampling_env_steps_per_second']:,.0f} | "
            f"{r['machine']['cpu']}, {r['machine']['cores']} cores |"
        )
    fill_page(PAGE, {"rllib-throughput": "\n".join(rows)})
    print(f"wrote {PAGE}")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=10)
    ap.add_argument("--report-only", action="store_true")
    args = ap.parse_args(argv)
    if not args.report_only:
        from roller_racer.files import write_json

        for runners, envs in SETTINGS:
            r = measure(runners, envs, args.iterations)
            write_json(RESULTS / f"runners_{runners}.json", r)
            print(
                f"[throughput] {runners} x {envs}: {r['env_steps_per_second']:,.0f} env steps/s, "
                f"sampling {r['sampling_env_steps_per_second']:,.0f}/s",
                flush=True,
            )
    report()


if __name__ == "__main__":
    main()
