"""Compare a trained run with the analytic gaits, in the same env, measured the same way.

    roller-racer compare runs/<name>              (the ``train`` extra)

Measures the steady speed of the learned policy (net displacement over the last `tail`
seconds of a `seconds`-long run), detects the period of its gait, and measures the
baselines in the same env with the same measurement: the best family (5) gait under the
env's limits (free period, and T = 1 s), the best sinusoids, and a bang-bang feedback gait
(best threshold by a scan); then drives it on vehicles drawn around Table II and scores it
against each vehicle's bound (``roller_racer.lab.robustness``), and an agent of a scored task
on its task's own episodes (``roller_racer.lab.task_score``). Writes <run>/report.md,
<run>/results.json, the learned policy's rollout (<run>/learned.npz: t, x, y, phi, phid, v1,
psi, action, reward over the steps), PNG plots of the gaits, the trajectories of P, the
speed over time and the robustness, and an animated GIF of the learned gait.
"""

from __future__ import annotations

import copy
import functools
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402

from roller_racer import BangBangFeedback, NSharpGait, RollerRacerEnv, analysis, files, tasks
from roller_racer.gaits import TabulatedGait  # noqa: E402
from roller_racer.lab import agents, robustness
from roller_racer.lab.cli import UserError, output_dir, parse_dataclass  # noqa: E402
from roller_racer.lab.task_score import summary as task_summary
from roller_racer.lab.task_score import task_scores
from roller_racer.tasks import EPISODE_SECONDS, TAIL_SECONDS, TASKS  # noqa: E402


@dataclass
class Args:
    run: str
    """the run's folder (runs/<name>), an rl-zoo3 run's (logs/ppo/RollerRacer-v0_1) or a
    committed agent's (training/agents/ppo/RollerRacer-v0_1)"""
    which: str = "best"
    """best (the model the run kept by its eval.select: steady speed by default) or final"""
    seconds: float = EPISODE_SECONDS
    """length of each measured run (s)"""
    tail: float = TAIL_SECONDS
    """the steady speed is the displacement over the last `tail` seconds over `tail`"""
    seed: int = 0
    """seed of the measured env"""
    gif_seconds: float = 4.0
    """length of the GIF of the learned gait (s), taken after 60 s at speed"""
    out: str | None = None
    """where to write the report (default: the run's folder)"""
    robustness_spread: float = 0.1
    """also drive the agent on vehicles within +-this of Table II (roller-racer robustness)"""
    robustness_vehicles: int = 32
    """how many vehicles for the robustness figures (0: none)"""
    task_episodes: int = 64
    """an agent of a scored task (RollerRacer-v1, RollerRacerRandom-v0,
    RollerRacerPrototype-v0): its task's score on this many episodes (reset seeds 0..; 0:
    none)"""
    export: str | None = None
    """write the agent to this folder in rl-zoo3's layout, with its config.yaml and a
    result.json (training/agents/<algo>/RollerRacer-v0_<id> for the committed agents)"""
    torch_threads: int = 1
    """torch threads (small MLPs run fastest on one: a policy's forward pass is one env step)"""


def detect_period(phi: np.ndarray, dt: float) -> float:
    """The period of a signal from the first strong peak of its autocorrelation (s)."""
    x = phi - phi.mean()
    n = len(x)
    f = np.fft.rfft(x, 2 * n)
    ac = np.fft.irfft(f * np.conj(f))[:n]
    ac /= ac[0] if ac[0] > 0 else 1.0
    for k in range(2, n // 2):
        if ac[k] > 0.5 and ac[k] >= ac[k - 1] and ac[k] >= ac[k + 1]:
            a, b, c = ac[k - 1], ac[k], ac[k + 1]
            shift = 0.5 * (a - c) / (a - 2 * b + c) if (a - 2 * b + c) != 0 else 0.0
            return float((k + shift) * dt)
    return float("nan")


def moving_speed(run: dict[str, np.ndarray], window: float) -> tuple[np.ndarray, np.ndarray]:
    dt = run["t"][1] - run["t"][0]
    k = max(1, int(round(window / dt)))
    d = np.hypot(run["x"][k:] - run["x"][:-k], run["y"][k:] - run["y"][:-k]) / (k * dt)
    return run["t"][k:], d


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_dataclass(Args, argv, __doc__)
    import torch

    torch.set_num_threads(args.torch_threads)  # parse_dataclass checks it is >= 1
    run_dir = Path(args.run)
    out = output_dir(args.out, "--out") if args.out else run_dir
    if args.export:
        output_dir(args.export, "--export")
    if args.export and agents.is_adaptive(run_dir):
        raise UserError(
            f"{run_dir} is an adaptive agent (roller_racer.lab.adaptive): --export writes "
            "SB3 agents; copy its folder instead"
        )
    if args.task_episodes < 0:
        raise UserError(f"--task-episodes must be >= 0, got {args.task_episodes}")
    if not 0 <= args.robustness_spread < 1:
        raise UserError(f"--robustness-spread must be in [0, 1), got {args.robustness_spread}")
    loaded = agents.load(run_dir, args.which)
    learned, env_kwargs, cfg, model_path = loaded[:4]
    if args.export:  # the zoo's layout files an agent under the id it runs on as registered
        try:
            tasks.check_agent(agents.env_id_of(cfg), agents.env_kwargs_of(cfg), str(run_dir))
        except ValueError as e:
            raise UserError(f"--export: {e}") from None
    env = RollerRacerEnv(**env_kwargs)  # agents.load has checked its keywords
    out.mkdir(parents=True, exist_ok=True)
    dt = env.dt
    t0 = time.perf_counter()

    def measure(policy: Any) -> tuple[float, dict[str, np.ndarray]]:
        r = analysis.rollout(policy, args.seconds, env_kwargs, args.seed)
        return analysis.tail_speed(r, args.tail), r

    print(f"Measuring {model_path} ({cfg['algo']}) over {args.seconds:g} s ...", flush=True)
    learned_speed, learned_run = measure(learned)
    k_tail = int(round(args.tail / dt))
    tail_phi = learned_run["phi"][-k_tail:]
    period = detect_period(tail_phi, dt)
    results: dict[str, Any] = {
        "run": str(run_dir),
        "model": model_path.name,
        "algo": cfg["algo"],
        "env_kwargs": env_kwargs,
        "seconds": args.seconds,
        "tail": args.tail,
        "seed": args.seed,
        "learned": {
            "steady_speed": learned_speed,
            "period": period,
            "amplitude": float(np.max(np.abs(tail_phi))),
            "phi_mean": float(np.mean(tail_phi)),
        },
    }
    metrics_path = run_dir / "metrics.json"
    if metrics_path.exists():
        m = json.loads(metrics_path.read_text())
        results["training"] = {k: m.get(k) for k in ("total_timesteps", "train_seconds")}

    baselines, baseline_runs = measure_baselines(env_kwargs, args.seconds, args.tail, args.seed)
    runs: dict[str, dict[str, np.ndarray]] = {"learned": learned_run} | baseline_runs
    results["baselines"] = baselines
    bound, bb_speed = baselines["optimal_control"], baselines["bang_bang"]["steady_speed"]
    ref = baselines["family_optimum"]["steady_speed"]
    results["bound"] = bound["kx_analytic"]
    results["ratio_to_bound"] = learned_speed / bound["kx_analytic"]
    results["ratio_to_family_optimum"] = learned_speed / ref
    results["ratio_to_bang_bang"] = learned_speed / bb_speed
    if args.robustness_vehicles > 0:
        print(
            f"  robustness: {args.robustness_vehicles} vehicles within "
            f"+-{args.robustness_spread:.0%} ...",
            flush=True,
        )
        rob = robustness.evaluate(
            {"learned": learned},
            args.robustness_spread,
            args.robustness_vehicles,
            env_kwargs=env_kwargs,
            seconds=args.seconds,
            tail=args.tail,
        )
        results["robustness"] = {
            k: rob[k] for k in ("spread", "vehicles", "seed", "min_bound", "summary", "no_forward")
        }
        robustness.plot(out / "robustness.png", rob)
        files.write_json(out / "robustness.json", rob, indent=1)
    task = agents.env_id_of(cfg)
    if args.task_episodes > 0 and TASKS[task].scored:
        print(f"  {task}: {args.task_episodes} episodes ...", flush=True)
        res = task_scores(learned, task, args.task_episodes, 0, env_kwargs)
        results["task"] = {
            "id": task,
            "episodes": args.task_episodes,
            "seed": 0,
            "summary": task_summary(res),
            "scores": res["score"].tolist(),
            "drifts": res["drift"].tolist(),
        }
    results["measure_seconds"] = time.perf_counter() - t0

    plot_gaits(out / "gait.png", runs, baselines, dt, period, args)
    plot_trajectories(out / "trajectories.png", runs)
    plot_speed(out / "speed.png", runs)
    write_gif(out / "learned.gif", learned, env_kwargs, args)
    files.write_json(out / "results.json", results, indent=2)
    np.savez_compressed(out / "learned.npz", **cast(dict[str, Any], learned_run))
    write_report(out / "report.md", results)
    if args.export and loaded.agent is not None:
        agents.export(Path(args.export), loaded.agent, agent_result(results, run_dir))
    print(
        f"Learned steady speed {learned_speed:.3f} m/s = {results['ratio_to_bound']:.4f} x the "
        f"optimal-control bound ({results['bound']:.4f} m/s) = "
        f"{results['ratio_to_family_optimum']:.3f} x the family (5) optimum ({ref:.3f} m/s in "
        f"the env); bang-bang {bb_speed:.3f} m/s."
        f"\nReport: {out / 'report.md'}",
        flush=True,
    )
    return results


def measure_baselines(
    env_kwargs: dict[str, Any], seconds: float, tail: float, seed: int
) -> tuple[dict[str, Any], dict[str, dict[str, np.ndarray]]]:
    """The hand-made gaits and the optimal-control gait of the agent's env, each driven
    through the same env and measured the same way as the agent: their figures and runs.
    They do not depend on the agent, so they are measured once per configuration in a
    process (comparing several agents, in a notebook or the tests, shares them); each call
    returns its own copy."""
    key = json.dumps(env_kwargs, sort_keys=True)
    return copy.deepcopy(_measure_baselines(key, seconds, tail, seed))


@functools.lru_cache(maxsize=8)
def _measure_baselines(
    env_key: str, seconds: float, tail: float, seed: int
) -> tuple[dict[str, Any], dict[str, dict[str, np.ndarray]]]:
    env_kwargs = json.loads(env_key)
    env = RollerRacerEnv(**env_kwargs)
    dt, limits, params = env.dt, env.limits, env.params
    mode = env_kwargs.get("action_mode", "velocity")

    def measure(policy: Any) -> tuple[float, dict[str, np.ndarray]]:
        r = analysis.rollout(policy, seconds, env_kwargs, seed)
        return analysis.tail_speed(r, tail), r

    def gait(alpha: float, N: int, T: float) -> NSharpGait:
        return NSharpGait(alpha, N, T, dt=dt, limits=limits, action_mode=mode)

    baselines: dict[str, dict[str, Any]] = {}
    runs: dict[str, dict[str, np.ndarray]] = {}
    searches = [
        ("family_optimum", None, 8),
        ("family_optimum_T1", 1.0, 8),
        ("sinusoid_optimum", None, 0),
        ("sinusoid_T1", 1.0, 0),
    ]
    for name, T, n_max in searches:
        opt = analysis.optimize_family(params, limits, T=T, N_max=n_max)
        speed, r = measure(gait(opt["alpha"], opt["N"], opt["T"]))
        baselines[name] = {
            "N": opt["N"],
            "alpha": opt["alpha"],
            "T": opt["T"],
            "kx_analytic": opt["speed"],
            "binding": opt["binding"],
            "steady_speed": speed,
        }
        runs[name] = r
        print(
            f"  {name}: N = {opt['N']}, alpha = {opt['alpha']:.3f}, T = {opt['T']:.3f} s: "
            f"k_x {opt['speed']:.3f}, in the env {speed:.3f} m/s",
            flush=True,
        )
    scan = {}
    for thr in np.linspace(0.3, limits.phi_max, 11):
        scan[float(thr)] = analysis.steady_speed(
            BangBangFeedback(thr, mode), 150.0, 50.0, env_kwargs, seed
        )
    best_thr = max(scan, key=lambda k: scan[k])
    bb_speed, runs["bang_bang"] = measure(BangBangFeedback(best_thr, mode))
    baselines["bang_bang"] = {
        "threshold": best_thr,
        "steady_speed": bb_speed,
        "scan": {f"{k:.3f}": v for k, v in scan.items()},
    }
    print(f"  bang-bang feedback: threshold {best_thr:.3f} rad: {bb_speed:.3f} m/s", flush=True)
    bound = optimal_bound(env_kwargs)
    oc_speed, runs["optimal_control"] = measure(bound["policy"](dt, mode))
    baselines["optimal_control"] = {k: v for k, v in bound.items() if k != "policy"} | {
        "steady_speed": oc_speed
    }
    print(
        f"  optimal-control bound ({bound['method']}): k_x {bound['kx_analytic']:.4f} m/s, "
        f"T = {bound['T']:.4f} s; its gait tracked in the env {oc_speed:.4f} m/s",
        flush=True,
    )
    return baselines, runs


def optimal_bound(env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The optimal-control bound of the env's configuration: the kernel's ``info["bound"]``
    (``analysis.bound_of``: the best stroke gait, or the best waisted stroke with
    ``bound_gait="waisted"``), what the tasks' scores divide by, with the best stroke as the
    gait that is tracked. The collocation over every periodic gait (``roller-racer optimum``,
    docs/optimal.md) agrees with it on the nominal vehicle."""
    env = RollerRacerEnv(**env_kwargs)
    limits, dynamics = env.limits, env_kwargs.get("dynamics", "derived")
    s = analysis.optimal_stroke(env.params, limits, 0.0, dynamics)
    return {
        "method": (
            "the kernel's bound (best waisted stroke; the best stroke tracked)"
            if env_kwargs.get("bound_gait") == "waisted"
            else "the kernel's bound (best stroke gait)"
        ),
        "kx_analytic": analysis.bound_of(env_kwargs),
        "T": s["T"],
        "binding": s["binding"],
        "policy": lambda dt, mode: stroke_policy(s, limits, dt, mode),
    }


def stroke_policy(s: dict[str, Any], limits: Any, dt: float, mode: str) -> TabulatedGait:
    """The best stroke gait (``analysis.optimal_stroke``'s result) as a tracking policy."""
    from roller_racer import _core

    t, phi, _, _ = (
        np.array(v) for v in _core.stroke_gait(s["amplitude"], s["rate"], s["accel"], 4000)
    )
    period = float(t[-1])
    return TabulatedGait(lambda x: np.interp(np.mod(x, period), t, phi), period, dt, limits, mode)


def agent_result(res: dict[str, Any], run_dir: Path) -> dict[str, Any]:
    """The result.json of an exported agent: what ``compare`` measured, in brief."""
    b = res["baselines"]
    return {
        "algo": res["algo"],
        "env_kwargs": res["env_kwargs"],
        "steady_speed": res["learned"]["steady_speed"],
        "measurement": {"seconds": res["seconds"], "tail": res["tail"], "seed": res["seed"]},
        "period": res["learned"]["period"],
        "family_optimum_steady_speed": b["family_optimum"]["steady_speed"],
        "ratio_to_family_optimum": res["ratio_to_family_optimum"],
        "bound": res["bound"],
        "ratio_to_bound": res["ratio_to_bound"],
        "bang_bang_steady_speed": b["bang_bang"]["steady_speed"],
        "robustness": res.get("robustness"),
        "task": {k: v for k, v in res["task"].items() if k in ("id", "episodes", "seed", "summary")}
        if "task" in res
        else None,
        "training": res.get("training"),
        "source_run": str(run_dir),
    }


def _last_periods(r: dict[str, np.ndarray], seconds: float) -> tuple[np.ndarray, np.ndarray]:
    dt = r["t"][1] - r["t"][0]
    k = int(round(seconds / dt))
    return r["t"][-k:] - r["t"][-k], r["phi"][-k:]


def plot_gaits(path: Path, runs, baselines, dt, period, args) -> None:
    span = 2.0 * (period if np.isfinite(period) else 1.0)
    fig, ax = plt.subplots(figsize=(7.5, 4.4), dpi=110)
    t, phi = _last_periods(runs["learned"], span)
    ax.plot(t, phi, lw=2.2, label=f"learned (period {period:.3f} s)")
    opt = baselines["family_optimum"]
    t2, phi2 = _last_periods(runs["family_optimum"], 2 * span)

    # align the optimum's phase with the learned gait's first upward zero crossing
    def first_up(p):
        idx = np.flatnonzero((p[:-1] < 0) & (p[1:] >= 0))
        return idx[0] if len(idx) else 0

    shift = (first_up(phi) - first_up(phi2)) * dt
    ax.plot(
        t2 + shift,
        phi2,
        lw=1.4,
        label=(
            f"family (5) optimum in the env: N = {opt['N']}, "
            f"alpha = {opt['alpha']:.2f}, T = {opt['T']:.3f} s"
        ),
    )
    closed = NSharpGait(opt["alpha"], opt["N"], opt["T"])
    tt = np.linspace(0, span, 600)
    t_up = first_up(phi) * dt
    ax.plot(tt, closed.phi(tt - t_up), "k:", lw=1, label="family (5) optimum, closed form")
    t3, phi3 = _last_periods(runs["bang_bang"], 2 * span)
    ax.plot(
        t3 + (first_up(phi) - first_up(phi3)) * dt,
        phi3,
        "--",
        lw=1.2,
        label=f"bang-bang (threshold {baselines['bang_bang']['threshold']:.2f} rad)",
    )
    ax.set_xlim(0, span)
    ax.set_xlabel("t (s), last periods of the run")
    ax.set_ylabel("phi (rad)")
    ax.set_title("Gaits in their periodic regime")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=2, frameon=False)
    fig.tight_layout()
    files.save(path, lambda p: fig.savefig(p))
    plt.close(fig)


LABELS = {
    "learned": "learned",
    "family_optimum": "family (5) optimum",
    "family_optimum_T1": "family (5) optimum, T = 1 s",
    "sinusoid_optimum": "best sinusoid",
    "sinusoid_T1": "best sinusoid, T = 1 s",
    "bang_bang": "bang-bang feedback",
    "optimal_control": "optimal-control bound, tracked",
}


def plot_trajectories(path: Path, runs) -> None:
    fig, ax = plt.subplots(figsize=(7.5, 5), dpi=110)
    for name in ("learned", "family_optimum", "family_optimum_T1", "bang_bang"):
        r = runs[name]
        ax.plot(r["x"], r["y"], lw=1.2 if name != "learned" else 2.0, label=LABELS[name])
        ax.plot(r["x"][-1], r["y"][-1], "o", ms=3, color=ax.lines[-1].get_color())
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Trajectories of the hinge P from rest")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    files.save(path, lambda p: fig.savefig(p))
    plt.close(fig)


def plot_speed(path: Path, runs) -> None:
    fig, ax = plt.subplots(figsize=(7.5, 3.8), dpi=110)
    for name in ("learned", "family_optimum", "family_optimum_T1", "bang_bang"):
        t, v = moving_speed(runs[name], 2.0)
        ls = "--" if name == "bang_bang" else "-"
        ax.plot(t, v, ls=ls, lw=2.4 if name == "learned" else 1.2, label=LABELS[name])
    ax.set_xlabel("t (s)")
    ax.set_ylabel("speed of P (m/s), 2 s windows")
    ax.set_title("Speed over time (the friction time constant is about 20 s)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    files.save(path, lambda p: fig.savefig(p))
    plt.close(fig)


def write_gif(path: Path, policy, env_kwargs, args, warmup: float = 60.0) -> None:
    env = RollerRacerEnv(render_mode="rgb_array", **env_kwargs)
    obs, _ = env.reset(seed=args.seed)
    state, start = None, np.array([True])
    frames = []
    steps = int(round((warmup + args.gif_seconds) / env.dt))
    keep_from = int(round(warmup / env.dt))
    for k in range(steps):
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.array([False])
        obs, *_ = env.step(np.asarray(action, dtype=np.float32).reshape(1))
        if k >= keep_from and k % 2 == 0:
            frame = env.render()
            assert frame is not None  # render_mode="rgb_array"
            frames.append(
                Image.fromarray(frame)
                .resize((320, 320), Image.Resampling.LANCZOS)
                .convert("P", palette=Image.Palette.ADAPTIVE, colors=32)
            )
    files.save(
        path,
        lambda p: frames[0].save(
            p,
            save_all=True,
            append_images=frames[1:],
            duration=int(round(2 * env.dt * 1000)),
            loop=0,
            optimize=True,
        ),
    )


def write_report(path: Path, res: dict[str, Any]) -> None:
    L = res["learned"]
    b = res["baselines"]
    ref = b["family_optimum"]["steady_speed"]
    rows = [
        (
            "learned (" + res["algo"].upper() + ")",
            f"period {L['period']:.3f} s, max abs phi {L['amplitude']:.3f} rad",
            L["steady_speed"],
        )
    ]
    for name in ("family_optimum", "family_optimum_T1", "sinusoid_optimum", "sinusoid_T1"):
        x = b[name]
        rows.append(
            (
                LABELS[name],
                f"N = {x['N']}, alpha = {x['alpha']:.3f}, T = {x['T']:.3f} s; "
                f"analytic k_x {x['kx_analytic']:.3f} m/s; binds "
                f"{', '.join(x['binding']) or 'none'}",
                x["steady_speed"],
            )
        )
    rows.append(
        (
            LABELS["bang_bang"],
            f"threshold {b['bang_bang']['threshold']:.3f} rad (best of a scan)",
            b["bang_bang"]["steady_speed"],
        )
    )
    oc = b["optimal_control"]
    rows.append(
        (
            LABELS["optimal_control"],
            f"{oc['method']}; T = {oc['T']:.3f} s; analytic k_x {oc['kx_analytic']:.4f} m/s; "
            f"binds {', '.join(oc['binding']) or 'none'}",
            oc["steady_speed"],
        )
    )
    bound = res["bound"]
    lines = [
        f"# Report: {res['run']}",
        "",
        f"Model `{res['model']}` ({res['algo'].upper()}), env {res['env_kwargs'] or 'defaults'}.",
        f"Every policy below is driven through the same env (seed {res['seed']}) for "
        f"{res['seconds']:g} s; its steady speed is the net displacement of P over the last "
        f"{res['tail']:g} s divided by {res['tail']:g} s.",
        "",
        f"The optimal-control bound (the fastest periodic gait any drive within the limits "
        f'can make: the kernel\'s `info["bound"]`, which the collocation over every gait, '
        f"`roller-racer optimum`, confirms) is k_x = {bound:.4f} m/s; the family (5) "
        "optimum's ratio is taken to its steady speed in the env.",
        "",
        "| policy | gait | steady speed (m/s) | ratio to the bound | ratio to the family (5) "
        "optimum |",
        "|---|---|---:|---:|---:|",
    ]
    lines += [f"| {n} | {d} | {v:.3f} | {v / bound:.4f} | {v / ref:.3f} |" for n, d, v in rows]
    if "training" in res and res["training"].get("total_timesteps"):
        tr = res["training"]
        lines += ["", f"Training: {tr['total_timesteps']} steps in {tr['train_seconds']:.0f} s."]
    if "robustness" in res:
        r = res["robustness"]
        lines += [
            "",
            f"## On {r['vehicles']} vehicles within +-{r['spread']:.0%} of Table II",
            "",
            "Each Table II parameter drawn within the spread (`roller-racer robustness`); the "
            "score is the forward progress over the tail divided by the vehicle's own bound "
            "(its best stroke gait, the kernel's closed form). "
            f"{len(r['no_forward'])} vehicle(s) with no forward stroke faster than "
            f"{r['min_bound']:g} m/s are left out.",
            "",
            "| policy | median | 10th percentile | worst | CVaR 10% |",
            "|---|---:|---:|---:|---:|",
        ]
        lines += [
            f"| {n} | {x['median']:.3f} | {x['p10']:.3f} | {x['worst']:.3f} | {x['cvar10']:.3f} |"
            for n, x in r["summary"].items()
        ]
        lines += ["", "![robustness](robustness.png)"]
    if "task" in res:
        t, x = res["task"], res["task"]["summary"]
        lines += [
            "",
            f"## On {t['episodes']} episodes of {t['id']}",
            "",
            f"The task's own score (`info[\"score\"]` at each episode's end; reset seeds "
            f"{t['seed']}..): median {x['median']:.3f}, 10th percentile {x['p10']:.3f}, worst "
            f"{x['worst']:.3f}, mean {x['mean']:.3f}; the mean heading's drift over the scored "
            f"part, median {x['drift_median']:.3f} rad/min.",
        ]
    lines += [
        "",
        "![gaits](gait.png)",
        "",
        "![trajectories](trajectories.png)",
        "",
        "![speed](speed.png)",
        "",
        "![the learned gait](learned.gif)",
        "",
    ]
    files.write_text(path, "\n".join(lines))


if __name__ == "__main__":
    main()
