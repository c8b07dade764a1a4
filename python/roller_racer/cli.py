"""The ``roller-racer`` command."""

from __future__ import annotations

import argparse
import sys

import numpy as np


def _demo(args: argparse.Namespace) -> int:
    """Drives the env with the family (5) gait and prints the distance covered."""
    from roller_racer.env import RollerRacerEnv
    from roller_racer.gaits import NSharpGait

    env = RollerRacerEnv(reset_noise_scale=0.0)
    gait = NSharpGait(args.alpha, args.N, args.T, dt=env.dt)
    obs, info = env.reset(seed=args.seed)
    start = np.array([info["x"], info["y"]])
    state = None
    steps = int(round(args.seconds / env.dt))
    report_every = max(1, int(round(10.0 / env.dt)))
    print(
        f"Driving RollerRacer-v0 for {args.seconds:g} s with the family (5) gait "
        f"N = {args.N}, alpha = {args.alpha}, T = {args.T} s"
    )
    for k in range(1, steps + 1):
        action, state = gait.predict(obs, state)
        obs, _, terminated, _, info = env.step(action)
        if terminated:
            print("numerical failure", file=sys.stderr)
            return 1
        if k % report_every == 0:
            print(f"  t = {k * env.dt:5.1f} s   P = ({info['x']:+.3f}, {info['y']:+.3f}) m")
    end = np.array([info["x"], info["y"]])
    dist = float(np.linalg.norm(end - start))
    print(
        f"Distance covered in {args.seconds:g} s: {dist:.3f} m "
        f"(mean speed {dist / args.seconds:.3f} m/s)"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="roller-racer", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="drive the env with an analytic gait")
    demo.add_argument("--seconds", type=float, default=60.0)
    demo.add_argument("--alpha", type=float, default=0.8)
    demo.add_argument("--N", type=int, default=2)
    demo.add_argument("--T", type=float, default=1.0)
    demo.add_argument("--seed", type=int, default=0)
    demo.set_defaults(func=_demo)
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    raise SystemExit(main())
