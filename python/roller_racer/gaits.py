"""Analytic gaits as policies: the paper's control family (5) and the sinusoid (6).

A gait acts through the env's own step, like a learned policy, so learned and analytic
gaits are measured on identical terms. It closes the loop on the observed phi: the
commanded rate is (phi_gait(t + dt) - phi_observed) / dt (in position mode the target angle
is phi_gait(t + dt)). An open-loop rate command would let phi drift under the drive's slew,
adding a phi0 that turns the straight gait into circles.
"""

from __future__ import annotations

from collections.abc import Callable
from math import comb, prod
from typing import Any

import numpy as np

from roller_racer.params import Limits, check_real, check_reals, coerce_limits


def _batched(
    observation: np.ndarray, state: Any, episode_start: Any, initial: float
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Observations as (n, dim), the per-env policy state (``initial`` where none is given
    or an episode starts), and whether the input was batched."""
    obs = np.asarray(observation, dtype=np.float64)
    batched = obs.ndim == 2
    obs2 = obs if batched else obs[None]
    n = obs2.shape[0]
    st = np.full(n, initial) if state is None else np.array(state, dtype=float).reshape(n)
    if episode_start is not None:
        st = np.where(np.asarray(episode_start, dtype=bool).reshape(n), initial, st)
    return obs2, st, batched


class _Tracking:
    """A gait phi(t) tracked through the env: the commanded rate is
    (phi(t + dt) - phi_observed) / dt (in position mode the target angle is phi(t + dt))."""

    dt: float
    limits: Limits
    action_mode: str

    def _set_tracking(
        self, dt: float, limits: Limits | dict[str, float] | None, action_mode: str
    ) -> None:
        """Checks and sets what every tracked gait shares: its step, limits and action mode."""
        self.dt = check_real(dt, "dt", 0.0, low_open=True)
        if action_mode not in ("velocity", "position"):
            raise ValueError(f"action_mode must be 'velocity' or 'position', got {action_mode!r}")
        self.limits = coerce_limits(limits)
        self.action_mode = action_mode

    def phi(self, t: np.ndarray | float) -> np.ndarray:
        raise NotImplementedError

    def predict(
        self,
        observation: np.ndarray,
        state: np.ndarray | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        obs2, t, batched = _batched(observation, state, episode_start, 0.0)
        if self.action_mode == "velocity":
            a = self._rate(t, obs2[:, 0]) / self.limits.phid_max
        else:
            a = self.phi(t + self.dt) / self.limits.phi_max
        actions = np.clip(a, -1.0, 1.0).astype(np.float32)[:, None]
        return (actions if batched else actions[0]), t + self.dt

    def _rate(self, t: np.ndarray, phi_observed: np.ndarray) -> np.ndarray:
        """The commanded rate at clock t (velocity mode)."""
        return (self.phi(t + self.dt) - phi_observed) / self.dt


class NSharpGait(_Tracking):
    """phi(t) = alpha C_N sum_j (-1)^j binom(N, j) sin^(2j+1)(w t) / (2j+1) + phi0.

    C_N = prod_{n=1..N} (2n+1)/(2n), so that max |phi - phi0| = alpha; w = 2 pi / T.
    ``predict`` has SB3's signature; the returned state is the time of each env (s).
    """

    def __init__(
        self,
        alpha: float,
        N: int,
        T: float = 1.0,
        phi0: float = 0.0,
        dt: float = 0.02,
        limits: Limits | dict[str, float] | None = None,
        action_mode: str = "velocity",
    ) -> None:
        if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 0:
            raise ValueError(f"N must be an int >= 0, got {N!r}")
        T = check_real(T, "T", 0.0, low_open=True)
        self._set_tracking(dt, limits, action_mode)
        # the gait swings over phi0 +- alpha, which the drive's joint limit must hold
        pm = self.limits.phi_max
        phi0 = check_real(phi0, "phi0", -pm, pm, why=" (the drive's phi_max)")
        alpha = check_real(
            alpha, "alpha", 0.0, pm - abs(phi0), why=" (phi_max - |phi0|: the joint limit)"
        )
        self.alpha, self.N, self.T, self.phi0 = alpha, int(N), T, phi0
        self._c = prod((2 * n + 1) / (2 * n) for n in range(1, self.N + 1))
        self._coef = np.array(
            [(-1) ** j * comb(self.N, j) / (2 * j + 1) for j in range(self.N + 1)]
        )

    def phi(self, t: np.ndarray | float) -> np.ndarray:
        """The gait's angle at time(s) t."""
        s = np.sin(2 * np.pi * np.asarray(t, dtype=float) / self.T)
        powers = np.stack([s ** (2 * j + 1) for j in range(self.N + 1)])
        return self.alpha * self._c * np.tensordot(self._coef, powers, axes=1) + self.phi0

    def __repr__(self) -> str:
        return f"NSharpGait(alpha={self.alpha}, N={self.N}, T={self.T}, phi0={self.phi0})"


class SinusoidGait(NSharpGait):
    """phi(t) = alpha sin(2 pi t / T): the family (5) with N = 0 (the paper's eq. (6))."""

    def __init__(self, alpha: float, T: float = 1.0, **kwargs: Any) -> None:
        super().__init__(alpha, 0, T, **kwargs)

    def __repr__(self) -> str:
        return f"SinusoidGait(alpha={self.alpha}, T={self.T})"


class TabulatedGait(_Tracking):
    """Any periodic gait phi(t), given as a function of time and its period, as a policy that
    tracks it like ``NSharpGait`` (commanded rate (phi(t + dt) - phi_observed) / dt).

    The clock starts at the gait's first upward zero crossing (where the env's reset puts the
    joint), so that tracking begins without a jump. ``predict`` has SB3's signature; the
    returned state is the time of each env (s). ``OptimalGait.policy()`` builds one.
    """

    def __init__(
        self,
        phi: Callable[[np.ndarray], np.ndarray],
        period: float,
        dt: float = 0.02,
        limits: Limits | dict[str, float] | None = None,
        action_mode: str = "velocity",
    ) -> None:
        period = check_real(period, "period", 0.0, low_open=True)
        if not callable(phi):
            raise ValueError(f"phi must be a function of time, got {type(phi).__name__}")
        self._set_tracking(dt, limits, action_mode)
        self._phi, self.T = phi, period
        grid = np.linspace(0.0, self.T, 2001)
        v = np.asarray(phi(grid))
        up = np.flatnonzero((v[:-1] < 0) & (v[1:] >= 0))
        self.offset = float(grid[up[0]]) if len(up) else 0.0

    def phi(self, t: np.ndarray | float) -> np.ndarray:
        """The gait's angle at time(s) t after the clock starts."""
        return np.asarray(self._phi(np.asarray(t, dtype=float) + self.offset))

    def __repr__(self) -> str:
        return f"TabulatedGait(period={self.T})"


class StrokeGait(_Tracking):
    """The stroke gait of ``analysis.optimal_stroke``: phi swings from -A to +A and back,
    each stroke from rest to rest at the acceleration ``accel``, cruising at ``rate`` (or
    peaking at sqrt(2 A accel) when the stroke is too short to reach it).

    ``amplitude`` and ``rate`` may be arrays with one entry per env of a batch, so that each
    env tracks its own stroke (each vehicle's best one, in ``roller_racer.lab.robustness``).
    The clock starts at the middle of an upward stroke (phi = 0, where the env's reset puts
    the joint). ``predict`` has SB3's signature; the returned state is the time of each env.

    The commanded rate is the gait's mean rate over the step plus ``gain`` times the angle
    error over dt: (phi(t + dt) - phi(t)) / dt + gain (phi(t) - phi_observed) / dt. With
    gain 1 this is the tracking of the other gaits. The stroke runs at the drive's
    acceleration limit throughout, so the drive has no margin to close an error quickly:

    - at the full stroke (A = phi_max) the joint limit stops the drive at the stroke's end
      whatever it is commanded, and gain 1 is exact (within 0.35% of the kernel's k_x on 22
      vehicles within +-10% of Table II);
    - below it nothing stops an overshoot: gain 1 settles into a lopsided, curving cycle
      (a median 0.71 of each vehicle's best stroke on 58 vehicles), gain 0.1 keeps a median
      0.990 (10th percentile 0.974).

    ``gain=None`` (the default) picks 1 at the full stroke and 0.1 below it, env by env.
    """

    def __init__(
        self,
        amplitude: float | np.ndarray,
        rate: float | np.ndarray,
        accel: float,
        dt: float = 0.02,
        limits: Limits | dict[str, float] | None = None,
        action_mode: str = "velocity",
        gain: float | None = None,
    ) -> None:
        self._set_stroke_drive(dt, limits, action_mode, accel, gain)
        self.set_strokes(amplitude, rate)

    def _set_stroke_drive(
        self,
        dt: float,
        limits: Limits | dict[str, float] | None,
        action_mode: str,
        accel: float,
        gain: float | None,
    ) -> None:
        """Checks and sets the tracking, the strokes' acceleration and the gain."""
        self._set_tracking(dt, limits, action_mode)
        accel = check_real(
            accel, "accel", 0.0, self.limits.phidd_max, True, " (the drive's phidd_max)"
        )
        if gain is not None:
            gain = check_real(gain, "gain", 0.0, 1.0)
        self.accel, self._gain = accel, gain

    def set_strokes(self, amplitude: float | np.ndarray, rate: float | np.ndarray) -> None:
        """Gives the gait the strokes (amplitude, rate), env by env: its timing and, with
        ``gain=None``, its gain. Each amplitude is in (0, phi_max] and each rate in (0,
        phid_max] (the drive's limits); a number or arrays of one shape (one per env)."""
        lim = self.limits
        A = check_reals(amplitude, "amplitude", 0.0, lim.phi_max, True, " (the drive's phi_max)")
        u = check_reals(rate, "rate", 0.0, lim.phid_max, True, " (the drive's phid_max)")
        if A.ndim and u.ndim and A.shape != u.shape:
            raise ValueError(
                f"amplitude and rate must have one shape (one stroke per env), got "
                f"{A.shape} and {u.shape}"
            )
        self.amplitude = A
        self.peak = np.minimum(u, np.sqrt(2.0 * A * self.accel))
        self.t_acc = self.peak / self.accel
        self.t_cruise = np.maximum((2.0 * A - self.peak * self.t_acc) / self.peak, 0.0)
        self.t_stroke = 2.0 * self.t_acc + self.t_cruise
        self.T = 2.0 * self.t_stroke
        if self._gain is None:
            self.gain = np.where(A >= self.limits.phi_max * (1 - 1e-9), 1.0, 0.1)
        else:
            self.gain = np.asarray(float(self._gain))

    def stroke_args(self) -> tuple[np.ndarray, ...]:
        """The arguments of ``set_strokes`` that give these strokes: amplitude, rate."""
        return self.amplitude, self.peak

    def phi(self, t: np.ndarray | float) -> np.ndarray:
        """The gait's angle at time(s) t after the clock starts."""
        tau = np.mod(np.asarray(t, dtype=float) + 0.5 * self.t_stroke, self.T)
        second = tau >= self.t_stroke
        tau = np.where(second, tau - self.t_stroke, tau)
        # the distance covered since the stroke began: accelerate, cruise, brake
        dist = np.where(
            tau <= self.t_acc,
            0.5 * self.accel * tau**2,
            np.where(
                tau <= self.t_acc + self.t_cruise,
                0.5 * self.peak * self.t_acc + self.peak * (tau - self.t_acc),
                2.0 * self.amplitude - 0.5 * self.accel * (self.t_stroke - tau) ** 2,
            ),
        )
        return np.where(second, self.amplitude - dist, dist - self.amplitude)

    def phid(self, t: np.ndarray | float) -> np.ndarray:
        """The gait's rate at time(s) t after the clock starts."""
        tau = np.mod(np.asarray(t, dtype=float) + 0.5 * self.t_stroke, self.T)
        second = tau >= self.t_stroke
        tau = np.where(second, tau - self.t_stroke, tau)
        rate = np.minimum(
            np.minimum(self.accel * tau, self.peak), self.accel * (self.t_stroke - tau)
        )
        return np.where(second, -rate, rate)

    def _rate(self, t: np.ndarray, phi_observed: np.ndarray) -> np.ndarray:
        """The gait's mean rate over the step plus ``gain`` times the angle error over dt."""
        now = self.phi(t)
        return (self.phi(t + self.dt) - now + self.gain * (now - phi_observed)) / self.dt

    def __repr__(self) -> str:
        return f"StrokeGait(amplitude={self.amplitude}, peak={self.peak}, accel={self.accel})"


class WaistedStrokeGait(StrokeGait):
    """The stroke with a slow waist: phi swings from -A to +A and back; each stroke leaves
    rest at the acceleration ``accel`` up to a peak (at most the drive's phid_max, cruising
    there if it is reached), brakes to ``rate`` at phi = -``waist``, crosses the waist
    |phi| < ``waist`` at ``rate``, and mirrors that to rest at +A. The peak is the highest
    the stroke's outer part allows, sqrt(accel (A - waist) + rate^2 / 2).

    On slow vehicles the fastest periodic gait (``analysis.optimal_gait``, collocation) has
    this shape: fast at the ends, slow through the middle. The stroke is its widest waist,
    A - rate^2 / (2 accel) (no peak above ``rate``): there the gait is ``StrokeGait``'s,
    to the bit. ``waist`` is in [0, A - rate^2 / (2 accel)], env by env like the other two;
    the gain is ``StrokeGait``'s.
    """

    def __init__(
        self,
        amplitude: float | np.ndarray,
        rate: float | np.ndarray,
        waist: float | np.ndarray,
        accel: float,
        dt: float = 0.02,
        limits: Limits | dict[str, float] | None = None,
        action_mode: str = "velocity",
        gain: float | None = None,
    ) -> None:
        self._set_stroke_drive(dt, limits, action_mode, accel, gain)
        self.set_strokes(amplitude, rate, waist)

    @staticmethod
    def widest(amplitude: np.ndarray, rate: np.ndarray, accel: float) -> np.ndarray:
        """The widest waist of each stroke (its cruise at ``rate``): A - rate^2 / (2 accel)."""
        return np.maximum(amplitude - rate**2 / (2.0 * accel), 0.0)

    def set_strokes(  # type: ignore[override]
        self, amplitude: float | np.ndarray, rate: float | np.ndarray, waist: float | np.ndarray
    ) -> None:
        """Gives the gait its strokes (amplitude, rate, waist), env by env: amplitude in
        (0, phi_max], rate in (0, phid_max] and low enough to be reached from rest within
        the stroke (rate^2 <= 2 accel A), waist in [0, A - rate^2 / (2 accel)]."""
        A = check_reals(amplitude, "amplitude", 0.0, self.limits.phi_max, True)
        r = check_reals(rate, "rate", 0.0, self.limits.phid_max, True)
        w = check_reals(waist, "waist", 0.0)
        shapes = {x.shape for x in (A, r, w) if x.ndim}
        if len(shapes) > 1:
            raise ValueError(
                f"amplitude, rate and waist must have one shape (one stroke per env), got "
                f"{A.shape}, {r.shape} and {w.shape}"
            )
        if np.any(r**2 > 2.0 * self.accel * A * (1 + 1e-12)):
            raise ValueError(
                f"rate {r} is out of reach of a stroke of amplitude {A} at accel "
                f"{self.accel} (rate^2 must be <= 2 accel A)"
            )
        widest = self.widest(A, r, self.accel)
        if np.any(w > widest * (1 + 1e-12) + 1e-15):
            raise ValueError(
                f"waist {w} is wider than its stroke allows: at most A - rate^2 / (2 accel) "
                f"= {widest}"
            )
        super().set_strokes(A, r)  # the stroke: timing where the waist is the widest
        A, r, w = np.broadcast_arrays(A, r, np.minimum(w, widest))
        self.rate, self.waist = r, w
        a = self.accel
        self.top = np.minimum(np.sqrt(a * (A - w) + 0.5 * r**2), self.limits.phid_max)
        # a stroke where the waist is the widest or the peak is the rate (rate at phid_max)
        self.stroke = (w >= widest) | (self.top <= r)
        if self._gain is None:  # the joint limit ends only a stroke's overshoot
            full = A >= self.limits.phi_max * (1 - 1e-9)
            self.gain = np.where(self.stroke & full, 1.0, 0.1)
        self.t1 = self.top / a
        self.t3 = (self.top - r) / a
        outer = A - w - self.top**2 / (2 * a) - (self.top**2 - r**2) / (2 * a)
        self.tc = np.maximum(outer, 0.0) / self.top
        half = self.t1 + self.tc + self.t3 + w / r
        # the distance from -A where the hold, the brake and the waist begin
        self.d1 = self.top**2 / (2 * a)
        self.d2 = self.d1 + self.top * self.tc
        self.d3 = self.d2 + (self.top**2 - r**2) / (2 * a)
        self.t_stroke = np.where(self.stroke, self.t_stroke, 2.0 * half)
        self.T = 2.0 * self.t_stroke

    def stroke_args(self) -> tuple[np.ndarray, ...]:
        """The arguments of ``set_strokes`` that give these strokes: amplitude, rate, waist."""
        return self.amplitude, self.rate, self.waist

    def _waisted(self, t: np.ndarray | float, rate: bool) -> np.ndarray:
        """phi (or phid) of the waisted strokes at time(s) t (the stroke's phase: phi = 0,
        rising, at t = 0)."""
        a, A = self.accel, self.amplitude
        tau = np.mod(np.asarray(t, dtype=float) + 0.5 * self.t_stroke, self.T)
        second = tau >= self.t_stroke
        tau = np.where(second, tau - self.t_stroke, tau)
        mirror = tau > 0.5 * self.t_stroke
        s = np.where(mirror, self.t_stroke - tau, tau)  # time from the nearer end
        p, r, t1, tc = self.top, self.rate, self.t1, self.tc
        d1, d2, d3 = self.d1, self.d2, self.d3
        u = s - t1 - tc  # into the brake
        v = u - self.t3  # into the waist
        dist = np.where(
            s <= t1,
            0.5 * a * s**2,
            np.where(
                s <= t1 + tc,
                d1 + p * (s - t1),
                np.where(v <= 0, d2 + p * u - 0.5 * a * u**2, d3 + r * v),
            ),
        )
        if rate:
            speed = np.where(s <= t1, a * s, np.where(s <= t1 + tc, p, np.maximum(p - a * u, r)))
            return np.where(second, -speed, speed)
        dist = np.where(mirror, 2.0 * A - dist, dist)
        return np.where(second, A - dist, dist - A)

    def phi(self, t: np.ndarray | float) -> np.ndarray:
        if self.stroke.all():  # the probe: every env drives a stroke
            return super().phi(t)
        if not self.stroke.any():
            return self._waisted(t, False)
        return np.where(self.stroke, super().phi(t), self._waisted(t, False))

    def phid(self, t: np.ndarray | float) -> np.ndarray:
        if self.stroke.all():
            return super().phid(t)
        if not self.stroke.any():
            return self._waisted(t, True)
        return np.where(self.stroke, super().phid(t), self._waisted(t, True))

    def __repr__(self) -> str:
        return (
            f"WaistedStrokeGait(amplitude={self.amplitude}, rate={self.rate}, "
            f"waist={self.waist}, accel={self.accel})"
        )


class BangBangFeedback:
    """A feedback baseline: full rate toward the far joint limit, reversing when |phi|
    passes ``threshold`` (rad). The state is the current direction (+1 or -1) per env.

    In "velocity" mode the action is +-1 (rate +-phid_max); in "position" mode it is the
    target angle +-phi_max. The braking drive turns this into a trapezoid-like gait.
    """

    def __init__(
        self,
        threshold: float,
        action_mode: str = "velocity",
        limits: Limits | dict[str, float] | None = None,
    ) -> None:
        # beyond the joint limit phi never reaches the threshold: the gait would not reverse
        pm = coerce_limits(limits).phi_max
        threshold = check_real(threshold, "threshold", 0.0, pm, True, " (the drive's phi_max)")
        if action_mode not in ("velocity", "position"):
            raise ValueError(f"action_mode must be 'velocity' or 'position', got {action_mode!r}")
        self.threshold = threshold
        self.action_mode = action_mode

    def predict(
        self,
        observation: np.ndarray,
        state: np.ndarray | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        obs2, d, batched = _batched(observation, state, episode_start, 1.0)
        phi = obs2[:, 0]
        # the drive brakes to rest exactly at the limit, so reverse on reaching it too
        eps = 1e-6
        d = np.where((d > 0) & (phi >= self.threshold - eps), -1.0, d)
        d = np.where((d < 0) & (phi <= -self.threshold + eps), 1.0, d)
        actions = d.astype(np.float32)[:, None]
        return (actions if batched else actions[0]), d

    def __repr__(self) -> str:
        return f"BangBangFeedback(threshold={self.threshold})"
