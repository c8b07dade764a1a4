"""The goal-reaching task's reference controller: the stroke gait steered by its offset.

``GoalStroke`` drives ``RollerRacerGoal-v0`` (``roller_racer.goal_env``) by pure pursuit of
the goal, with the offset's steering slope taken from the periodic regime of the stroke
(``roller_racer.analysis``); docs/tasks.md measures it on held-out goals.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from roller_racer.analysis import gait_regime, optimal_stroke
from roller_racer.gaits import StrokeGait
from roller_racer.params import Limits, check_real, coerce_limits


class GoalStroke:
    """The reference controller of the goal-reaching task (``RollerRacerGoal-v0``): the
    stroke gait steered by its offset phi0, by pure pursuit of the goal.

    The stroke is ``StrokeGait``'s (amplitude ``amplitude``, cruising ``rate``, acceleration
    ``accel``), swung about an offset phi0 within +-``max_offset``; the amplitude leaves room
    for the largest offset inside the joint limit. In the periodic regime of the stroke
    about phi0, P drifts on a circle, and its curvature is nearly proportional to phi0
    (``analysis.gait_regime`` of the sampled stroke: 4.27 /m per rad at 0.01 rad, 4.42 at
    0.1 on Table II). The controller takes that slope from the analysis when it is built,
    not by trial (``curvature_per_rad``).

    Once per stroke period, at the start of a period, it measures the direction P travels
    in: the chord from where P was a period before, turned by half the turn between the
    last two chords (a chord points along the tangent at its middle). Platform 1's own
    heading swings by half a radian within every stroke, so it is not used. Pure pursuit
    then asks for the arc that leaves P along that direction and passes through the goal,
    of curvature 2 sin(beta) / d (beta the goal's bearing from the direction, d its
    distance), or the tightest arc toward a goal behind (|beta| > pi/2). Its offset is that
    curvature over the slope, clipped to +-``max_offset``. Over the next period the offset
    ramps from the old value to the new one, so that the target angle has no jump. Over the
    first period from rest there is no chord yet, and the offset stays 0.

    The largest offset, 0.1 rad by default, is the smallest round one whose circle fits the
    task's nearest goals: the pursuit arc to a goal abeam at 5 m has a radius of 2.5 m, and
    the stroke about 0.1 rad turns on one of 2.26 m (about 0.05 rad: 4.5 m, and goals abeam
    at 5-7 m are circled, not reached).

    ``predict`` takes the goal env's Dict observations (one, or a batch) and has SB3's
    signature. Its state is per env: [clock (s), offset at the period's start, offset at
    its end, P a period before (x, y), the last chord's direction, whether a chord exists],
    an (n, 7) array.
    """

    #: the columns of the state
    T_, FROM, TO, MX, MY, CHORD, HAVE = range(7)

    def __init__(
        self,
        amplitude: float,
        rate: float,
        accel: float,
        max_offset: float,
        curvature_per_rad: float,
        dt: float = 0.02,
        limits: Limits | dict[str, float] | None = None,
        gain: float = 0.1,
    ) -> None:
        lim = coerce_limits(limits)
        self.max_offset = check_real(max_offset, "max_offset", 0.0, lim.phi_max, True)
        room = lim.phi_max - self.max_offset
        amplitude = check_real(
            amplitude, "amplitude", 0.0, room, True, " (phi_max - max_offset: the joint limit)"
        )
        self.stroke = StrokeGait(amplitude, rate, accel, dt, lim, "velocity", gain)
        self.kappa = check_real(curvature_per_rad, "curvature_per_rad")
        if self.kappa == 0.0:
            raise ValueError("curvature_per_rad must not be 0: the offset would not steer")
        self.dt, self.limits = self.stroke.dt, lim
        self.T = float(self.stroke.T)

    @classmethod
    def from_analysis(
        cls,
        params: Any = None,
        limits: Limits | dict[str, float] | None = None,
        max_offset: float = 0.1,
        dt: float = 0.02,
    ) -> GoalStroke:
        """The controller of a vehicle: the best stroke's rate and acceleration
        (``analysis.optimal_stroke``), its amplitude cut to phi_max - ``max_offset``, and
        the curvature per radian of offset of that stroke's periodic regime at an offset of
        ``max_offset`` / 10 (``analysis.gait_regime``)."""
        lim = coerce_limits(limits)
        s = optimal_stroke(params, lim)
        amplitude = lim.phi_max - max_offset
        g = StrokeGait(amplitude, s["rate"], s["accel"], dt, lim)
        T = float(g.T)
        t = np.linspace(0.0, T, 400, endpoint=False)
        small = max_offset / 10.0
        r = gait_regime(t, g.phi(t) + small, g.phid(t), T, params)
        chord = float(np.hypot(r["dx"], r["dy"]))  # P's displacement per period
        kappa = r["heading_turn"] / chord / small
        return cls(amplitude, s["rate"], s["accel"], max_offset, kappa, dt, lim)

    def initial_state(self, n: int) -> np.ndarray:
        return np.zeros((n, 7))

    def offset(self, state: np.ndarray) -> np.ndarray:
        """The offset at each env's clock: the ramp from FROM to TO over the period."""
        frac = np.mod(state[:, self.T_], self.T) / self.T
        return state[:, self.FROM] + (state[:, self.TO] - state[:, self.FROM]) * frac

    def _steer(self, st: np.ndarray, pos: np.ndarray, goal: np.ndarray, due: np.ndarray) -> None:
        """At the start of a period (``due``): the new chord, the direction of travel, and
        the offset pure pursuit asks for."""
        if not due.any():
            return
        i = np.flatnonzero(due)
        chord = pos[i] - st[i][:, [self.MX, self.MY]]
        moved = np.hypot(chord[:, 0], chord[:, 1]) > 1e-6
        angle = np.arctan2(chord[:, 1], chord[:, 0])
        had = st[i, self.HAVE] > 0
        turn = np.where(had, _wrap(angle - st[i, self.CHORD]), 0.0)
        heading = angle + 0.5 * turn
        to_goal = goal[i] - pos[i]
        d = np.hypot(to_goal[:, 0], to_goal[:, 1])
        beta = _wrap(np.arctan2(to_goal[:, 1], to_goal[:, 0]) - heading)
        kappa_max = abs(self.kappa) * self.max_offset
        wanted = np.where(
            np.abs(beta) <= np.pi / 2,
            2.0 * np.sin(beta) / np.maximum(d, 1e-9),
            np.sign(beta) * kappa_max,
        )
        new = np.where(moved, np.clip(wanted / self.kappa, -self.max_offset, self.max_offset), 0.0)
        st[i, self.FROM] = st[i, self.TO]  # where the last period's ramp ended
        st[i, self.TO] = new
        st[i, self.MX], st[i, self.MY] = pos[i, 0], pos[i, 1]
        st[i, self.CHORD] = np.where(moved, angle, st[i, self.CHORD])
        st[i, self.HAVE] = np.where(moved, 1.0, st[i, self.HAVE])

    def predict(
        self,
        observation: dict[str, np.ndarray],
        state: np.ndarray | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        obs = np.asarray(observation["observation"], dtype=np.float64)
        batched = obs.ndim == 2
        obs2 = obs if batched else obs[None]
        pos = np.asarray(observation["achieved_goal"], dtype=np.float64).reshape(-1, 2)
        goal = np.asarray(observation["desired_goal"], dtype=np.float64).reshape(-1, 2)
        n = obs2.shape[0]
        st = self.initial_state(n) if state is None else np.array(state, dtype=float)
        st = st.reshape(n, 7)
        if episode_start is not None:
            st[np.asarray(episode_start, dtype=bool).reshape(n)] = 0.0
        t = st[:, self.T_]
        # a period starts at this step (the clock's first step past a multiple of T)
        k = np.floor(t / self.T + 1e-9)
        due = (t - k * self.T) < self.dt - 1e-12
        self._steer(st, pos, goal, due)
        s = self.stroke
        now = s.phi(t) + self.offset(st)
        later = st.copy()
        later[:, self.T_] = t + self.dt
        nxt = s.phi(t + self.dt) + self.offset(later)
        rate = (nxt - now + s.gain * (now - obs2[:, 0])) / self.dt
        actions = np.clip(rate / self.limits.phid_max, -1.0, 1.0).astype(np.float32)[:, None]
        st[:, self.T_] = t + self.dt
        return (actions if batched else actions[0]), (st if batched else st[0])

    def __repr__(self) -> str:
        return (
            f"GoalStroke(amplitude={float(self.stroke.amplitude)}, max_offset={self.max_offset},"
            f" curvature_per_rad={self.kappa:.4g})"
        )


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles in (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)
