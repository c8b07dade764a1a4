//! The drive (docs/dynamics.md §6): a rate-commanded joint with slew and braking limits.
//!
//! At every substep the drive clips the commanded rate to the largest rate from which it
//! can still stop inside the remaining joint range, then moves its rate toward that target
//! by at most `phidd_max * h`. The rate is held over the substep, so phi never passes the
//! joint limit and the limit is never struck.

use crate::params::Limits;
use crate::simd::Real;

/// How an action in [-1, 1] becomes a commanded rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ActionMode {
    /// u_cmd = a * phid_max.
    #[default]
    Velocity,
    /// Target angle phi* = a * phi_max, u_cmd = (phi* - phi) / dt.
    Position,
}

/// The commanded rate for one env step, per lane; `action` is clipped to [-1, 1] first.
#[inline(always)]
pub fn command_rate_lanes<T: Real>(
    mode: ActionMode,
    action: T,
    phi: T,
    limits: &Limits,
    dt: f64,
) -> T {
    let a = action.clamp_to(T::splat(-1.0), T::splat(1.0));
    let u = match mode {
        ActionMode::Velocity => a * limits.phid_max,
        ActionMode::Position => (a * limits.phi_max - phi) / dt,
    };
    u.clamp_to(T::splat(-limits.phid_max), T::splat(limits.phid_max))
}

/// s(room): the largest rate u >= 0 whose exact discrete stopping distance
/// `h * sum_{j>=0} max(0, u - j*dv)` is at most `room`, with `dv = phidd_max * h`.
///
/// For u in [n dv, (n+1) dv] the distance is h ((n+1) u - dv n (n+1) / 2), linear in u,
/// so with n the largest integer with h dv n (n+1) / 2 <= room the answer is
/// u = (room / h + dv n (n+1) / 2) / (n + 1).
#[inline]
pub fn braking_rate(room: f64, h: f64, dv: f64) -> f64 {
    braking_rate_lanes(room, h, dv)
}

/// [`braking_rate`] per lane, without branches.
#[inline(always)]
pub fn braking_rate_lanes<T: Real>(room: T, h: f64, dv: f64) -> T {
    let zero = T::splat(0.0);
    let room = T::gt_select(room, zero, room, zero);
    let q = room / (h * dv); // stopping distance in units of h dv
    let n = (((q * 8.0 + 1.0).sqrt() - 1.0) * 0.5).floor();
    // Repair the rounding of sqrt at exact triangular numbers: n + 1 where
    // T(n + 1) <= q, n - 1 where n > 0 and T(n) > q.
    let one = T::splat(1.0);
    let down = T::gt_select(n, zero, -one, zero);
    let down = T::gt_select(n * (n + 1.0) * 0.5, q, down, zero);
    let n = n + T::le_select((n + 1.0) * (n + 2.0) * 0.5, q, one, down);
    (room / h + n * dv * (n + 1.0) * 0.5) / (n + 1.0)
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
    fn limit<T: Real>(&self, room: T) -> T {
        let full = T::splat(self.phid_max);
        if room.all_ge(self.free_room) {
            full
        } else {
            let braking = braking_rate_lanes(room, self.h, self.dv);
            T::le_select(T::splat(self.free_room), room, full, braking)
        }
    }

    /// The rate the drive holds over the next substep, from its current rate `u` and the
    /// commanded rate `u_cmd` (already within +-phid_max), at joint angle `phi`.
    #[inline]
    pub fn rate(&self, u: f64, u_cmd: f64, phi: f64) -> f64 {
        self.rate_lanes(u, u_cmd, phi)
    }

    /// [`Drive::rate`] per lane.
    #[inline(always)]
    pub fn rate_lanes<T: Real>(&self, u: T, u_cmd: T, phi: T) -> T {
        // The target is u_cmd clipped to [-limit(phi_max + phi), limit(phi_max - phi)];
        // both limits are >= 0, so only the one on u_cmd's side can bind: the room ahead
        // is phi_max - phi for u_cmd >= +0 and phi_max + phi for u_cmd <= -0.
        let room = T::splat(self.phi_max) - T::splat(1.0).copysign(u_cmd) * phi;
        let lim = self.limit(room);
        let target = T::gt_select(u_cmd.abs(), lim, lim.copysign(u_cmd), u_cmd);
        // Reach the target exactly when it is within one slew step (u + (target - u) can
        // miss it by an ulp, which could put the rate a hair beyond phid_max).
        let step = target - u;
        let dv = T::splat(self.dv);
        T::le_select(step.abs(), dv, target, u + dv.copysign(step))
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
