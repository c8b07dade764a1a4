"""The reduced equation of motion, evaluated by the kernel (docs/dynamics.md §2, §4)."""

from __future__ import annotations

from roller_racer import _core
from roller_racer.params import RacerParams, coerce_params


def v1_dot(
    phi: float,
    phid: float,
    phidd: float,
    v1: float,
    params: RacerParams | dict[str, float] | None = None,
    dynamics: str = "derived",
) -> float:
    """dv1/dt at joint angle ``phi``, rate ``phid``, acceleration ``phidd`` and speed ``v1``.

    ``dynamics="derived"`` is the 2018 paper's eq. (2.6), the mechanics of the device;
    ``"printed"`` is the conference paper's eq. (3) exactly as printed.
    """
    return _core.v1_dot(
        float(phi), float(phid), float(phidd), float(v1), coerce_params(params).as_dict(), dynamics
    )


def beta(
    phi: float, params: RacerParams | dict[str, float] | None = None, dynamics: str = "derived"
) -> float:
    """beta(phi), the coefficient of phidd in dv1/dt: v1 jumps by beta * (jump of phid)."""
    return _core.beta(float(phi), coerce_params(params).as_dict(), dynamics)
