//! Classical RK4 on (p, phi, psi, x, y) with the joint rate held over the substep (docs/dynamics.md §5).
//!
//! No trigonometry per stage: phi is linear in time within a substep, so its sine and
//! cosine at the midpoint and the end follow from the start by angle addition; the heading's
//! sine and cosine at each stage follow the same way from its value at the substep's start.
//! The increments are small, so their sines and cosines come from short Taylor series
//! (exact to rounding). The caller carries [`Trig`] across substeps and env steps (the
//! heading as a unit vector), renormalizing it once per env step with [`Trig::renormalized`].
//!
//! Everything is generic over [`Real`]: `f64` for one env, [`crate::simd::Lanes`] for
//! several side by side, with the same bits in every lane.

use crate::dynamics::{Consts, Model, PhiTerms};
use crate::simd::Real;

/// The continuous state advanced by the integrator. phi is linear in time within a
/// substep (its rate is held), so only p, psi, x and y need stages.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct KinState<T = f64> {
    /// Momentum p = v1 - beta(phi) phid (continuous across jumps of the rate).
    pub p: T,
    /// Joint angle (rad).
    pub phi: T,
    /// Heading of platform 1 (rad).
    pub psi: T,
    /// Hinge position x (m).
    pub x: T,
    /// Hinge position y (m).
    pub y: T,
}

/// Sines and cosines of phi and psi, carried along with a [`KinState`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trig<T = f64> {
    /// sin(phi).
    pub sphi: T,
    /// cos(phi).
    pub cphi: T,
    /// sin(psi).
    pub spsi: T,
    /// cos(psi).
    pub cpsi: T,
}

impl Trig {
    /// From the library sine and cosine of the state's angles.
    #[inline]
    pub fn of(s: &KinState) -> Self {
        let (sphi, cphi) = s.phi.sin_cos();
        let (spsi, cpsi) = s.psi.sin_cos();
        Self {
            sphi,
            cphi,
            spsi,
            cpsi,
        }
    }
}

impl<T: Real> Trig<T> {
    /// Both (sin, cos) pairs scaled back to unit length (one Newton step for 1/|v|, exact to
    /// rounding for the drift of a few thousand rotations), so the carried values cannot
    /// drift off the unit circle however long an episode runs.
    #[inline(always)]
    pub fn renormalized(self) -> Self {
        let unit = |s: T, c: T| {
            let f = T::splat(1.5) - (s * s + c * c) * 0.5;
            (s * f, c * f)
        };
        let (sphi, cphi) = unit(self.sphi, self.cphi);
        let (spsi, cpsi) = unit(self.spsi, self.cpsi);
        Self {
            sphi,
            cphi,
            spsi,
            cpsi,
        }
    }
}

/// sin and cos of x for |x| <= 0.06, Horner in x^2: the first omitted terms, x^11/11! and
/// x^10/10!, are below 1e-20 and 2e-19 there.
#[inline(always)]
fn sin_cos_short<T: Real>(x: T) -> (T, T) {
    const S3: f64 = -1.0 / 6.0;
    const S5: f64 = 1.0 / 120.0;
    const S7: f64 = -1.0 / 5040.0;
    const S9: f64 = 1.0 / 362880.0;
    const C2: f64 = -0.5;
    const C4: f64 = 1.0 / 24.0;
    const C6: f64 = -1.0 / 720.0;
    const C8: f64 = 1.0 / 40320.0;
    let x2 = x * x;
    let s = x + x * x2 * (((x2 * S9 + S7) * x2 + S5) * x2 + S3);
    let c = x2 * (((x2 * C8 + C6) * x2 + C4) * x2 + C2) + 1.0;
    (s, c)
}

/// sin and cos of x: Taylor series for |x| <= 0.5 (truncation below 1e-16 relative; odd and
/// even exactly, so mirrored inputs give mirrored outputs), the library otherwise.
#[inline(always)]
pub fn sin_cos_small(x: f64) -> (f64, f64) {
    let ax = x.abs();
    if ax > 0.5 {
        return x.sin_cos();
    }
    if ax <= 0.06 {
        return sin_cos_short(x);
    }
    // Horner in x^2 with the ratios of successive Taylor coefficients, as multiplications
    // (a division by a constant stays a division: it is not exact as a multiplication)
    const S: [f64; 6] = [
        1.0 / 6.0,
        1.0 / 20.0,
        1.0 / 42.0,
        1.0 / 72.0,
        1.0 / 110.0,
        1.0 / 156.0,
    ];
    const C: [f64; 7] = [
        1.0 / 2.0,
        1.0 / 12.0,
        1.0 / 30.0,
        1.0 / 56.0,
        1.0 / 90.0,
        1.0 / 132.0,
        1.0 / 182.0,
    ];
    let x2 = x * x;
    let mut s = 1.0;
    for k in S.iter().rev() {
        s = 1.0 - x2 * k * s;
    }
    let mut c = 1.0;
    for k in C.iter().rev() {
        c = 1.0 - x2 * k * c;
    }
    let s = x * s;
    (s, c)
}

/// [`sin_cos_small`] per lane: the short series in every lane, and the scalar function in
/// the rare groups where some lane is beyond its range.
#[inline(always)]
pub fn sin_cos_lanes<T: Real>(x: T) -> (T, T) {
    if x.abs().any_gt(0.06) {
        (x.map(|v| sin_cos_small(v).0), x.map(|v| sin_cos_small(v).1))
    } else {
        sin_cos_short(x)
    }
}

/// (sin, cos) of a + b from those of a and b.
#[inline(always)]
fn rotate<T: Real>(sa: T, ca: T, sb: T, cb: T) -> (T, T) {
    (sa * cb + ca * sb, ca * cb - sa * sb)
}

#[inline(always)]
fn deriv<T: Real>(t: &PhiTerms<T>, c1: T, u: T, p: T, sp: T, cp: T) -> [T; 4] {
    let v1 = p + t.beta * u;
    let omega = t.omega(u, v1);
    let v2 = -c1 * omega;
    [t.p_dot(u, p), omega, v1 * cp - v2 * sp, v1 * sp + v2 * cp]
}

/// The joint's path over a substep of length `h` at the rate `u`, from (sin, cos) of phi at
/// its start: (sin, cos) at the midpoint and at the end, by angle addition.
#[inline(always)]
pub fn phi_path<T: Real>(sphi: T, cphi: T, u: T, h: f64) -> ((T, T), (T, T)) {
    let (sd, cd) = sin_cos_lanes(u * (0.5 * h));
    let mid = rotate(sphi, cphi, sd, cd);
    let end = rotate(mid.0, mid.1, sd, cd);
    (mid, end)
}

/// The RK4 stages of one substep of length `h` for (p, psi, x, y), with the rate `u` held
/// and the angle terms at the substep's start, midpoint and end already evaluated (phi's
/// path does not depend on them, see [`phi_path`]); `heading` is (sin, cos) of psi,
/// carried. phi itself is left to the caller.
#[inline(always)]
pub fn rk4_stages<T: Real>(
    c1: T,
    s: &mut KinState<T>,
    heading: &mut (T, T),
    [t0, tm, t1]: [&PhiTerms<T>; 3],
    u: T,
    h: f64,
) {
    let (sp, cp) = *heading;
    let at = |d: T| {
        let (sd, cd) = sin_cos_lanes(d);
        rotate(sp, cp, sd, cd)
    };
    let hh = 0.5 * h;
    let k1 = deriv(t0, c1, u, s.p, sp, cp);
    let (s2, c2) = at(k1[1] * hh);
    let k2 = deriv(tm, c1, u, s.p + k1[0] * hh, s2, c2);
    let (s3, c3) = at(k2[1] * hh);
    let k3 = deriv(tm, c1, u, s.p + k2[0] * hh, s3, c3);
    let (s4, c4) = at(k3[1] * h);
    let k4 = deriv(t1, c1, u, s.p + k3[0] * h, s4, c4);
    let w = h / 6.0;
    let sum = |i: usize| (k1[i] + (k2[i] + k3[i]) * 2.0 + k4[i]) * w;
    let dpsi = sum(1);
    s.p = s.p + sum(0);
    s.psi = s.psi + dpsi;
    s.x = s.x + sum(2);
    s.y = s.y + sum(3);
    *heading = at(dpsi);
}

/// One RK4 step of length `h` with the rate `u` held, carrying the sines and cosines and
/// the angle terms: `t0` holds the terms at the start and is replaced by those at the end
/// (the next substep's start), so each substep evaluates the terms twice, not three times.
#[inline(always)]
pub fn rk4_substep_trig<T: Real>(
    k: &Consts<T>,
    s: &mut KinState<T>,
    tr: &mut Trig<T>,
    t0: &mut PhiTerms<T>,
    u: T,
    h: f64,
) {
    let ((sm, cm), (se, ce)) = phi_path(tr.sphi, tr.cphi, u, h);
    let tm = k.terms_sc(sm, cm);
    let t1 = k.terms_sc(se, ce);
    let mut heading = (tr.spsi, tr.cpsi);
    rk4_stages(k.c1(), s, &mut heading, [t0, &tm, &t1], u, h);
    s.phi = s.phi + u * h;
    *tr = Trig {
        sphi: se,
        cphi: ce,
        spsi: heading.0,
        cpsi: heading.1,
    };
    *t0 = t1;
}

/// One RK4 step of length `h` with the rate `u` held (sines and cosines from the library).
#[inline]
pub fn rk4_substep(model: &Model, s: &mut KinState, u: f64, h: f64) {
    let mut tr = Trig::of(s);
    let mut t0 = model.terms_sc(tr.sphi, tr.cphi);
    rk4_substep_trig(model.consts(), s, &mut tr, &mut t0, u, h);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_angle_series_match_the_library() {
        for i in -2000..=2000 {
            let x = 0.5 * i as f64 / 2000.0;
            let (s, c) = sin_cos_small(x);
            assert!((s - x.sin()).abs() <= 2e-16, "sin {x}");
            assert!((c - x.cos()).abs() <= 2e-16, "cos {x}");
            assert_eq!(sin_cos_small(-x), (-s, c));
        }
    }
}

/// RK4's stability interval on the negative real axis: its amplification factor
/// R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24 satisfies |R(z)| <= 1 for real z in
/// [-RK4_REAL_STABILITY, 0] and |R(z)| > 1 just beyond it (docs/dynamics.md §12).
pub const RK4_REAL_STABILITY: f64 = 2.785_293_563_405_282;

/// Points of the joint range at which [`largest_stable_step`] evaluates the decay rate.
const STABILITY_GRID: usize = 512;

/// The largest RK4 substep that is stable for `model` under the drive's `limits`
/// (docs/dynamics.md §12): RK4_REAL_STABILITY / max over |phi| <= phi_max of
/// C(phi) + phid_max |A(phi) / phid|, the fastest decay rate the momentum equation can have
/// with the rate held at any |phid| <= phid_max. Infinite where nothing decays.
pub fn largest_stable_step(model: &Model, limits: &crate::params::Limits) -> f64 {
    let mut fastest = 0.0f64;
    for k in 0..=STABILITY_GRID {
        let phi = limits.phi_max * (2.0 * k as f64 / STABILITY_GRID as f64 - 1.0);
        let t = model.terms(phi);
        fastest = fastest.max(t.c + limits.phid_max * t.a_hat.abs());
    }
    if fastest > 0.0 {
        RK4_REAL_STABILITY / fastest
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod stability_tests {
    use super::*;
    use crate::params::{Dynamics, Limits, Params};

    fn r(z: f64) -> f64 {
        1.0 + z + z * z / 2.0 + z.powi(3) / 6.0 + z.powi(4) / 24.0
    }

    #[test]
    fn the_stability_interval_is_where_rk4s_amplification_reaches_one() {
        assert!((r(-RK4_REAL_STABILITY).abs() - 1.0).abs() < 1e-12);
        for z in [-2.7, -2.0, -1.0, -0.1] {
            assert!(r(z).abs() < 1.0, "{z}");
        }
        assert!(r(-RK4_REAL_STABILITY * 1.001).abs() > 1.0);
    }

    #[test]
    fn table_ii_is_stable_far_beyond_the_default_step_and_scales_with_the_masses() {
        let lim = Limits::default();
        let nominal = largest_stable_step(
            &Model::new(&Params::default(), Dynamics::Derived).unwrap(),
            &lim,
        );
        assert!(nominal > 10.0 * 0.02 / 4.0, "{nominal}");
        // masses and inertias scaled by s: A / phid is unchanged (a ratio of inertias), the
        // friction rate C grows as 1 / s, so the bound falls
        let mut light = Params::default();
        for m in [&mut light.m1, &mut light.m2, &mut light.i1, &mut light.i2] {
            *m *= 1e-4;
        }
        let small = largest_stable_step(&Model::new(&light, Dynamics::Derived).unwrap(), &lim);
        assert!(small < nominal / 10.0, "{small} {nominal}");
    }
}
