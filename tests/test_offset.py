"""The hinge's offset against the paper's periodic solution with phi0 != 0 (issue #28,
item 2), and its mirror symmetry.

The family (5) gait driven open loop in position mode, on a hinge whose zero is off by
`phi_offset`, is the paper's gait with phi0 = `phi_offset` in the hinge's true angle: the
vehicle turns by the same angle every period and P drives a circle. The prediction is
``analysis.periodic_regime(alpha, N, T, phi0)``, an adaptive integration (tolerance 1e-10)
of the smooth gait, independent of the env's drive and fixed-step RK4. The env's drive
follows the gait's samples at the step times, a piecewise linear angle, which differs from
the smooth gait by O(dt^2): the env's turn per period converges to the prediction at second
order in dt, and its Richardson extrapolation from two step lengths matches it to the
integrator's accuracy.
"""

from __future__ import annotations

import numpy as np
import pytest

from roller_racer import NSharpGait, RollerRacerEnv, analysis

ALPHA, N, T = 0.6, 1, 1.0
# the periodic solution attracts by lambda = 0.956 per period (analysis.periodic_regime):
# after 320 periods a start from rest is within 0.956^320 = 6e-7 of it, and the last
# periods differ by less than 1e-9
PERIODS = 320


def _last_period(offset: float, dt: float, sign: float = 1.0) -> tuple[float, float]:
    """The heading turned over the last of PERIODS periods, and the distance P moved over
    it (the circle's chord), from rest; ``sign`` -1 drives the mirrored gait."""
    env = RollerRacerEnv(
        action_mode="position", dt=dt, substeps=1, reset_noise_scale=0.0, phi_offset=offset
    )
    env.reset(seed=0)
    gait = NSharpGait(ALPHA, N, T)
    per = round(T / dt)
    phi_max = env.limits.phi_max
    # the target angle at the end of each step, in float64 (the env takes float64 actions)
    targets = sign * gait.phi(np.arange(1, per + 1) * dt) / phi_max
    marks = []
    for _ in range(PERIODS):
        s = env.state_dict()
        marks.append((s["psi"], s["x"], s["y"]))
        for a in targets:
            env.step(np.array([a]))
    s = env.state_dict()
    marks.append((s["psi"], s["x"], s["y"]))
    (psi0, x0, y0), (psi1, x1, y1) = marks[-2], marks[-1]
    return psi1 - psi0, float(np.hypot(x1 - x0, y1 - y0))


def test_the_turn_per_period_is_the_periodic_solutions_with_phi0_the_offset():
    offset = 0.01
    want = analysis.periodic_regime(ALPHA, N, T, phi0=offset)
    turn, chord = want["heading_turn"], float(np.hypot(want["dx"], want["dy"]))
    assert turn < -0.01  # the prediction itself: a positive offset turns the heading clockwise
    coarse, fine = _last_period(offset, 0.01), _last_period(offset, 0.005)
    for name, i, exact in (("turn", 0, turn), ("chord", 1, chord)):
        e_coarse, e_fine = coarse[i] - exact, fine[i] - exact
        # within 0.1% at dt = 0.01, and second order: halving dt quarters the error
        assert abs(e_coarse) < 1e-3 * abs(exact), (name, e_coarse)
        assert 3.5 < e_coarse / e_fine < 4.5, (name, e_coarse, e_fine)
        # the O(dt^2) term removed (Richardson): the integrator's accuracy
        extrapolated = (4 * fine[i] - coarse[i]) / 3
        assert extrapolated == pytest.approx(exact, rel=1e-5), name


def test_the_offset_alone_makes_the_gait_turn_and_its_mirror_turns_back():
    """Without an offset the symmetric gait does not turn; the mirror image of a hinge off
    by +c driving the gait is a hinge off by -c driving the mirrored gait, which turns by
    exactly the opposite angle."""
    dt = 0.01
    none, _ = _last_period(0.0, dt)
    assert abs(none) < 1e-8
    right, chord = _last_period(0.02, dt)
    left, chord_left = _last_period(-0.02, dt, sign=-1.0)
    assert right < -0.02
    assert left == pytest.approx(-right, rel=1e-12, abs=1e-15)
    assert chord_left == pytest.approx(chord, rel=1e-12)
    # and the turn grows with the offset: twice the offset, about twice the turn
    single, _ = _last_period(0.01, dt)
    assert 1.8 < right / single < 2.2
