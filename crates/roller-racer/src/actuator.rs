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

/// The drive's constants for one substep length: the braking clip is skipped where the
/// joint is so far from a limit that even the full rate can stop in time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive {
    phi_max: f64,
    phid_max: f64,
    h: f64,
    dv: f64,
    /// The exact discrete stopping distance from phid_max (with a hair of margin).
    free_room: f64,
}

impl Drive {
    /// The drive for `limits` and substeps of length `h`.
    pub fn new(limits: &Limits, h: f64) -> Self {
        let dv = limits.phidd_max * h;
        let n = (limits.phid_max / dv).floor();
        let stop = h * ((n + 1.0) * limits.phid_max - dv * n * (n + 1.0) * 0.5);
        Self {
            phi_max: limits.phi_max,
            phid_max: limits.phid_max,
            h,
            dv,
            free_room: stop * (1.0 + 1e-12),
        }
    }

    #[inline(always)]
    fn limit(&self, room: f64) -> f64 {
        if room >= self.free_room {
            self.phid_max
        } else {
            braking_rate(room, self.h, self.dv)
        }
    }

    /// The rate the drive holds over the next substep, from its current rate `u` and the
    /// commanded rate `u_cmd` (already within +-phid_max), at joint angle `phi`.
    #[inline]
    pub fn rate(&self, u: f64, u_cmd: f64, phi: f64) -> f64 {
        let up = self.limit(self.phi_max - phi);
        let down = self.limit(self.phi_max + phi);
        let target = u_cmd.clamp(-down, up);
        // Reach the target exactly when it is within one slew step (u + (target - u) can
        // miss it by an ulp, which could put the rate a hair beyond phid_max).
        let step = target - u;
        if step.abs() <= self.dv {
            target
        } else {
            u + self.dv.copysign(step)
        }
    }
}

/// The rate the drive holds over the next substep, from its current rate `u` and the
/// commanded rate `u_cmd`, at joint angle `phi`; `dv = phidd_max * h`.
pub fn drive_rate(u: f64, u_cmd: f64, phi: f64, limits: &Limits, h: f64, dv: f64) -> f64 {
    debug_assert!((dv - limits.phidd_max * h).abs() <= 1e-12 * dv);
    Drive::new(limits, h).rate(u, u_cmd, phi)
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
