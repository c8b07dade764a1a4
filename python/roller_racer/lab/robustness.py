"""Robustness: a policy on many vehicles drawn around Table II, each against its own bound.

    roller-racer robustness training/agents/ppo/RollerRacer-v0_1 --spread 0.1 --vehicles 64

Draws ``vehicles`` vehicles with every Table II parameter within +-``spread`` (the env's
``domain_randomization``: vehicle i is the one ``RollerRacerEnv(domain_randomization=
spread).reset(seed=seed + i)`` draws), drives the policy on all of them at once in one
``RollerRacerVectorEnv`` (no time limit, so no redraw), and scores each vehicle's speed
against that vehicle's own bound: its best stroke gait, the kernel's closed form
(``analysis.optimal_stroke``, a fraction of a second per vehicle). That is the optimum over
every gait on the fast vehicles; on slow ones (below about 1 m/s, 7 of 58 at +-10%)
collocation finds other shapes, up to 2.3x faster (docs/robustness.md), and
``--collocation`` solves each vehicle's bound that way too (10-40 s per vehicle) and divides
by the larger. The hand-made gaits run on the same vehicles beside it:

- ``bang_bang_0.7``: the bang-bang feedback gait reversing at |phi| = 0.7 rad;
- ``nominal_stroke``: Table II's best stroke (the full stroke at the rate limit), the gait
  the nominal agent learned, on every vehicle;
- ``own_stroke``: each vehicle's own best stroke, tracked through the env: the bound's gait
  itself, so its score checks the measurement (it should be 1 to within the tracking).

**The measure.** The speed is the forward progress over the last ``tail`` seconds: the net
displacement of P projected on the mean heading of platform 1 over the tail (the mean of
psi, the centre of its swing), over ``tail``: the kernel's score (``info["score"]`` with
``score_from`` at the tail's start, over the configured vehicle's bound) in m/s. It is
signed: on
some vehicles every stroke drives the vehicle backwards (k_x < 0), and backwards is what
the env's reward (the speed along the mean heading) counts as negative. A gait whose
heading drifts gains nothing by going round: the displacement is a chord, and an arc
turning by an angle theta over the tail scores sinc(theta / 2) of its path speed (the drift
over the tail is reported per vehicle). This is the quantity the bound maximises (k_x, the
displacement along the mean of psi over a period whose heading returns). It differs from
the env's reward axis on a few vehicles: the reward's axis is a moving average of the
heading *vector*, and where platform 1 swings by more than about +-140 degrees each stroke
(on one vehicle in 64 at +-10%: +-210 degrees) that vector average points against the
centre of the swing, so that the reward pays as forward what the bound counts as backward.

**Vehicles with no forward gait.** Where the best forward stroke is slower than
``min_bound`` (m/s), the vehicle cannot be driven forward at any useful speed by a stroke
(collocation finds slow non-stroke gaits of 0.07-0.18 m/s on the two checked): such
vehicles are counted and listed, and left out of the score statistics, which would
otherwise divide by zero.

Prints and writes (``--out``, default <agent>/robustness_<spread>): the median, the 10th
percentile, the worst and the CVaR at 10% (the mean of the worst tenth) of the scores of
each policy, ``robustness.json`` with every vehicle, and ``robustness.png`` (the
distributions, and speed against bound vehicle by vehicle).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from roller_racer import BangBangFeedback, RollerRacerVectorEnv, analysis, files
from roller_racer.gaits import StrokeGait
from roller_racer.params import check_real
from roller_racer.tasks import EPISODE_SECONDS, TAIL_SECONDS

#: The hand-made gaits driven beside the policy, in the order they are reported.
GAITS = ("bang_bang_0.7", "nominal_stroke", "own_stroke")


@dataclass
class Args:
    agent: str
    """a run's folder (runs/<name>), an rl-zoo3 run's or a committed agent's
    (training/agents/ppo/RollerRacer-v0_1)"""
    which: str = "best"
    """best (the model the run kept by its eval.select: steady speed by default) or final"""
    spread: float = 0.1
    """relative spread of every Table II parameter (0.1: within +-10%)"""
    vehicles: int = 64
    """how many vehicles are drawn"""
    seed: int = 0
    """vehicle i is drawn by the reset with seed + i"""
    seconds: float = EPISODE_SECONDS
    """length of each run from rest (s)"""
    tail: float = TAIL_SECONDS
    """the speed is the forward progress over the last `tail` seconds over `tail`"""
    min_bound: float = 0.1
    """vehicles whose best forward stroke is slower than this (m/s) are left out of the scores"""
    collocation: bool = False
    """also solve each vehicle's bound by collocation over every gait (the optimal extra;
    10-40 s per vehicle) and divide by the larger of the two"""
    replicas: int = 0
    """drive the agent this many more times with rounding-level noise on its observations
    and report each statistic's range over the runs (a policy whose path depends on the
    last bits of its float32 outputs scores differently on another CPU)"""
    noise: float = 1e-6
    """the replicas' relative observation noise (1e-6: about 16 float32 ulps)"""
    out: str | None = None
    """where to write robustness.json and robustness.png (default: <agent>/robustness_<spread>)"""
    torch_threads: int = 1
    """torch threads (small MLPs run fastest on one)"""
    task: str | None = None
    """measure on a registered task's vehicles: its spread and its floor on the bound replace
    --spread and --min-bound (RollerRacerRandom-v0: +-10%, 0.1 m/s); an agent trained on
    another task is refused"""
    any_task: bool = False
    """with --task, measure an agent trained on another task all the same"""


def task_measure(task: str, trained_on: str, any_task: bool = False) -> dict[str, float]:
    """The spread and min_bound of a registered task's vehicles; a ValueError where the
    task is unknown, or the agent was trained on another one (unless ``any_task``)."""
    from roller_racer.tasks import TASKS

    if task not in TASKS:
        raise ValueError(f"--task must be one of {', '.join(TASKS)}, got {task!r}")
    if trained_on != task and not any_task:
        raise ValueError(
            f"the agent was trained on {trained_on}, not {task} (--any-task measures it there "
            "all the same)"
        )
    kw = TASKS[task].kwargs
    return {
        "spread": float(kw.get("domain_randomization") or 0.0),
        "min_bound": float(kw.get("min_bound", 0.1)),
    }


def draw(
    spread: float, vehicles: int, seed: int = 0, env_kwargs: dict[str, Any] | None = None
) -> list[dict[str, float]]:
    """The parameters of the ``vehicles`` vehicles the env draws with ``spread`` (vehicle i
    by the reset with seed + i)."""
    env = _envs(spread, vehicles, env_kwargs)
    env.reset(seed=seed)
    return [env.env_params(i) for i in range(vehicles)]


def _envs(spread: float, vehicles: int, env_kwargs: dict[str, Any] | None) -> RollerRacerVectorEnv:
    kw = {k: v for k, v in (env_kwargs or {}).items() if k != "domain_randomization"}
    return RollerRacerVectorEnv(vehicles, domain_randomization=spread, max_episode_steps=None, **kw)


def bounds(
    params: list[dict[str, float]], env_kwargs: dict[str, Any] | None = None
) -> list[dict[str, Any]]:
    """Each vehicle's best stroke (``analysis.best_strokes``)."""
    return analysis.best_strokes(params, env_kwargs)


def collocation_bounds(
    params: list[dict[str, float]],
    strokes: list[dict[str, Any]],
    env_kwargs: dict[str, Any] | None = None,
    min_bound: float = 0.1,
) -> list[float | None]:
    """The collocation optimum over every periodic gait (``analysis.optimal_gait``, the
    ``optimal`` extra; 10-40 s per vehicle) of each vehicle whose best stroke is at least
    ``min_bound``; None for the others."""
    kw = env_kwargs or {}
    limits, dynamics = kw.get("limits"), kw.get("dynamics", "derived")
    return [
        analysis.optimal_gait(p, limits, dynamics).speed if s["speed"] >= min_bound else None
        for p, s in zip(params, strokes, strict=True)
    ]


def drive(
    policy: analysis.Policy,
    spread: float,
    vehicles: int,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    seconds: float = EPISODE_SECONDS,
    tail: float = TAIL_SECONDS,
) -> dict[str, np.ndarray]:
    """Runs ``policy`` (batched, SB3's ``predict``) from rest on every vehicle for
    ``seconds``; returns per vehicle the forward progress speed over the last ``tail``
    seconds (``speed``: the kernel's score from the tail's start, over the bound it divides
    by, see the module docs), the net displacement speed (``chord``), and the heading's
    drift over the tail (``heading_drift``, rad)."""
    if not 0 < tail <= seconds:
        raise ValueError(f"tail must be in (0, seconds], got tail={tail}, seconds={seconds}")
    # the kernel's score over the tail, along the mean heading, over the configured vehicle's
    # bound (score_bound="nominal": defined on every vehicle, the backward ones too)
    score = {"score_from": seconds - tail, "score_axis": "mean_heading", "score_bound": "nominal"}
    kw = {k: v for k, v in (env_kwargs or {}).items() if k not in ("min_bound", "bound_gait")}
    env = _envs(spread, vehicles, kw | score)
    steps, k_tail = int(round(seconds / env.dt)), int(round(tail / env.dt))
    if not 0 < k_tail <= steps:
        raise ValueError(f"tail must be in (0, seconds], got tail={tail}, seconds={seconds}")
    obs, info = env.reset(seed=seed)
    begin = steps - k_tail
    xy0, psi0 = np.zeros((vehicles, 2)), np.zeros(vehicles)

    def psi() -> np.ndarray:
        return np.array([env.state_dict(i)["psi"] for i in range(vehicles)])

    if begin == 0:
        xy0, psi0 = np.stack([info["x"], info["y"]], axis=1), psi()
    state, start = None, np.ones(vehicles, dtype=bool)
    for k in range(1, steps + 1):
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.zeros(vehicles, dtype=bool)
        obs, _, terminated, _, info = env.step(np.asarray(action, dtype=np.float32))
        if terminated.any():
            raise RuntimeError(
                f"numerical failure on vehicle(s) {np.flatnonzero(terminated).tolist()}"
            )
        if k == begin:
            xy0, psi0 = np.stack([info["x"], info["y"]], axis=1), psi()
    d = np.stack([info["x"], info["y"]], axis=1) - xy0
    return {
        "speed": np.asarray(info["score"]) * analysis.bound_of(kw),
        "chord": np.hypot(d[:, 0], d[:, 1]) / tail,
        "heading_drift": psi() - psi0,
    }


#: the statistics ``summary`` gives of a policy's scores over the vehicles
STATS = ("median", "p10", "worst", "cvar10", "mean")


def summary(scores: np.ndarray) -> dict[str, float]:
    """Median, 10th percentile, worst, CVaR at 10% (mean of the worst ceil(n / 10)) and mean."""
    s = np.sort(np.asarray(scores, dtype=float))
    if s.size == 0:
        return {k: math.nan for k in STATS} | {"n": 0}
    tenth = max(1, math.ceil(s.size / 10))
    return {
        "median": float(np.median(s)),
        "p10": float(np.quantile(s, 0.1)),
        "worst": float(s[0]),
        "cvar10": float(s[:tenth].mean()),
        "mean": float(s.mean()),
        "n": int(s.size),
    }


class ObservationNoise:
    """A policy whose observations carry relative Gaussian noise: ``obs * (1 + noise * z)``,
    ``z`` standard normal from its own seeded stream, in float32 (the rounding-level
    perturbation of ``evaluate``'s replicas)."""

    def __init__(self, policy: analysis.Policy, noise: float, seed: int) -> None:
        self.policy, self.noise = policy, check_real(noise, "noise", 0.0)
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"seed must be an int >= 0, got {seed!r}")
        self.rng = np.random.default_rng(seed)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation, dtype=np.float32)
        z = self.rng.standard_normal(obs.shape)
        noisy = (obs * (1 + self.noise * z)).astype(np.float32)
        return self.policy.predict(
            noisy, state=state, episode_start=episode_start, deterministic=deterministic
        )


def evaluate(
    policies: dict[str, analysis.Policy],
    spread: float,
    vehicles: int,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    seconds: float = EPISODE_SECONDS,
    tail: float = TAIL_SECONDS,
    min_bound: float = 0.1,
    gaits: bool = True,
    collocation: bool = False,
    replicas: int = 0,
    noise: float = 1e-6,
) -> dict[str, Any]:
    """Drives every policy of ``policies`` (and, with ``gaits``, the hand-made ``GAITS``)
    on the same vehicles and scores them against each vehicle's bound. Returns a dict:
    ``vehicles`` (per vehicle: params, bound, the speeds), ``summary`` (per policy, over the
    vehicles with a forward bound >= ``min_bound``), ``no_forward`` (the others). With
    ``collocation`` each forward vehicle's bound is the larger of its best stroke and the
    collocation optimum over every gait (slow: 10-40 s per vehicle). With ``replicas``
    every policy of ``policies`` is driven that many more times through
    ``ObservationNoise(policy, noise, k)``: each vehicle's row gets the replicas' scores
    (``replica_scores``) and each policy's summary the range of every statistic over the
    runs, the unperturbed one included (``replicas``: min, median, max)."""
    if isinstance(replicas, bool) or not isinstance(replicas, int) or replicas < 0:
        raise ValueError(f"replicas must be an int >= 0, got {replicas!r}")
    if not (isinstance(noise, int | float) and math.isfinite(noise) and noise >= 0):
        raise ValueError(f"noise must be a finite number >= 0, got {noise!r}")
    if not (math.isfinite(spread) and 0 <= spread < 1):
        raise ValueError(f"spread must be in [0, 1), got {spread!r}")
    if isinstance(vehicles, bool) or not isinstance(vehicles, int) or vehicles < 1:
        raise ValueError(f"vehicles must be an int >= 1, got {vehicles!r}")
    kw = dict(env_kwargs or {})
    t0 = time.perf_counter()
    params = draw(spread, vehicles, seed, kw)
    best = bounds(params, kw)
    stroke = np.array([b["speed"] for b in best])
    colloc = collocation_bounds(params, best, kw, min_bound) if collocation else None
    bound = stroke.copy()
    if colloc is not None:
        bound = np.array(
            [s if c is None else max(s, c) for s, c in zip(stroke, colloc, strict=True)]
        )
    runs: dict[str, dict[str, np.ndarray]] = {}
    copies: dict[str, list[dict[str, np.ndarray]]] = {}
    for name, policy in policies.items():
        runs[name] = drive(policy, spread, vehicles, seed, kw, seconds, tail)
        copies[name] = [
            drive(ObservationNoise(policy, noise, k), spread, vehicles, seed, kw, seconds, tail)
            for k in range(replicas)
        ]
    if gaits:
        env = _envs(spread, 1, kw)
        mode, limits, dt = env.action_mode, env.limits, env.dt
        nominal = analysis.optimal_stroke(
            None, kw.get("limits"), 0.0, kw.get("dynamics", "derived")
        )
        made: dict[str, analysis.Policy] = {
            "bang_bang_0.7": BangBangFeedback(0.7, mode),
            "nominal_stroke": StrokeGait(
                nominal["amplitude"], nominal["rate"], nominal["accel"], dt, limits, mode
            ),
            "own_stroke": StrokeGait(
                np.array([b["amplitude"] for b in best]),
                np.array([b["rate"] for b in best]),
                best[0]["accel"],
                dt,
                limits,
                mode,
            ),
        }
        for name in GAITS:
            runs[name] = drive(made[name], spread, vehicles, seed, kw, seconds, tail)
    ok = bound >= min_bound
    table = []
    for i in range(vehicles):
        row: dict[str, Any] = {
            "vehicle": i,
            "reset_seed": seed + i,
            "params": params[i],
            "bound": float(bound[i]),
            "bound_stroke": float(stroke[i]),
            "bound_collocation": None if colloc is None else colloc[i],
            "bound_amplitude": best[i]["amplitude"],
            "bound_rate": best[i]["rate"],
            "forward": bool(ok[i]),
        }
        for name, r in runs.items():
            row[name] = {k: float(v[i]) for k, v in r.items()}
            row[name]["score"] = float(r["speed"][i] / bound[i]) if ok[i] else None
            if copies.get(name):
                row[name]["replica_scores"] = [
                    float(c["speed"][i] / bound[i]) if ok[i] else None for c in copies[name]
                ]
        table.append(row)
    summaries: dict[str, dict[str, Any]] = {
        name: summary(r["speed"][ok] / bound[ok]) for name, r in runs.items()
    }
    for name, reps in copies.items():
        if reps:
            each = [summaries[name]] + [summary(c["speed"][ok] / bound[ok]) for c in reps]
            summaries[name]["replicas"] = {
                k: {
                    "min": float(min(e[k] for e in each)),
                    "median": float(np.median([e[k] for e in each])),
                    "max": float(max(e[k] for e in each)),
                }
                for k in STATS
            }
    return {
        "spread": spread,
        "vehicles": vehicles,
        "seed": seed,
        "seconds": seconds,
        "tail": tail,
        "min_bound": min_bound,
        "bound_method": "best stroke and collocation" if collocation else "best stroke",
        "env_kwargs": kw,
        "policies": list(runs),
        "summary": summaries,
        "replicas": replicas,
        "noise": noise,
        "no_forward": [i for i in range(vehicles) if not ok[i]],
        "bound_summary": {
            "median": float(np.median(bound)),
            "min": float(bound.min()),
            "max": float(bound.max()),
        },
        "table": table,
        "seconds_taken": time.perf_counter() - t0,
    }


def format_summary(res: dict[str, Any]) -> str:
    """The per-policy table of a result, as Markdown."""
    lines = [
        f"{res['vehicles']} vehicles within +-{res['spread']:.0%} of Table II (reset seeds "
        f"{res['seed']}..{res['seed'] + res['vehicles'] - 1}); score = forward speed over the "
        f"last {res['tail']:g} s of {res['seconds']:g} s / the vehicle's bound "
        f"({res['bound_method']}).",
        f"{len(res['no_forward'])} vehicle(s) have no forward stroke faster than "
        f"{res['min_bound']:g} m/s and are left out: {res['no_forward']}.",
        "",
        "| policy | median | 10th percentile | worst | CVaR 10% | mean |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name, s in res["summary"].items():
        lines.append(
            f"| {name} | {s['median']:.3f} | {s['p10']:.3f} | {s['worst']:.3f} | "
            f"{s['cvar10']:.3f} | {s['mean']:.3f} |"
        )
    ranged = {name: s["replicas"] for name, s in res["summary"].items() if "replicas" in s}
    if ranged:
        lines += [
            "",
            f"Over the unperturbed run and {res['replicas']} replicas with relative observation "
            f"noise {res['noise']:g}: the median of each statistic over the runs [min, max].",
            "",
            "| policy | median | 10th percentile | worst | CVaR 10% | mean |",
            "|---|---:|---:|---:|---:|---:|",
        ]
        for name, r in ranged.items():
            cells = [f"{r[k]['median']:.3f} [{r[k]['min']:.3f}, {r[k]['max']:.3f}]" for k in STATS]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(path: Path, res: dict[str, Any]) -> None:
    """Two panels: each policy's scores as a distribution (sorted, worst first), and speed
    against bound vehicle by vehicle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    rows = [r for r in res["table"] if r["forward"]]
    bound = np.array([r["bound"] for r in rows])
    for name in res["policies"]:
        s = np.sort([r[name]["score"] for r in rows])
        ax1.plot(np.arange(1, len(s) + 1) / len(s), s, drawstyle="steps-post", label=name)
        ax2.scatter(bound, [r[name]["speed"] for r in rows], s=10, label=name)
    ax1.axhline(0.95, color="grey", lw=0.8, ls=":")
    ax1.set(
        xlabel="fraction of vehicles (worst first)",
        ylabel="speed / the vehicle's bound",
        ylim=(min(-0.05, ax1.get_ylim()[0]), 1.1),
        title=f"spread +-{res['spread']:.0%}, {len(rows)} vehicles",
    )
    lim = [0, float(bound.max()) * 1.05 if len(bound) else 1.0]
    ax2.plot(lim, lim, color="grey", lw=0.8, ls=":", label="the bound")
    ax2.set(xlabel="the vehicle's bound (m/s)", ylabel="forward speed (m/s)", title="per vehicle")
    ax1.legend(fontsize=8)
    ax2.legend(fontsize=8)
    fig.tight_layout()
    files.save(path, lambda p: fig.savefig(p, dpi=110))
    plt.close(fig)


def evaluate_agent(
    folder: Path, which: str = "best", **kwargs: Any
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Runs ``evaluate`` on an agent (named ``agent``) in its own env; returns (result, the
    agent's config)."""
    from roller_racer.lab import agents

    a = agents.load(folder, which)
    return evaluate({"agent": a.policy}, env_kwargs=a.env_kwargs, **kwargs), a.cfg


def main(argv: list[str] | None = None) -> dict[str, Any]:
    from roller_racer.lab.cli import UserError, output_dir, parse_dataclass

    args = parse_dataclass(Args, argv, __doc__)
    import torch

    torch.set_num_threads(args.torch_threads)  # parse_dataclass checks it is >= 1
    if not 0 <= args.spread < 1:
        raise UserError(f"--spread must be in [0, 1), got {args.spread}")
    if args.vehicles < 1:
        raise UserError(f"--vehicles must be >= 1, got {args.vehicles}")
    folder = Path(args.agent)
    if args.task is not None:
        from roller_racer.lab import agents

        cfg = agents.load(folder, args.which).cfg
        try:
            measure = task_measure(args.task, agents.env_id_of(cfg), args.any_task)
        except ValueError as e:
            raise UserError(f"{folder}: {e}") from None
        args.spread, args.min_bound = measure["spread"], measure["min_bound"]
    elif args.any_task:
        raise UserError("--any-task goes with --task")
    out = output_dir(args.out or folder / f"robustness_{args.spread:g}", "--out")
    print(
        f"Driving {folder} and the hand-made gaits on {args.vehicles} vehicles within "
        f"+-{args.spread:.0%} ...",
        flush=True,
    )
    try:
        res, _ = evaluate_agent(
            folder,
            args.which,
            spread=args.spread,
            vehicles=args.vehicles,
            seed=args.seed,
            seconds=args.seconds,
            tail=args.tail,
            min_bound=args.min_bound,
            collocation=args.collocation,
            replicas=args.replicas,
            noise=args.noise,
        )
    except ValueError as e:
        raise UserError(str(e)) from None
    res["agent"] = str(folder)
    out.mkdir(parents=True, exist_ok=True)
    files.write_json(out / "robustness.json", res, indent=1)
    plot(out / "robustness.png", res)
    print(format_summary(res))
    print(f"({res['seconds_taken']:.1f} s) -> {out / 'robustness.json'}, robustness.png")
    return res
