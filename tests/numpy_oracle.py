"""An independent NumPy implementation of one env step, written from docs/dynamics.md.

It shares no code with the kernel: the reduced equation is typed in from §2 (and §4),
beta' comes from complex-step differentiation instead of the kernel's closed form, and the
drive's braking rate is found by bisection on the brute-force stopping distance instead of
the kernel's closed form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

TABLE_II = dict(
    m1=0.61,
    m2=0.33,
    I1=0.034,
    I2=0.009,
    a1=0.029,
    a2=0.0013,
    c1=0.19,
    c2=0.05,
    b1=0.077,
    b2=0.075,
    k1=0.012,
    k2=0.012,
)


@dataclass
class Oracle:
    p: dict
    dynamics: str = "derived"
    phi_max: float = 0.8
    phid_max: float = 10.0
    phidd_max: float = 120.0

    def _consts(self):
        p = self.p
        J1 = (
            p["I1"]
            + p["I2"]
            + p["m1"] * p["a1"] ** 2
            + p["m2"] * (p["a2"] ** 2 + p["c1"] ** 2 - p["c2"] ** 2)
        )
        J2 = p["I2"] + p["m2"] * (p["a2"] ** 2 - p["c2"] ** 2)
        if self.dynamics == "derived":
            delta = p["c1"] * p["a2"] * p["m2"] - p["c2"] * p["a1"] * p["m1"]
            eps = p["m1"] * p["a1"] - p["c1"] * p["m2"]
        else:
            delta = p["c1"] * p["a2"] * p["m2"] + p["c2"] * p["a1"] * p["m1"]
            eps = p["m1"] * p["a1"] + p["c1"] * p["m2"]
        return J1, J2, delta, eps, p["m1"] + p["m2"]

    def terms(self, phi):
        """A, B-coefficients, C, D-coefficient at phi (works for complex phi too)."""
        p = self.p
        J1, J2, delta, eps, M = self._consts()
        c1, c2, b1, b2, k1, k2 = p["c1"], p["c2"], p["b1"], p["b2"], p["k1"], p["k2"]
        s, c = np.sin(phi), np.cos(phi)
        S1 = c1 * c + c2
        S2 = c1 + c2 * c
        den = J1 * s**2 + M * S1**2
        A_per_phid = -s * (J1 * S2 + delta * S1) / (S1 * den)
        B_phidd = s * S1 * (J1 * c2 - J2 * S1) / (S1 * den)
        B_phid2 = (J1 * c1 * c2 * s**2 - S1 * (c1 * delta * c + eps * c2 * S1)) / (S1 * den)
        C = 2 * ((b1**2 * k1 + b2**2 * k2) * s**2 + k1 * S1**2 + k2 * S2**2) / den
        D_per_phid = 2 * s * (c1 * k2 * (b2**2 - c2**2) * c - c2 * (b1**2 * k1 + c1**2 * k2)) / den
        return A_per_phid, B_phidd, B_phid2, C, D_per_phid, s, S1

    def v1_dot(self, phi, phid, phidd, v1):
        A, Bdd, Bd2, C, D, _, _ = self.terms(phi)
        if self.dynamics == "derived":  # eq. (2.6): (A - C) v1 - B + D
            return (A * phid - C) * v1 - (Bdd * phidd + Bd2 * phid**2) + D * phid
        # eq. (3) as printed: (A - C) v1 + B1 + B2 - D
        return (A * phid - C) * v1 + Bdd * phidd + Bd2 * phid**2 - D * phid

    def beta(self, phi):
        _, Bdd, _, _, _, _, _ = self.terms(phi)
        return -Bdd if self.dynamics == "derived" else Bdd

    def beta_prime(self, phi: float) -> float:
        h = 1e-30
        return float(np.imag(self.beta(complex(phi, h))) / h)

    def rhs(self, p_mom, phi, u, psi):
        beta = self.beta(phi)
        v1 = p_mom + beta * u
        G = self.v1_dot(phi, u, 0.0, v1)
        dp = G - self.beta_prime(phi) * u * u
        _, _, _, _, _, s, S1 = self.terms(phi)
        omega = -(v1 * s + self.p["c2"] * u) / S1
        v2 = -self.p["c1"] * omega
        return (
            dp,
            u,
            omega,
            v1 * math.cos(psi) - v2 * math.sin(psi),
            v1 * math.sin(psi) + v2 * math.cos(psi),
        )

    def braking_rate(self, room: float, h: float) -> float:
        dv = self.phidd_max * h

        def dist(u: float) -> float:
            d, r = 0.0, u
            while r > 0:
                d += h * r
                r -= dv
            return d

        lo, hi = 0.0, self.phid_max * 10
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if dist(mid) <= room:
                lo = mid
            else:
                hi = mid
        return lo

    def step(
        self,
        st: dict,
        action: float,
        dt=0.02,
        substeps=4,
        mode="velocity",
        ctrl_cost_weight=1e-4,
        heading_tau=1.0,
        axis="mean_heading",
    ):
        """One env step from state dict st (p, phi, phid, psi, x, y, axis_x, axis_y, and
        phi_offset if the hinge has one: the drive works in its own angle, phi - phi_offset,
        the dynamics in phi)."""
        a = min(max(action, -1.0), 1.0)
        p_mom, phi, u, psi, x, y = st["p"], st["phi"], st["phid"], st["psi"], st["x"], st["y"]
        ax, ay = st["axis_x"], st["axis_y"]
        off = st.get("phi_offset", 0.0)
        if mode == "velocity":
            u_cmd = a * self.phid_max
        else:
            u_cmd = (a * self.phi_max - (phi - off)) / dt
        u_cmd = min(max(u_cmd, -self.phid_max), self.phid_max)
        h = dt / substeps
        dv = self.phidd_max * h
        x0, y0 = x, y
        for _ in range(substeps):
            up = self.braking_rate(self.phi_max - (phi - off), h)
            down = self.braking_rate(self.phi_max + (phi - off), h)
            target = min(max(u_cmd, -down), up)
            u = u + min(max(target - u, -dv), dv)
            y0s = np.array([p_mom, phi, psi, x, y])

            def f(s, u=u):
                return np.array(self.rhs(s[0], s[1], u, s[2]))

            k1 = f(y0s)
            k2 = f(y0s + 0.5 * h * k1)
            k3 = f(y0s + 0.5 * h * k2)
            k4 = f(y0s + h * k3)
            p_mom, phi, psi, x, y = y0s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        forward = ((x - x0) * ax + (y - y0) * ay) / dt
        reward = forward - ctrl_cost_weight * a * a
        if axis == "mean_heading":
            w = 1 - math.exp(-dt / heading_tau)
            nx, ny = ax + w * (math.cos(psi) - ax), ay + w * (math.sin(psi) - ay)
            norm = math.hypot(nx, ny)
            ax, ay = nx / norm, ny / norm
        out = dict(p=p_mom, phi=phi, phid=u, psi=psi, x=x, y=y, axis_x=ax, axis_y=ay)
        return out | ({"phi_offset": off} if "phi_offset" in st else {}), reward


def reduced_rhs(phi, phid, phidd, params: dict | None = None, dynamics: str = "derived"):
    """d/dt of (v1, psi, x, y, integral of psi) for a hinge trajectory phi(t), phid(t),
    phidd(t): the reduced equation (docs/dynamics.md §2) and the reconstruction (§3)."""
    p = TABLE_II if params is None else params
    o = Oracle(p, dynamics)
    c1, c2 = p["c1"], p["c2"]

    def f(t, y):
        ph, u, ud = phi(t), phid(t), phidd(t)
        v1, psi = y[0], y[1]
        om = -(v1 * np.sin(ph) + c2 * u) / (c1 * np.cos(ph) + c2)
        v2 = -c1 * om
        return [
            o.v1_dot(ph, u, ud, v1),
            om,
            v1 * np.cos(psi) - v2 * np.sin(psi),
            v1 * np.sin(psi) + v2 * np.cos(psi),
            psi,
        ]

    return f


def periodic_kx(
    phi, phid, phidd, T: float, params: dict | None = None, dynamics: str = "derived"
) -> dict[str, float]:
    """k_x of a T-periodic hinge trajectory (phi, phid, phidd: functions of t) by solve_ivp
    (DOP853, rtol 1e-11) on the v1 form of the reduced equation: the periodic v1(0) from the
    monodromy of the linear v1 equation (runs from v1(0) = 0 and 1), then one period of (v1,
    psi, x, y, integral of psi); k_x is P's displacement along the mean heading per period."""
    from scipy.integrate import solve_ivp

    f = reduced_rhs(phi, phid, phidd, params, dynamics)
    kw = dict(method="DOP853", rtol=1e-11, atol=1e-13)
    a = solve_ivp(lambda t, y: f(t, [y[0], 0, 0, 0, 0])[:1], (0, T), [0.0], **kw).y[0, -1]
    b = solve_ivp(lambda t, y: f(t, [y[0], 0, 0, 0, 0])[:1], (0, T), [1.0], **kw).y[0, -1]
    q0 = a / (1 - (b - a))
    y = solve_ivp(f, (0, T), [q0, 0, 0, 0, 0], **kw).y[:, -1]
    psi_star = y[4] / T
    kx = (y[2] * np.cos(psi_star) + y[3] * np.sin(psi_star)) / T
    return dict(kx=kx, v1_0=q0, psi_star=psi_star)


def stroke(amplitude: float, rate: float, accel: float):
    """The stroke gait typed in from its definition: phi from -amplitude to +amplitude and
    back, starting and ending each half at rest, accelerating and braking at ``accel`` and
    cruising at ``rate`` between (a triangle-topped rate profile where the half-stroke is too
    short to reach it). Returns phi, phid, phidd (functions of t) and the period."""
    span = 2 * amplitude
    top = min(rate, math.sqrt(accel * span))  # the cruise rate the half-stroke reaches
    ramp = top / accel
    cruise = (span - top * ramp) / top
    half = 2 * ramp + cruise

    def state(t):
        k, s = divmod(t, half)
        sign = 1.0 if int(k) % 2 == 0 else -1.0  # up, then down
        if s < ramp:
            x, u, a = 0.5 * accel * s * s, accel * s, accel
        elif s < ramp + cruise:
            x, u, a = top * ramp / 2 + top * (s - ramp), top, 0.0
        else:
            r = half - s
            x, u, a = span - 0.5 * accel * r * r, accel * r, -accel
        return sign * (x - amplitude), sign * u, sign * a

    return (
        lambda t: state(t)[0],
        lambda t: state(t)[1],
        lambda t: state(t)[2],
        2 * half,
    )
