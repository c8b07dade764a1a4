"""Physical parameters and drive limits, validated by the kernel.

The defaults are read from the Rust kernel (the paper's Table II with the calibrated
friction k1 = k2 = 0.012 kg/s), so there is one source for every number.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from roller_racer import _core

_P = _core.default_params()
_L = _core.default_limits()


@dataclass(frozen=True)
class RacerParams:
    """Mass and geometry of the Roller Racer, SI units (defaults: the paper's Table II).

    ``a1``, ``a2`` are signed offsets of the centres of mass from the wheel-pair centres
    along each platform's axis; every other length, mass and inertia must be > 0, and the
    friction coefficients ``k1``, ``k2`` (kg/s, on each wheel's rolling speed) >= 0.
    Invalid values raise ValueError naming the field.
    """

    m1: float = _P["m1"]
    """Mass of platform 1 (kg)."""
    m2: float = _P["m2"]
    """Mass of platform 2 (kg)."""
    I1: float = _P["I1"]
    """Moment of inertia of platform 1 about its centre of mass (kg m^2)."""
    I2: float = _P["I2"]
    """Moment of inertia of platform 2 about its centre of mass (kg m^2)."""
    a1: float = _P["a1"]
    """Offset of platform 1's centre of mass beyond C1 (m)."""
    a2: float = _P["a2"]
    """Offset of platform 2's centre of mass from C2 along its axis (m)."""
    c1: float = _P["c1"]
    """Distance from the hinge P to the wheel pair C1 (m)."""
    c2: float = _P["c2"]
    """Distance from the hinge P to the wheel pair C2 (m)."""
    b1: float = _P["b1"]
    """Half track of wheel pair 1 (m)."""
    b2: float = _P["b2"]
    """Half track of wheel pair 2 (m)."""
    k1: float = _P["k1"]
    """Viscous friction of each wheel of pair 1 (kg/s)."""
    k2: float = _P["k2"]
    """Viscous friction of each wheel of pair 2 (kg/s)."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _as_float(getattr(self, f.name), f.name))
        _core.validate(self.as_dict())

    def as_dict(self) -> dict[str, float]:
        """The fields as a plain dict (the kernel's names)."""
        return dataclasses.asdict(self)

    def replace(self, **changes: float) -> RacerParams:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class Limits:
    """The drive's limits: |phi| <= phi_max, |phid| <= phid_max, |phidd| <= phidd_max."""

    phi_max: float = _L["phi_max"]
    """Joint limit (rad); S1 = c1 cos(phi_max) + c2 must stay clear of 0."""
    phid_max: float = _L["phid_max"]
    """Rate limit (rad/s)."""
    phidd_max: float = _L["phidd_max"]
    """Acceleration limit (rad/s^2)."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            object.__setattr__(self, f.name, _as_float(getattr(self, f.name), f.name))
        _core.validate(RacerParams().as_dict(), self.as_dict())

    def as_dict(self) -> dict[str, float]:
        """The fields as a plain dict."""
        return dataclasses.asdict(self)

    def replace(self, **changes: float) -> Limits:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)


def _as_float(value: Any, name: str) -> float:
    """``value`` as a float (a real number: not a bool, a string or an array)."""
    if isinstance(value, bool | str | bytes) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    return float(value)


def check_real(
    value: Any,
    name: str,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    why: str = "",
) -> float:
    """``value`` as a finite float within [low, high] (``low_open``: (low, high]), or a
    ValueError naming ``name``, the range and the value (``why`` says where a bound comes
    from, say "the drive's phi_max"). Every public constructor and setter checks its
    numbers through this, so a refusal reads the same everywhere."""
    v = _as_float(value, name)
    lo_ok = low is None or (v > low if low_open else v >= low)
    if not (math.isfinite(v) and lo_ok and (high is None or v <= high)):
        lo = "" if low is None else f"{'>' if low_open else '>='} {low:g}"
        hi = "" if high is None else f"<= {high:g}"
        rng = " and ".join(x for x in (lo, hi) if x)
        raise ValueError(f"{name} must be finite{' and ' + rng if rng else ''}{why}, got {v:.6g}")
    return v


def check_reals(
    value: Any,
    name: str,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    why: str = "",
) -> np.ndarray:
    """``check_real`` for a number or an array of them (a float array of the same shape)."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):  # a ragged list, say
        raw = np.asarray(None)
    if raw.dtype.kind in "iuf" and raw.size:
        arr = raw.astype(float)
    elif raw.dtype == object and raw.size and raw.ndim:  # each entry a real number itself
        arr = np.array([_as_float(x, name) for x in raw.ravel()]).reshape(raw.shape)
    else:
        raise ValueError(
            f"{name} must be a real number or a non-empty array of them, got {value!r}"
        )
    for x in arr.ravel():
        check_real(float(x), name, low, high, low_open, why)
    return arr


def _coerce(value: Any, cls: type[Any], what: str, keyword: str) -> Any:
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, dict):
        unknown = set(value) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            names = ", ".join(f.name for f in dataclasses.fields(cls))
            raise ValueError(f"{keyword}: unknown {what}(s) {sorted(unknown)}; expected {names}")
        try:
            return cls(**value)
        except ValueError as e:
            raise ValueError(f"{keyword}: {e}") from None
    raise ValueError(
        f"{keyword} must be a {cls.__name__}, a dict or None, got {type(value).__name__}"
    )


def coerce_params(params: RacerParams | dict[str, float] | None) -> RacerParams:
    """RacerParams from None (the defaults), a RacerParams or a dict of fields."""
    return _coerce(params, RacerParams, "parameter", "params")


def coerce_limits(limits: Limits | dict[str, float] | None) -> Limits:
    """Limits from None (the defaults), a Limits or a dict of fields."""
    return _coerce(limits, Limits, "limit", "limits")
