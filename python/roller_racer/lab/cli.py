"""The ``roller-racer`` command: demo, optimum, throughput (or bench: the env's speed), soak,
and train, compare, reproduce, tune, zoo-config, robustness, adaptive, teacher, benchmark (the
RL benchmark: learning over many seeds), rllib."""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

T = TypeVar("T")


class UserError(Exception):
    """A mistake in what the user asked for (a missing file, a bad value): the command
    prints it as one line on stderr and exits with status 2, before any work starts."""


def _writable_dir(folder: Path, flag: str, path: str | Path) -> None:
    """That the command will be able to make ``folder`` and write in it: its first existing
    ancestor is a folder with write permission. Nothing is made here, so a command whose
    later output is refused has left nothing behind."""
    p = folder.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    if not p.is_dir():
        raise UserError(f"{flag} {path}: cannot write there ({p} is a file, not a folder)")
    if not os.access(p, os.W_OK | os.X_OK):
        raise UserError(f"{flag} {path}: cannot write there (no write permission in {p})")


def output_dir(path: str | Path, flag: str) -> Path:
    """An output folder, made now (with its parents) so that one the command cannot write
    is a UserError before any work starts rather than a traceback after it."""
    _writable_dir(Path(path), flag, path)
    return Path(path)


def output_file(path: str | Path, flag: str) -> Path:
    """An output file: its folder is made and checked as ``output_dir`` does, and the path
    must not be a folder."""
    p = Path(path)
    if p.is_dir():
        raise UserError(f"{flag} {path}: is a folder, not a file")
    _writable_dir(p.parent, flag, path)
    return p


class Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr (exit status 2), as every other
    user error of the command is."""

    def error(self, message: str) -> typing.NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def _number(kind: type, name: str, low: float | None, strict: bool) -> Any:
    """An argparse type: a finite number of ``kind`` above ``low`` (strictly if ``strict``)."""

    def convert(text: str) -> Any:
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected {'an integer' if kind is int else 'a number'}, got {text!r}"
            ) from None
        if not np.isfinite(v):
            raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
        if low is not None and (v <= low if strict else v < low):
            raise argparse.ArgumentTypeError(
                f"must be {'>' if strict else '>='} {low:g}, got {v:g}"
            )
        return v

    convert.__name__ = name
    return convert


finite = _number(float, "finite", None, False)
positive = _number(float, "positive", 0.0, True)
nonnegative = _number(float, "nonnegative", 0.0, False)
count = _number(int, "count", 1, False)
natural = _number(int, "natural", 0, False)


def parse_dataclass(
    cls: type[T], argv: list[str] | None = None, doc: str | None = None, command: str | None = None
) -> T:
    """Parses command-line flags into the dataclass ``cls`` (CleanRL-style Args): one
    ``--flag`` per field, its type from the annotation (``X | None`` accepts ``none``), its
    help from the docstring under the field."""
    import ast
    import inspect

    helps: dict[str, str] = {}
    try:
        body = ast.parse(inspect.getsource(cls)).body[0].body  # type: ignore[attr-defined]
        for a, b in zip(body, body[1:], strict=False):
            if isinstance(a, ast.AnnAssign) and isinstance(b, ast.Expr):
                if isinstance(b.value, ast.Constant) and isinstance(a.target, ast.Name):
                    helps[a.target.id] = str(b.value.value)
    except (OSError, TypeError, IndexError):
        pass
    hints = typing.get_type_hints(cls)
    command = command or cls.__module__.rpartition(".")[2]  # roller_racer.lab.train -> "train"
    parser = Parser(
        prog=f"roller-racer {command}",
        description=doc,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        hint = hints[f.name]
        args = typing.get_args(hint)
        optional = (typing.get_origin(hint) in (typing.Union, types.UnionType)) and type(
            None
        ) in args
        base = next((a for a in args if a is not type(None)), hint) if optional else hint
        positional = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        flag = f.name if positional else "--" + f.name.replace("_", "-")
        default = None if positional else f.default
        # argparse %-formats help strings: a literal % (as in "+-10%") must be doubled
        text = f"{helps.get(f.name, '')} (default: {default})".replace("%", "%%")
        if base is bool:
            parser.add_argument(
                flag, action=argparse.BooleanOptionalAction, default=default, help=text
            )
            continue

        check = _CHECKS.get((base, f.name), _CHECKS.get((base, "")))

        def convert(v: str, base: Any = base, optional: bool = optional, check: Any = check) -> Any:
            if optional and v.lower() == "none":
                return None
            if check is not None:
                return check(v)
            try:
                return base(v)
            except ValueError:
                raise argparse.ArgumentTypeError(f"expected {base.__name__}, got {v!r}") from None

        if positional:
            parser.add_argument(flag, type=convert, help=helps.get(f.name, "").replace("%", "%%"))
        else:
            parser.add_argument(flag, type=convert, default=default, help=text, dest=f.name)
    return cls(**vars(parser.parse_args(argv)))


# The checks of dataclass flags by (type, field name); (type, "") for every field of a type.
# Counts (timesteps, envs, threads) are >= 1, seeds >= 0, times > 0, every float finite.
_CHECKS: dict[tuple[Any, str], Any] = {
    (float, ""): finite,
    (int, ""): natural,
    (int, "total_timesteps"): count,
    (int, "num_envs"): count,
    (int, "torch_threads"): count,
    (int, "heartbeat"): count,
    (int, "jobs"): count,
    (float, "phase_clock"): positive,
    (float, "seconds"): positive,
    (float, "tail"): positive,
    (float, "gif_seconds"): nonnegative,
    (int, "points"): count,
    (float, "alpha_max"): positive,
    (float, "period"): positive,
    (int, "vehicles"): count,
    (float, "spread"): nonnegative,
}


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


def _optimum(args: argparse.Namespace) -> int:
    """Prints both bounds under the limits: the best family (5) gait and the optimal-control
    bound over every gait the drive can make (its closed form and, with CasADi, the
    collocation), with what binds."""
    from roller_racer import analysis
    from roller_racer.params import Limits

    limits = Limits(
        **{
            k: v
            for k, v in (
                ("phi_max", args.phi_max),
                ("phid_max", args.phid_max),
                ("phidd_max", args.phidd_max),
            )
            if v is not None
        }
    )
    w = args.ctrl_cost_weight
    print(
        f"Limits: |phi| <= {limits.phi_max:g} rad, |phid| <= {limits.phid_max:g} rad/s, "
        f"|phidd| <= {limits.phidd_max:g} rad/s^2; dynamics {args.dynamics}"
    )
    opt = analysis.optimize_family(
        limits=limits, T=args.T, N_max=args.N_max, dynamics=args.dynamics
    )
    period = "free" if args.T is None else f"T = {args.T:g} s"
    print(
        f"Best family (5) gait ({period}, N <= {args.N_max}): N = {opt['N']}, "
        f"alpha = {opt['alpha']:.4f} rad, T = {opt['T']:.4f} s, k_x = {opt['speed']:.4f} m/s; "
        f"binding limits: {', '.join(opt['binding']) or 'none'}"
    )
    s = analysis.optimal_stroke(limits=limits, ctrl_cost_weight=w, dynamics=args.dynamics)
    cost = f", reward rate {s['reward_rate']:.4f}" if w else ""
    print(
        f"Best stroke gait (closed form): A = {s['amplitude']:.4f} rad, cruise rate "
        f"{s['rate']:.3f} rad/s, T = {s['T']:.4f} s, k_x = {s['speed']:.4f} m/s{cost}; "
        f"binding limits: {', '.join(s['binding'])}"
    )
    if args.no_collocation:
        return 0
    try:
        g = analysis.optimal_gait(
            limits=limits, dynamics=args.dynamics, ctrl_cost_weight=w, mesh=args.mesh
        )
    except ImportError as e:
        print(f"Optimal-control bound (collocation): skipped, {e}")
        return 0
    print(
        f"Optimal-control bound (collocation, {g.mesh} intervals, {g.solve_seconds:.0f} s): "
        f"{g.summary()}"
    )
    print(
        f"Family (5) optimum / bound = {opt['speed'] / g.speed:.4f}; "
        f"stroke closed form / bound = {s['speed'] / g.speed:.6f}"
    )
    return 0


def _throughput(args: argparse.Namespace) -> int:
    """Prints the throughput table (kernel, Python API, NumPy) and optionally its JSON."""
    from roller_racer.lab import throughput

    if args.json is not None:
        output_file(args.json, "--json")
    throughput.main(args.json, args.seconds)
    return 0


def _rss_mib() -> float:
    import os

    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def _soak(args: argparse.Namespace) -> int:
    """Steps a vector env (auto-resetting at its 1000-step episodes) for a fixed number of
    env steps, checking the invariants (|phi| <= phi_max, finite observations) at every call
    and sampling resident memory and open file descriptors 100 times. With ``--mix`` every
    tenth call also resets the batch with a new seed, renders it, or takes and restores its
    state (a benchmark's loop). After a warm-up of a tenth of the run, the least-squares
    slope of each over the env steps is extrapolated to 10^8 steps and to 24 hours at the
    run's own speed."""
    import time

    from roller_racer.env import RollerRacerVectorEnv

    if args.json is not None:
        output_file(args.json, "--json")
    n = args.num_envs
    env = RollerRacerVectorEnv(num_envs=n, render_mode="rgb_array" if args.mix else None)
    obs, _ = env.reset(seed=args.seed)
    calls = max(1, int(args.steps) // n)
    rng = np.random.default_rng(args.seed)
    actions = rng.uniform(-1, 1, size=(64, n, 1)).astype(np.float32)
    phi_max = np.float32(env.limits.phi_max)
    every = max(1, calls // 100)
    # (env steps, seconds, RSS MiB, fds), allocated before the run so as not to grow in it
    samples = np.zeros((calls // every, 4))
    taken = 0
    mode = "with resets, renders and set_state" if args.mix else "stepping only"
    print(f"soak: {calls * n:.3g} env steps, {n} envs, {calls} step calls, {mode}")
    t0 = time.perf_counter()
    for k in range(calls):
        obs, r, *_ = env.step(actions[(k // 25) % 64])
        if not (np.all(np.abs(obs[:, 0]) <= phi_max) and np.all(np.isfinite(obs))):
            print(f"invariant broken at call {k}", file=sys.stderr)
            return 1
        if args.mix and k % 10 == 9:
            what = (k // 10) % 3
            if what == 0:
                env.reset(seed=args.seed + k)
            elif what == 1:
                env.render()
            else:
                env.set_state(env.get_state())
        if (k + 1) % every == 0:
            samples[taken] = ((k + 1) * n, time.perf_counter() - t0, _rss_mib(), _open_fds())
            taken += 1
            if taken % 10 == 0:
                st, el, rss, fds = samples[taken - 1]
                print(
                    f"  {st:>12.4g} steps  {el:6.1f} s  {st / el / 1e6:6.2f} M steps/s  "
                    f"RSS {rss:7.1f} MiB  {fds:.0f} open fds"
                )
    seconds = time.perf_counter() - t0
    warm = samples[samples[:, 0] > 0.1 * calls * n]
    if len(warm) == 0:
        warm = samples
    steps = warm[:, 0]
    out: dict[str, Any] = {
        "env": "RollerRacerVectorEnv",
        "num_envs": n,
        "env_steps": calls * n,
        "mix": bool(args.mix),
        "seconds": seconds,
        "steps_per_second": calls * n / seconds,
        "samples": [
            {"steps": int(x[0]), "seconds": x[1], "rss_mib": x[2], "fds": int(x[3])}
            for x in samples.tolist()
        ],
    }
    rate = out["steps_per_second"]
    for key, i in (("rss_mib", 2), ("fds", 3)):
        y = warm[:, i]
        slope = float(np.polyfit(steps, y, 1)[0]) if len(warm) > 1 else 0.0  # per env step
        out[key] = {
            "after_warm_up": float(y[0]),
            "end": float(y[-1]),
            "slope_per_1e7_steps": slope * 1e7,
            "at_1e8_steps": float(y[-1] + slope * max(0.0, 1e8 - calls * n)),
            "at_24_hours": float(y[-1] + slope * rate * max(0.0, 86400 - seconds)),
        }
    r, f = out["rss_mib"], out["fds"]
    print(
        f"after warm-up: RSS {r['after_warm_up']:.1f} -> {r['end']:.1f} MiB "
        f"(slope {r['slope_per_1e7_steps']:+.3f} MiB per 10^7 steps; at 10^8 steps "
        f"{r['at_1e8_steps']:.1f} MiB, after 24 h {r['at_24_hours']:.1f} MiB); open fds "
        f"{f['after_warm_up']:.0f} -> {f['end']:.0f} (slope {f['slope_per_1e7_steps']:+.3f} "
        "per 10^7 steps)"
    )
    if args.json is not None:
        from roller_racer import files

        files.write_json(args.json, out, indent=1)
    return 0


def _tasks(args: argparse.Namespace) -> int:
    """The task registry's table (``roller_racer.tasks.table``), printed, or written into the
    section ``tasks-table`` of each page of ``--write``."""
    from roller_racer import tasks
    from roller_racer.sections import fill_page

    text = tasks.table()
    if not args.write:
        print(text)
    for page in args.write:
        fill_page(Path(page), {"tasks-table": text})
        print(f"wrote the tasks' table into {page}")
    return 0


# the commands that run a module's main, with the module and the extra it needs
_SCRIPTS = {
    "train": ("train", "train", "train a policy with stable-baselines3 (roller_racer.lab.train)"),
    "compare": (
        "compare",
        "train",
        "report a trained run against the bounds (roller_racer.lab.compare)",
    ),
    "reproduce": (
        "reproduce",
        "train",
        "the paper's Fig. 3 and experiment table (roller_racer.lab.reproduce)",
    ),
    "tune": ("tune", "tune", "hyper-parameter search with Optuna (roller_racer.lab.tune)"),
    "zoo-config": ("agents", "train", "a training config as an rl-zoo3 hyper-parameter file"),
    "robustness": (
        "robustness",
        "train",
        "a policy on many vehicles around Table II, each against its own bound",
    ),
    "adaptive": (
        "adaptive",
        "train",
        "train the adaptive stroke: an identifier of each vehicle's best stroke",
    ),
    "teacher": (
        "teacher",
        "train",
        "train a PPO teacher on the vehicle's parameters and its student on observations",
    ),
    "benchmark": ("benchmark", "benchmark", "every algorithm over many seeds, against the bound"),
    "rllib": (
        "rllib",
        "rllib",
        "PPO with Ray RLlib on the native vector env (roller_racer.lab.rllib)",
    ),
}


def _run_module(name: str, argv: list[str]) -> int:
    """Runs the ``main`` of a command's module (train, compare, ...: see ``_SCRIPTS``)."""
    import importlib

    module_name, extra, _ = _SCRIPTS[name]
    try:
        module = importlib.import_module(f"roller_racer.{module_name}")
    except ImportError as e:
        hint = f'install the {extra} extra: pip install "roller-racer[{extra}]"'
        print(f"roller-racer {name}: {e}; {hint}", file=sys.stderr)
        return 2
    from roller_racer.files import FolderLocked

    try:
        module.main(argv)
    except (UserError, ValueError, FolderLocked) as e:
        return _refused(name, e)
    return 0


def _refused(command: str, e: Exception) -> int:
    """A UserError, or a library's refusal of an argument (a ValueError, the project's
    convention for bad arguments), as the command's one-line error (exit status 2).
    ROLLER_RACER_TRACEBACK=1 shows the traceback of a ValueError instead."""
    if isinstance(e, ValueError) and os.environ.get("ROLLER_RACER_TRACEBACK"):
        raise e
    text = " ".join(str(e).split())  # one line
    print(f"roller-racer {command}: error: {text}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = Parser(prog="roller-racer", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="drive the env with an analytic gait")
    demo.add_argument("--seconds", type=positive, default=60.0)
    demo.add_argument("--alpha", type=finite, default=0.8)
    demo.add_argument("--N", type=count, default=2)
    demo.add_argument("--T", type=positive, default=1.0)
    demo.add_argument("--seed", type=natural, default=0)
    demo.set_defaults(func=_demo)
    opt = sub.add_parser(
        "optimum", help="both bounds: the family (5) optimum and the optimal-control bound"
    )
    opt.add_argument("--T", type=positive, default=None, help="fixed period (default: free)")
    opt.add_argument("--N-max", dest="N_max", type=count, default=8)
    opt.add_argument("--dynamics", default="derived", choices=["derived", "printed"])
    opt.add_argument("--phi-max", dest="phi_max", type=positive, default=None)
    opt.add_argument("--phid-max", dest="phid_max", type=positive, default=None)
    opt.add_argument("--phidd-max", dest="phidd_max", type=positive, default=None)
    opt.add_argument("--ctrl-cost-weight", dest="ctrl_cost_weight", type=nonnegative, default=0.0)
    opt.add_argument("--mesh", type=count, default=400, help="collocation intervals")
    opt.add_argument(
        "--no-collocation", action="store_true", help="only the closed forms (no CasADi)"
    )
    opt.set_defaults(func=_optimum)
    # the env's speed; "benchmark" is the RL benchmark (learning, over seeds)
    speed = sub.add_parser(
        "throughput", aliases=["bench"], help="env-steps/s: kernel, Python API and NumPy"
    )
    speed.add_argument("--json", default=None, help="also write the figures to this file")
    speed.add_argument("--seconds", type=positive, default=1.0, help="time per measurement")
    speed.set_defaults(func=_throughput)
    soak = sub.add_parser("soak", help="a long bounded run: resident memory, open files")
    soak.add_argument("--steps", type=positive, default=1e8)
    soak.add_argument("--num-envs", type=count, default=4096)
    soak.add_argument("--seed", type=natural, default=0)
    soak.add_argument(
        "--mix", action="store_true", help="also reset, render and set_state every tenth call"
    )
    soak.add_argument("--json", default=None, help="also write the figures to this file")
    soak.set_defaults(func=_soak)
    tasks = sub.add_parser("tasks", help="the registered tasks: the registry's table")
    tasks.add_argument(
        "--write", nargs="+", default=[], metavar="PAGE", help="fill the pages' tasks-table"
    )
    tasks.set_defaults(func=_tasks)
    for name, (_, _, text) in _SCRIPTS.items():
        sub.add_parser(name, help=text, add_help=False)
    if argv and argv[0] in _SCRIPTS:
        return _run_module(argv[0], argv[1:])
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (UserError, ValueError) as e:
        return _refused(args.command, e)


if __name__ == "__main__":
    raise SystemExit(main())
