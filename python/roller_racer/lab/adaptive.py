"""An adaptive stroke: a learned identifier reads each vehicle's best stroke from what the
vehicle does, and the policy then drives that stroke (issue #17).

    roller-racer adaptive training/agents/robust10_adaptive --spread 0.1 --vehicles 6000
    roller-racer robustness training/agents/robust10_adaptive --vehicles 64
    roller-racer compare training/agents/robust10_adaptive

**The policy** (``AdaptiveStroke``) drives every vehicle alike for its first 15 s: the full
stroke at the rate limit (``StrokeGait(phi_max, phid_max)``, Table II's best gait), the
probe. Over the probe's last 4 s the identifier reads the vehicle's best stroke, amplitude
and rate, from the last second of observations (``WINDOW`` steps of the env's 6
observations), every ``EVERY`` steps; the mean of those estimates is the stroke the policy
drives from the next period boundary on, for good (``StrokeGait``'s tracking). It sees the
observations only: not the vehicle's parameters, nor its bound.

**The identifier** (``Identifier``) is a small MLP, trained by regression (``fit``, with
torch) on vehicles drawn within the spread, as the env's ``domain_randomization`` draws
them: the inputs are the probe's windows on each vehicle, the targets each vehicle's best
stroke (``analysis.optimal_stroke``, the kernel's closed form: the bound's own gait). This
is the teacher-student scheme of sim-to-real robotics, with the bound as the teacher. It is
a learned policy, not a reinforcement-learning one: the SB3 agents of ``roller-racer
train`` learn their gait from the reward; this one is told each training vehicle's best
stroke. Its inference is numpy alone (``identifier.npz``).

The training vehicles are reset seeds ``seed``.. (default 1000..6999); ``roller-racer
robustness`` reports vehicles 0..63, and the training evaluations of ``ppo_robust`` select
on 100000..100031.
"""

from __future__ import annotations

import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from roller_racer import RollerRacerVectorEnv, analysis, files
from roller_racer.gaits import StrokeGait, WaistedStrokeGait
from roller_racer.params import Limits, coerce_limits

#: the probe's length (env steps: 15 s at the default dt)
PROBE_STEPS = 750
#: the identifier's input: the last WINDOW observations (1 s)
WINDOW = 50
#: the estimates are taken at steps FIRST_ESTIMATE, FIRST_ESTIMATE + EVERY, ..., PROBE_STEPS
FIRST_ESTIMATE = 550
EVERY = 5
#: the algo name of an adaptive agent's config.yaml
ALGO = "adaptive_stroke"


@dataclass
class Identifier:
    """An MLP (tanh hidden layers) from a window of observations, flattened (oldest first),
    to the vehicle's best stroke (amplitude in rad, rate in rad/s), with the inputs' and
    targets' normalisation.

    ``snap`` (amplitude, rate): an estimate within this of the drive's limit is taken as
    the limit itself (``AdaptiveStroke``). Many vehicles' best stroke is at a limit (at
    +-10%, 24 of 58 at phi_max), and a regression lands a little inside it, where k_x is
    steep: 0.005 rad below phi_max costs ten of them 0.2-11% (``main`` sets it from the
    held-out vehicles)."""

    weights: list[tuple[np.ndarray, np.ndarray]]
    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: np.ndarray
    y_std: np.ndarray
    snap: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        if self.snap.size == 0:  # no snap: zero for each output
            self.snap = np.zeros(self.n_outputs)

    @property
    def n_inputs(self) -> int:
        return int(self.x_mean.shape[0])

    @property
    def n_outputs(self) -> int:
        """2 (amplitude, rate), or 3 for a waisted stroke's (amplitude, rate, waist)."""
        return int(self.y_mean.shape[0])

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """(n, n_inputs) windows -> (n, n_outputs): amplitude and rate (and waist)."""
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.n_inputs:
            raise ValueError(f"windows must have shape (n, {self.n_inputs}), got {x.shape}")
        h = (x - self.x_mean) / self.x_std
        for w, b in self.weights[:-1]:
            h = np.tanh(h @ w + b)
        w, b = self.weights[-1]
        return (h @ w + b) * self.y_std + self.y_mean

    def save(self, path: Path) -> None:
        arrays = {"x_mean": self.x_mean, "x_std": self.x_std}
        arrays |= {"y_mean": self.y_mean, "y_std": self.y_std, "snap": self.snap}
        for i, (w, b) in enumerate(self.weights):
            arrays[f"w{i}"], arrays[f"b{i}"] = w, b
        np.savez(path, **arrays)  # type: ignore[arg-type]  # numpy's stub: allow_pickle

    @classmethod
    def load(cls, path: Path) -> Identifier:
        try:
            with np.load(path, allow_pickle=False) as z:
                layers = sum(1 for k in z.files if k.startswith("w"))
                weights = [(z[f"w{i}"], z[f"b{i}"]) for i in range(layers)]
                outputs = weights[-1][0].shape[1] if layers else 2
                snap = z["snap"] if "snap" in z.files else np.zeros(outputs)
                ident = cls(weights, z["x_mean"], z["x_std"], z["y_mean"], z["y_std"], snap)
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as e:
            raise ValueError(f"{path}: not an identifier file ({type(e).__name__}: {e})") from None
        shapes = [ident.n_inputs] + [w.shape[1] for w, _ in weights]
        if (
            not layers
            or weights[-1][0].shape[1] not in (2, 3)
            or ident.y_mean.shape != (weights[-1][0].shape[1],)
            or any(
                w.shape != (m, k) or b.shape != (k,)
                for (w, b), m, k in zip(weights, shapes[:-1], shapes[1:], strict=True)
            )
        ):
            raise ValueError(f"{path}: not an identifier (layer shapes {shapes})")
        k = ident.n_outputs
        if ident.snap.shape != (k,) or not np.all((ident.snap >= 0) & np.isfinite(ident.snap)):
            raise ValueError(f"{path}: snap must be {k} finite values >= 0, got {ident.snap}")
        return ident


@dataclass
class _State:
    """The policy's state over a batch of envs: the clock of each env's stroke, its steps
    since the episode began, its last WINDOW observations, the sum of its estimates, and
    whether it has switched to its own stroke."""

    gait: StrokeGait
    t: np.ndarray
    k: np.ndarray
    window: np.ndarray
    estimate_sum: np.ndarray
    estimates: np.ndarray
    switched: np.ndarray
    obs_dim: int = field(default=6)


class AdaptiveStroke:
    """The probe, the identifier's estimate, then that stroke (the module's docs), as a
    policy with SB3's ``predict`` signature: batched (n, 6) or single observations; the
    returned state is the batch's ``_State`` (pass it back; ``episode_start`` restarts an
    env's probe). ``identifier=None`` only probes; ``record`` (a list) collects the windows
    the estimates are taken from, as (env indices, windows)."""

    def __init__(
        self,
        identifier: Identifier | None,
        dt: float = 0.02,
        limits: Any = None,
        action_mode: str = "velocity",
        record: list[tuple[np.ndarray, np.ndarray]] | None = None,
    ) -> None:
        self.identifier, self.record = identifier, record
        lim = coerce_limits(limits)
        probe = StrokeGait(lim.phi_max, lim.phid_max, lim.phidd_max, dt, lim, action_mode)
        self.limits, self.dt, self.action_mode = lim, probe.dt, action_mode  # checked by it
        if identifier is not None and identifier.n_inputs % WINDOW:
            raise ValueError(f"the identifier takes {identifier.n_inputs} inputs, not k x {WINDOW}")
        self.n_out = identifier.n_outputs if identifier is not None else 2

    def _probe(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        return np.full(n, self.limits.phi_max), np.full(n, self.limits.phid_max)

    def _fresh(self, n: int, obs_dim: int) -> _State:
        A, rate = self._probe(n)
        z = np.zeros(n)
        return _State(
            self.gait(A, rate), z.copy(), np.zeros(n, int), np.zeros((n, WINDOW, obs_dim)),
            np.zeros((n, self.n_out)), z.copy(), np.zeros(n, bool), obs_dim,
        )  # fmt: skip

    def gait(self, amplitude: np.ndarray, rate: np.ndarray) -> StrokeGait:
        """The gait of a batch, first driving the strokes (amplitude, rate): the probe's."""
        lim = self.limits
        return StrokeGait(amplitude, rate, lim.phidd_max, self.dt, lim, self.action_mode)

    def predict(
        self,
        observation: np.ndarray,
        state: _State | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, _State]:
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        obs2 = obs[None] if single else obs
        if obs2.ndim != 2 or not np.all(np.isfinite(obs2)):
            raise ValueError(f"observations must be finite, of shape (n, d), got {obs.shape}")
        n, d = obs2.shape
        if self.identifier is not None and d * WINDOW != self.identifier.n_inputs:
            raise ValueError(
                f"observations of {d} values: the identifier reads {WINDOW} x "
                f"{self.identifier.n_inputs // WINDOW}"
            )
        if not isinstance(state, _State) or state.t.shape != (n,) or state.obs_dim != d:
            state = self._fresh(n, d)
        elif episode_start is not None:
            rows = np.asarray(episode_start, dtype=bool).reshape(n)
            if rows.any():
                new = self._fresh(n, d)
                for name in ("t", "k", "window", "estimate_sum", "estimates", "switched"):
                    getattr(state, name)[rows] = getattr(new, name)[rows]
                pairs = zip(new.gait.stroke_args(), state.gait.stroke_args(), strict=True)
                state.gait.set_strokes(*(np.where(rows, a, b) for a, b in pairs))
        s = state
        s.window[:, :-1] = s.window[:, 1:]
        s.window[:, -1] = obs2
        s.k += 1
        due = (s.k >= FIRST_ESTIMATE) & (s.k <= PROBE_STEPS) & ((s.k - FIRST_ESTIMATE) % EVERY == 0)
        if due.any():
            x = s.window[due].reshape(int(due.sum()), -1)
            if self.record is not None:
                self.record.append((np.flatnonzero(due), x.astype(np.float32)))
            if self.identifier is not None:
                s.estimate_sum[due] += self.identifier(x)
                s.estimates[due] += 1
        actions, t_next = s.gait.predict(obs2, state=s.t)
        T = np.broadcast_to(s.gait.T, (n,))
        wrap = np.floor(t_next / T) > np.floor(s.t / T)  # a period boundary within this step
        switch = wrap & (s.k > PROBE_STEPS) & ~s.switched & (s.estimates > 0)
        if switch.any():
            assert self.identifier is not None  # there are estimates
            est = s.estimate_sum[switch] / s.estimates[switch, None]
            cols = [np.array(np.broadcast_to(a, (n,)), float) for a in s.gait.stroke_args()]
            stroke = self.stroke(est)
            for j, col in enumerate(cols):
                col[switch] = stroke[:, j]
            phase = t_next - np.floor(t_next / T) * T  # past the boundary: phi = 0, rising
            s.gait.set_strokes(*cols)
            t_next = np.where(switch, phase, t_next)
            s.switched |= switch
        s.t = t_next
        return (actions[0] if single else actions), s

    def stroke(self, estimate: np.ndarray) -> np.ndarray:
        """The stroke (amplitude, rate) driven for the mean estimate (n, 2): within the
        drive's limits, and at a limit where the estimate is within the identifier's
        ``snap`` of it."""
        snap = self.identifier.snap if self.identifier is not None else np.zeros(2)
        top = np.array([self.limits.phi_max, self.limits.phid_max])
        out = np.clip(estimate, [0.1, 1.0], top)
        return np.where(out >= top - snap, top, out)

    def strokes(self, state: _State) -> dict[str, np.ndarray]:
        """Each env's stroke now: amplitude, rate, and whether it is its own (switched)."""
        n = state.t.shape[0]
        names = ("amplitude", "rate", "waist")
        args = state.gait.stroke_args()
        out = {k: np.broadcast_to(a, (n,)).copy() for k, a in zip(names, args, strict=False)}
        return out | {"switched": state.switched.copy()}


#: The teacher's (roller_racer.lab.teacher) action, and its student's estimate of it, as a
#: stroke. The strokes an action in [-1, 1]^2 maps to: amplitude centre and half-range (rad),
#: rate centre and half-range (rad/s); beyond [-1, 1] the stroke is clipped to the
#: drive's limits and to the floors AMP_MIN, RATE_MIN
AMP_CENTRE, AMP_HALF = 0.55, 0.25
RATE_CENTRE, RATE_HALF = 7.0, 3.0
AMP_MIN, RATE_MIN = 0.2, 2.0
#: ``--waist``: an action in [-1, 1]^3 names a waisted stroke (``WaistedStrokeGait``): the
#: amplitude as above, the waist's rate within 2-10 rad/s (centre, half-range; the slow
#: vehicles' best gaits cross the waist at 2.8-5.5 rad/s), and the waist's width as a share
#: (-1: none, 1: the widest, which is the stroke) of the widest the stroke allows
WAIST_RATE_CENTRE, WAIST_RATE_HALF = 6.0, 4.0
WAIST_SHARE_CENTRE, WAIST_SHARE_HALF = 0.5, 0.5


def strokes(actions: np.ndarray, limits: Limits) -> tuple[np.ndarray, ...]:
    """The strokes of actions (n, 2): (amplitude, rate), or of actions (n, 3): the waisted
    strokes (amplitude, rate, waist), within the drive's limits (a waisted stroke's rate is
    also within reach of its amplitude: rate^2 <= 2 phidd_max A)."""
    a = np.asarray(actions, dtype=np.float64)
    a = a.reshape(-1, a.shape[-1] if a.ndim and a.shape[-1] == 3 else 2)
    amp = np.clip(AMP_CENTRE + AMP_HALF * a[:, 0], AMP_MIN, limits.phi_max)
    if a.shape[1] == 2:
        rate = np.clip(RATE_CENTRE + RATE_HALF * a[:, 1], RATE_MIN, limits.phid_max)
        return amp, rate
    rate = np.clip(WAIST_RATE_CENTRE + WAIST_RATE_HALF * a[:, 1], RATE_MIN, limits.phid_max)
    rate = np.minimum(rate, np.sqrt(2.0 * limits.phidd_max * amp))
    share = np.clip(WAIST_SHARE_CENTRE + WAIST_SHARE_HALF * a[:, 2], 0.0, 1.0)
    return amp, rate, share * WaistedStrokeGait.widest(amp, rate, limits.phidd_max)


def gait_of(
    stroke: tuple[np.ndarray, ...], dt: float, limits: Limits, action_mode: str
) -> StrokeGait:
    """The gait driving ``strokes``'s strokes: ``StrokeGait``, or ``WaistedStrokeGait``."""
    if len(stroke) == 2:
        return StrokeGait(stroke[0], stroke[1], limits.phidd_max, dt, limits, action_mode)
    amp, rate, waist = stroke
    return WaistedStrokeGait(amp, rate, waist, limits.phidd_max, dt, limits, action_mode)


class StudentStroke(AdaptiveStroke):
    """``AdaptiveStroke`` whose identifier (the student) estimates the teacher's action,
    unclipped: the stroke it drives is ``strokes`` of the mean estimate (a waisted stroke
    where the teacher's are: an identifier of three outputs)."""

    def gait(self, amplitude: np.ndarray, rate: np.ndarray) -> StrokeGait:
        if self.n_out == 2:
            return super().gait(amplitude, rate)
        lim = self.limits
        widest = WaistedStrokeGait.widest(amplitude, rate, lim.phidd_max)
        return WaistedStrokeGait(
            amplitude, rate, widest, lim.phidd_max, self.dt, lim, self.action_mode
        )

    def stroke(self, estimate: np.ndarray) -> np.ndarray:
        return np.stack(strokes(estimate, self.limits), axis=1)


def probe(
    spread: float,
    vehicles: int,
    seed: int,
    env_kwargs: dict[str, Any] | None = None,
    batch: int = 2000,
) -> tuple[np.ndarray, list[dict[str, float]]]:
    """The probe on ``vehicles`` vehicles within ``spread`` (reset seeds seed.., the vehicles
    ``robustness.draw`` draws; ``batch`` at a time): the windows the estimates are taken
    from, (estimates per vehicle, vehicles, inputs), and each vehicle's parameters."""
    kw = {k: v for k, v in (env_kwargs or {}).items() if k != "domain_randomization"}
    windows, params = [], []
    for start in range(seed, seed + vehicles, batch):
        n = min(batch, seed + vehicles - start)
        env = RollerRacerVectorEnv(n, domain_randomization=spread, max_episode_steps=None, **kw)
        obs, _ = env.reset(seed=list(range(start, start + n)))
        params += [env.env_params(i) for i in range(n)]
        record: list[tuple[np.ndarray, np.ndarray]] = []
        policy = AdaptiveStroke(None, env.dt, env.limits, env.action_mode, record=record)
        state, first = None, np.ones(n, dtype=bool)
        for _ in range(PROBE_STEPS):
            action, state = policy.predict(obs, state, first)
            first[:] = False
            obs, _, terminated, _, _ = env.step(np.asarray(action, dtype=np.float32))
            if terminated.any():
                bad = np.flatnonzero(terminated) + start
                raise RuntimeError(f"numerical failure on vehicle(s) {bad}")
        for rows, _ in record:
            assert np.array_equal(rows, np.arange(n))  # every vehicle at every estimate
        windows.append(np.stack([x for _, x in record]))
    return np.concatenate(windows, axis=1), params


def probe_windows(
    spread: float,
    vehicles: int,
    seed: int,
    env_kwargs: dict[str, Any] | None = None,
) -> tuple[np.ndarray, list[dict[str, float]], list[dict[str, Any]]]:
    """``probe``'s windows and parameters, with each vehicle's best stroke (the same order)."""
    windows, params = probe(spread, vehicles, seed, env_kwargs)
    kw = {k: v for k, v in (env_kwargs or {}).items() if k != "domain_randomization"}
    return windows, params, analysis.best_strokes(params, kw)


def check_student_args(spread: float, holdout: float, epochs: int) -> None:
    """The checks every identifier's command makes of its shared flags (a UserError)."""
    from roller_racer.lab.cli import UserError

    if not 0 < spread < 1:
        raise UserError(f"--spread must be in (0, 1), got {spread}")
    if not 0 < holdout < 0.5:
        raise UserError(f"--holdout must be in (0, 0.5), got {holdout}")
    if epochs < 1:
        raise UserError(f"--epochs must be >= 1, got {epochs}")


def fit(
    x: np.ndarray,
    y: np.ndarray,
    hidden: tuple[int, ...] = (256, 256),
    epochs: int = 40,
    seed: int = 0,
    lr: float = 1e-3,
    batch_size: int = 512,
) -> Identifier:
    """Least-squares regression of the normalised targets ``y`` (n, 2 or 3) on the normalised
    inputs ``x`` (n, m) by an MLP with tanh hidden layers (torch, Adam)."""
    import torch as th

    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    x_mean, x_std = x.mean(axis=0), x.std(axis=0) + 1e-6
    y_mean, y_std = y.mean(axis=0), y.std(axis=0) + 1e-9
    # float32, as torch's own default: twice as fast as float64 here, and the stored
    # weights are float32
    gen = th.Generator().manual_seed(seed)
    th.manual_seed(seed)
    sizes = [x.shape[1], *hidden, y.shape[1]]
    layers: list[th.nn.Module] = []
    for i, (m, k) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        layers += [th.nn.Linear(m, k)] + ([th.nn.Tanh()] if i < len(sizes) - 2 else [])
    net = th.nn.Sequential(*layers)
    opt = th.optim.Adam(net.parameters(), lr)
    xt = th.as_tensor((x - x_mean) / x_std, dtype=th.float32)
    yt = th.as_tensor((y - y_mean) / y_std, dtype=th.float32)
    for _ in range(epochs):
        perm = th.randperm(len(xt), generator=gen)
        for i in range(0, len(xt), batch_size):
            b = perm[i : i + batch_size]
            loss = ((net(xt[b]) - yt[b]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    linear = [m for m in net if isinstance(m, th.nn.Linear)]
    # stored as float32 (the file is half the size), and used so from here on
    weights = [
        (m.weight.detach().numpy().T.astype(np.float32), m.bias.detach().numpy().astype(np.float32))
        for m in linear
    ]
    return Identifier(weights, x_mean, x_std, y_mean, y_std)


def targets(best: list[dict[str, Any]], min_bound: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """The best strokes (amplitude, rate) and which vehicles have a forward one (a speed
    >= ``min_bound``; the others' strokes are no target: every stroke drives them back)."""
    y = np.array([[b["amplitude"], b["rate"]] for b in best])
    return y, np.array([b["speed"] >= min_bound for b in best])


#: the amplitude snaps ``best_snap`` tries (rad)
SNAPS = tuple(np.round(np.arange(0.0, 0.0301, 0.0025), 4))


def best_snap(
    ident: Identifier,
    estimates: np.ndarray,
    params: list[dict[str, float]],
    best: list[dict[str, Any]],
    env_kwargs: dict[str, Any],
) -> np.ndarray:
    """The snap (amplitude, rate) that drives the held-out vehicles (their mean estimates,
    parameters and best strokes) fastest on average, each as a share of its own bound:
    the amplitude's from ``SNAPS``, the rate's the 95th percentile of how far below the
    rate limit the vehicles whose best rate is at it are estimated."""
    limits = policy_limits(env_kwargs)
    at = np.array([b["rate"] for b in best]) >= limits.phid_max * (1 - 1e-9)
    below = np.maximum(limits.phid_max - estimates[at, 1], 0.0)
    rate_snap = float(np.quantile(below, 0.95)) if at.sum() >= 5 else 0.0
    bound = np.array([b["speed"] for b in best])
    policy = AdaptiveStroke(ident, limits=limits)
    memo: dict[tuple[int, float, float], float] = {}
    scores = []
    for a_snap in SNAPS:
        ident.snap = np.array([a_snap, rate_snap])
        strokes = policy.stroke(estimates)
        total = 0.0
        for i, (A, u) in enumerate(strokes):
            key = (i, float(A), float(u))
            if key not in memo:
                speed = analysis.stroke_speed(float(A), float(u), params[i], limits)
                memo[key] = speed / bound[i]
            total += memo[key]
        scores.append(total / len(strokes))
    return np.array([SNAPS[int(np.argmax(scores))], rate_snap])


def policy_limits(env_kwargs: dict[str, Any]) -> Any:
    """The drive's limits of the env ``env_kwargs`` makes."""
    return RollerRacerVectorEnv(1, **env_kwargs).limits


#: the algo names of agents that drive a stroke their identifier reads: this module's and
#: the student of ``roller_racer.lab.teacher``
ALGOS = (ALGO, "ppo_teacher_student")


@dataclass
class Args:
    out: str
    """the agent's folder (config.yaml, identifier.npz, training.json)"""
    spread: float = 0.1
    """the training vehicles: every Table II parameter within +-spread"""
    vehicles: int = 6000
    """how many training vehicles"""
    seed: int = 1000
    """the training vehicles are reset seeds seed..seed+vehicles-1"""
    holdout: float = 0.1
    """the share of the training vehicles held out to measure the identifier's error"""
    epochs: int = 40
    """passes over the windows"""
    torch_threads: int = 2
    """torch threads for the regression"""


def main(argv: list[str] | None = None) -> dict[str, Any]:
    from roller_racer.lab.cli import UserError, output_dir, parse_dataclass

    args = parse_dataclass(Args, argv, __doc__)
    import torch

    check_student_args(args.spread, args.holdout, args.epochs)
    if args.vehicles < 10:
        raise UserError(f"--vehicles must be >= 10, got {args.vehicles}")
    torch.set_num_threads(args.torch_threads)
    out = output_dir(args.out, "out")
    with files.FolderLock(out, "the agent's folder"):  # one writer of the folder at a time
        return _train(args, out)


def _train(args: Args, out: Path) -> dict[str, Any]:
    """``main``'s training, into the agent's folder ``out`` (held by ``main``)."""
    env_kwargs: dict[str, Any] = {"action_mode": "velocity"}
    t0 = time.perf_counter()
    print(
        f"Probing {args.vehicles} vehicles within +-{args.spread:.0%} (reset seeds "
        f"{args.seed}..{args.seed + args.vehicles - 1}) and solving their best strokes ...",
        flush=True,
    )
    windows, params, best = probe_windows(args.spread, args.vehicles, args.seed, env_kwargs)
    y, forward = targets(best)
    n_test = int(round(args.holdout * args.vehicles))
    train_rows = np.flatnonzero(forward[n_test:]) + n_test
    test_rows = np.flatnonzero(forward[:n_test])
    e, _, m = windows.shape
    print(
        f"  {e} windows per vehicle, {forward.sum()} vehicles with a forward stroke "
        f"({time.perf_counter() - t0:.0f} s); fitting on {len(train_rows)} ...",
        flush=True,
    )
    x_train = windows[:, train_rows].reshape(-1, m)
    y_train = np.tile(y[train_rows], (e, 1))
    ident = fit(x_train, y_train, epochs=args.epochs, seed=args.seed)
    est = np.mean([ident(windows[j, test_rows]) for j in range(e)], axis=0)
    ident.snap[:] = best_snap(
        ident, est, [params[i] for i in test_rows], [best[i] for i in test_rows], env_kwargs
    )
    err = np.abs(est - y[test_rows])
    snapped = AdaptiveStroke(ident, limits=policy_limits(env_kwargs)).stroke(est)
    err_snapped = np.abs(snapped - y[test_rows])
    report = {
        "held_out_vehicles": len(test_rows),
        "snap": ident.snap.tolist(),
        "amplitude_error_median_snapped": float(np.median(err_snapped[:, 0])),
        "amplitude_error_p90_snapped": float(np.quantile(err_snapped[:, 0], 0.9)),
        "amplitude_error_median": float(np.median(err[:, 0])),
        "amplitude_error_p90": float(np.quantile(err[:, 0], 0.9)),
        "rate_error_median": float(np.median(err[:, 1])),
        "rate_error_p90": float(np.quantile(err[:, 1], 0.9)),
        "amplitude_spread": float(np.std(y[test_rows, 0])),
        "seconds": time.perf_counter() - t0,
    }
    out.mkdir(parents=True, exist_ok=True)
    files.save(out / "identifier.npz", ident.save)
    cfg = {
        "algo": ALGO,
        "env": env_kwargs,
        "identifier": {
            "spread": args.spread,
            "vehicles": args.vehicles,
            "seed": args.seed,
            "holdout": args.holdout,
            "epochs": args.epochs,
            "window": WINDOW,
            "probe_steps": PROBE_STEPS,
            "first_estimate": FIRST_ESTIMATE,
            "every": EVERY,
            "hidden": [w.shape[1] for w, _ in ident.weights[:-1]],
        },
    }
    files.write_yaml(out / "config.yaml", cfg)
    files.write_json(out / "training.json", report, indent=2)
    print(
        f"Held-out vehicles ({len(test_rows)}): amplitude error median "
        f"{report['amplitude_error_median']:.4f} rad (90th percentile "
        f"{report['amplitude_error_p90']:.4f}; the amplitudes' spread "
        f"{report['amplitude_spread']:.3f}), "
        f"rate error median {report['rate_error_median']:.3f} rad/s; snapped to a limit "
        f"within {ident.snap[0]:.4f} rad, {ident.snap[1]:.3f} rad/s: amplitude error median "
        f"{report['amplitude_error_median_snapped']:.4f} (90th percentile "
        f"{report['amplitude_error_p90_snapped']:.4f}); "
        f"{report['seconds']:.0f} s -> {out}",
        flush=True,
    )
    return report
