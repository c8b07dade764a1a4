"""``roller-racer throughput`` (or ``bench``): env-steps per second of the native vector env,
in the kernel alone and through the Python API, beside a plain NumPy implementation of the
same step, in one run.

The NumPy step is written for this benchmark only: the same drive (braking clip, slew), the
same RK4 in momentum form with the same substeps, the same reward and observation, vectorised
over the batch. It is what a careful NumPy env would do; the kernel's speed-up is measured
against it.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from roller_racer import files
from roller_racer.env import RollerRacerVectorEnv
from roller_racer.params import Limits, RacerParams


class NumpyRacer:
    """The env step of the default RollerRacer-v0 in NumPy, vectorised over ``n`` envs."""

    def __init__(
        self,
        n: int,
        params: RacerParams | None = None,
        limits: Limits | None = None,
        dt: float = 0.02,
        substeps: int = 4,
        seed: int = 0,
    ) -> None:
        p = (params or RacerParams()).as_dict()
        self.lim = limits or Limits()
        self.n, self.dt, self.substeps = n, dt, substeps
        self.h = dt / substeps
        self.dv = self.lim.phidd_max * self.h
        self.c1, self.c2 = p["c1"], p["c2"]
        self.J1 = (
            p["I1"]
            + p["I2"]
            + p["m1"] * p["a1"] ** 2
            + p["m2"] * (p["a2"] ** 2 + p["c1"] ** 2 - p["c2"] ** 2)
        )
        self.J2 = p["I2"] + p["m2"] * (p["a2"] ** 2 - p["c2"] ** 2)
        self.delta = p["c1"] * p["a2"] * p["m2"] - p["c2"] * p["a1"] * p["m1"]
        self.eps = p["m1"] * p["a1"] - p["c1"] * p["m2"]
        self.M = p["m1"] + p["m2"]
        self.kb = p["b1"] ** 2 * p["k1"] + p["b2"] ** 2 * p["k2"]
        self.k1, self.k2 = p["k1"], p["k2"]
        self.dcos = p["c1"] * p["k2"] * (p["b2"] ** 2 - p["c2"] ** 2)
        self.dconst = p["c2"] * (p["b1"] ** 2 * p["k1"] + p["c1"] ** 2 * p["k2"])
        self.w = 1 - np.exp(-dt / 1.0)
        rng = np.random.default_rng(seed)
        self.phi = rng.uniform(-0.1, 0.1, n)
        self.p = rng.uniform(-0.1, 0.1, n)
        self.psi = rng.uniform(-0.1, 0.1, n)
        self.u = np.zeros(n)
        self.x = np.zeros(n)
        self.y = np.zeros(n)
        self.ax, self.ay = np.cos(self.psi), np.sin(self.psi)

    def load(self, states: list[dict[str, float]]) -> None:
        """Copies the kernel's per-env states (``state_dict``) into this batch."""
        for key, attr in (
            ("p", "p"),
            ("phi", "phi"),
            ("phid", "u"),
            ("psi", "psi"),
            ("x", "x"),
            ("y", "y"),
            ("axis_x", "ax"),
            ("axis_y", "ay"),
        ):
            setattr(self, attr, np.array([s[key] for s in states]))

    def _terms(self, phi: np.ndarray):
        s, c = np.sin(phi), np.cos(phi)
        S1 = self.c1 * c + self.c2
        S2 = self.c1 + self.c2 * c
        s2 = s * s
        den = self.J1 * s2 + self.M * S1 * S1
        A = -s * (self.J1 * S2 + self.delta * S1) / (S1 * den)
        C = 2 * (self.kb * s2 + self.k1 * S1 * S1 + self.k2 * S2 * S2) / den
        D = 2 * s * (self.dcos * c - self.dconst) / den
        E = -(
            self.J1 * self.c1 * self.c2 * s2
            - S1 * (self.c1 * self.delta * c + self.eps * self.c2 * S1)
        ) / (S1 * den)
        num = self.J1 * self.c2 - self.J2 * S1
        beta = -s * num / den
        dden = 2 * s * (self.J1 * c - self.M * self.c1 * S1)
        dbeta = -((c * num + s * self.J2 * self.c1 * s) / den - s * num * dden / den**2)
        return s, S1, A, C, D, E, beta, dbeta

    def _deriv(self, t, u, p, psi):
        s, S1, A, C, D, E, beta, dbeta = t
        v1 = p + beta * u
        dp = (u * A - C) * v1 + (E * u + D) * u - dbeta * u * u
        om = -(v1 * s + self.c2 * u) / S1
        v2 = -self.c1 * om
        sp, cp = np.sin(psi), np.cos(psi)
        return dp, om, v1 * cp - v2 * sp, v1 * sp + v2 * cp

    def _braking(self, room: np.ndarray) -> np.ndarray:
        room = np.maximum(room, 0.0)
        q = room / (self.h * self.dv)
        n = np.floor((np.sqrt(1 + 8 * q) - 1) / 2)
        n = np.where((n + 1) * (n + 2) / 2 <= q, n + 1, n)
        n = np.where((n > 0) & (n * (n + 1) / 2 > q), n - 1, n)
        return (room / self.h + self.dv * n * (n + 1) / 2) / (n + 1)

    def step(self, action: np.ndarray):
        a = np.clip(action.reshape(-1).astype(np.float64), -1, 1)
        lim = self.lim
        u_cmd = np.clip(a * lim.phid_max, -lim.phid_max, lim.phid_max)
        x0, y0 = self.x.copy(), self.y.copy()
        h = self.h
        for _ in range(self.substeps):
            up = self._braking(lim.phi_max - self.phi)
            down = self._braking(lim.phi_max + self.phi)
            target = np.clip(u_cmd, -down, up)
            step = target - self.u
            self.u = np.where(np.abs(step) <= self.dv, target, self.u + np.copysign(self.dv, step))
            u = self.u
            t0 = self._terms(self.phi)
            tm = self._terms(self.phi + 0.5 * h * u)
            t1 = self._terms(self.phi + h * u)
            k1 = self._deriv(t0, u, self.p, self.psi)
            k2 = self._deriv(tm, u, self.p + 0.5 * h * k1[0], self.psi + 0.5 * h * k1[1])
            k3 = self._deriv(tm, u, self.p + 0.5 * h * k2[0], self.psi + 0.5 * h * k2[1])
            k4 = self._deriv(t1, u, self.p + h * k3[0], self.psi + h * k3[1])
            wgt = h / 6
            self.p = self.p + wgt * (k1[0] + 2 * (k2[0] + k3[0]) + k4[0])
            self.psi = self.psi + wgt * (k1[1] + 2 * (k2[1] + k3[1]) + k4[1])
            self.x = self.x + wgt * (k1[2] + 2 * (k2[2] + k3[2]) + k4[2])
            self.y = self.y + wgt * (k1[3] + 2 * (k2[3] + k3[3]) + k4[3])
            self.phi = np.clip(self.phi + h * u, -lim.phi_max, lim.phi_max)
        forward = ((self.x - x0) * self.ax + (self.y - y0) * self.ay) / self.dt
        reward = forward - 1e-4 * a * a
        cp, sp = np.cos(self.psi), np.sin(self.psi)
        nx, ny = self.ax + self.w * (cp - self.ax), self.ay + self.w * (sp - self.ay)
        norm = np.hypot(nx, ny)
        self.ax, self.ay = nx / norm, ny / norm
        t = self._terms(self.phi)
        v1 = self.p + t[6] * self.u
        om = -(v1 * t[0] + self.c2 * self.u) / t[1]
        obs = np.stack(
            [self.phi, self.u, v1, om, sp * self.ax - cp * self.ay, cp * self.ax + sp * self.ay],
            axis=1,
        ).astype(np.float32)
        return obs, reward


def _rate(fn, n: int, min_seconds: float) -> float:
    """Env-steps per second of ``fn`` (one batch step of ``n`` envs per call)."""
    fn()  # warm-up
    calls, t0 = 0, time.perf_counter()
    while True:
        fn()
        calls += 1
        el = time.perf_counter() - t0
        if el >= min_seconds:
            return calls * n / el


def run(batches=(1, 64, 1024, 4096), min_seconds: float = 1.0) -> list[dict[str, Any]]:
    rows = []
    for n in batches:
        env = RollerRacerVectorEnv(num_envs=n, max_episode_steps=1000)
        env.reset(seed=0)
        acts = [np.full((n, 1), s, np.float32) for s in (1.0, -1.0)]
        k = [0]

        def py_step(env=env, acts=acts, k=k):
            env.step(acts[(k[0] // 25) % 2])
            k[0] += 1

        py = _rate(py_step, n, min_seconds)
        core = env._batch.core
        steps = max(10, int(min_seconds * 4e6 / n))
        kernel = {}
        for threads in (1, 2):
            core.bench(10, threads)
            kernel[threads] = steps * n / core.bench(steps, threads)
        core.kernel = "scalar"  # the same step one env at a time, for the lanes' speed-up
        core.bench(10, 1)
        scalar = steps * n / core.bench(steps, 1)
        core.kernel = "auto"
        npr = NumpyRacer(n)
        j = [0]

        def np_step(npr=npr, acts=acts, j=j):
            npr.step(acts[(j[0] // 25) % 2])
            j[0] += 1

        nps = _rate(np_step, n, min_seconds)
        rows.append(
            {
                "batch": n,
                "simd": core.resolved_kernel,
                "scalar_1_thread": scalar,
                "kernel_1_thread": kernel[1],
                "kernel_2_threads": kernel[2],
                "second_core_speedup": kernel[2] / kernel[1],
                "python_api": py,
                "numpy": nps,
                "python_over_numpy": py / nps,
                "python_overhead_us": (n / py - n / kernel[2]) * 1e6,
            }
        )
    return rows


def run_sb3(batches=(16, 256), min_seconds: float = 1.0) -> list[dict[str, Any]] | None:
    """SB3 VecEnvs as ``make_vec_env`` builds them (what rl-zoo3 trains on): the zoo's
    DummyVecEnv of Monitor-wrapped single envs beside ``native_vec_env`` (one
    RollerRacerVecEnv under a VecMonitor); None without stable-baselines3."""
    try:
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import DummyVecEnv

        from roller_racer.sb3 import native_vec_env
    except ImportError:
        return None
    rows = []
    for n in batches:
        row: dict[str, Any] = {"batch": n}
        builders: tuple[tuple[str, Any], ...] = (("dummy", DummyVecEnv), ("native", native_vec_env))
        for name, cls in builders:
            # SB3 types vec_env_cls as a class; any callable of the factories works
            venv = make_vec_env("RollerRacer-v0", n_envs=n, seed=0, vec_env_cls=cls)
            venv.reset()
            acts = [np.full((n, 1), s, np.float32) for s in (1.0, -1.0)]
            k = [0]

            def step(venv=venv, acts=acts, k=k):
                venv.step(acts[(k[0] // 25) % 2])
                k[0] += 1

            row[name] = _rate(step, n, min_seconds)
            venv.close()
        row["speedup"] = row["native"] / row["dummy"]
        rows.append(row)
    return rows


def main(json_out: str | None = None, min_seconds: float = 1.0) -> list[dict[str, Any]]:
    rows = run(min_seconds=min_seconds)
    head = (
        "batch",
        "scalar 1 thr",
        "kernel 1 thr",
        "kernel 2 thr",
        "2nd core",
        "Python API",
        "NumPy",
        "API / NumPy",
        "overhead/call",
    )
    print(
        "env-steps per second (M/s); kernel = lanes of 4 envs"
        f" ({rows[0]['simd']}), scalar = one env at a time;"
        " overhead = Python API time per call minus kernel time"
    )
    print("| " + " | ".join(head) + " |")
    print("|" + "---:|" * len(head))
    for r in rows:
        print(
            f"| {r['batch']} | {r['scalar_1_thread'] / 1e6:.2f} | {r['kernel_1_thread'] / 1e6:.2f}"
            f" | {r['kernel_2_threads'] / 1e6:.2f}"
            f" | {r['second_core_speedup']:.2f}x | {r['python_api'] / 1e6:.2f} | "
            f"{r['numpy'] / 1e6:.3g} | {r['python_over_numpy']:.1f}x | "
            f"{r['python_overhead_us']:.1f} us |"
        )
    sb3 = run_sb3(min_seconds=min_seconds)
    if sb3 is not None:
        print(
            "\nSB3 VecEnvs from make_vec_env (rl-zoo3's envs), env-steps per second:"
            " DummyVecEnv of Monitor-wrapped envs (the zoo's default) and native_vec_env"
            " (--gym-packages roller_racer.lab.zoo)"
        )
        print("| batch | DummyVecEnv | native_vec_env | speed-up |")
        print("|---:|---:|---:|---:|")
        for r in sb3:
            print(f"| {r['batch']} | {r['dummy']:.3g} | {r['native']:.3g} | {r['speedup']:.0f}x |")
    if json_out:
        Path(json_out).parent.mkdir(parents=True, exist_ok=True)
        files.write_json(json_out, {"native_vector_env": rows, "sb3_make_vec_env": sb3})
    return rows
