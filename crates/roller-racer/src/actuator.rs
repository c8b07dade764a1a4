//! The drive (spec/dynamics.md §6): a rate-commanded joint with slew and braking limits.
//!
//! At every substep the drive clips the commanded rate to the largest rate from which it
//! can still stop inside the remaining joint range, then moves its rate toward that target
//! by at most `phidd_max * h`. The rate is held over the substep, so phi never passes the
//! joint limit and the limit is never struck.

use crate::params::Limits;

/// How an action in [-1, 1] becomes a commanded rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ActionMode {
    /// u_cmd = a * phid_max.
    #[default]
    Velocity,
    /// Target angle phi* = a * phi_max, u_cmd = (phi* - phi) / dt.
    Position,
}

impl std::str::FromStr for ActionMode {
    type Err = crate::Error;
    fn from_str(s: &str) -> crate::Result<Self> {
        match s {
            "velocity" => Ok(Self::Velocity),
            "position" => Ok(Self::Position),
            _ => Err(crate::Error::InvalidOption {
                field: "action_mode",
                message: format!("expected \"velocity\" or \"position\", got {s:?}"),
            }),
        }
    }
}

/// The commanded rate for one env step; `action` is clipped to [-1, 1] first.
#[inline]
pub fn command_rate(mode: ActionMode, action: f64, phi: f64, limits: &Limits, dt: f64) -> f64 {
    let a = action.clamp(-1.0, 1.0);
    let u = match mode {
        ActionMode::Velocity => a * limits.phid_max,
        ActionMode::Position => (a * limits.phi_max - phi) / dt,
    };
    u.clamp(-limits.phid_max, limits.phid_max)
}

/// s(room): the largest rate u >= 0 whose exact discrete stopping distance
/// `h * sum_{j>=0} max(0, u - j*dv)` is at most `room`, with `dv = phidd_max * h`.
///
/// For u in [n dv, (n+1) dv] the distance is h ((n+1) u - dv n (n+1) / 2), linear in u,
/// so with n the largest integer with h dv n (n+1) / 2 <= room the answer is
/// u = (room / h + dv n (n+1) / 2) / (n + 1).
#[inline]
pub fn braking_rate(room: f64, h: f64, dv: f64) -> f64 {
    let room = room.max(0.0);
    let q = room / (h * dv); // stopping distance in units of h dv
    let mut n = ((1.0 + 8.0 * q).sqrt() - 1.0) * 0.5;
    n = n.floor();
    // Repair the rounding of sqrt at exact triangular numbers.
    if (n + 1.0) * (n + 2.0) * 0.5 <= q {
        n += 1.0;
    } else if n > 0.0 && n * (n + 1.0) * 0.5 > q {
        n -= 1.0;
    }
    (room / h + dv * n * (n + 1.0) * 0.5) / (n + 1.0)
}

/// The rate the drive holds over the next substep, from its current rate `u` and the
/// commanded rate `u_cmd`, at joint angle `phi`; `dv = phidd_max * h`.
#[inline]
pub fn drive_rate(u: f64, u_cmd: f64, phi: f64, limits: &Limits, h: f64, dv: f64) -> f64 {
    let up = braking_rate(limits.phi_max - phi, h, dv);
    let down = braking_rate(limits.phi_max + phi, h, dv);
    let target = u_cmd.clamp(-down, up);
    // Reach the target exactly when it is within one slew step (u + (target - u) can miss
    // it by an ulp, which could put the rate a hair beyond phid_max).
    let step = target - u;
    if step.abs() <= dv {
        target
    } else {
        u + dv.copysign(step)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stopping distance by brute force: hold u, then slow by dv each substep.
    fn stopping_distance(u: f64, h: f64, dv: f64) -> f64 {
        let mut d = 0.0;
        let mut r = u;
        while r > 0.0 {
            d += h * r;
            r -= dv;
        }
        d
    }

    #[test]
    fn braking_rate_is_the_largest_rate_that_stops_in_room() {
        let (h, dv) = (0.005, 0.6);
        for i in 0..2000 {
            let room = i as f64 * 1.37e-4;
            let u = braking_rate(room, h, dv);
            assert!(
                stopping_distance(u, h, dv) <= room * (1.0 + 1e-12) + 1e-15,
                "room {room}"
            );
            assert!(
                stopping_distance(u * (1.0 + 1e-9) + 1e-12, h, dv) > room,
                "room {room} u {u}"
            );
        }
    }
}
