//! Classical RK4 on (p, phi, psi, x, y) with the joint rate held over the substep (spec §5).
//!
//! No trigonometry per stage: phi is linear in time within a substep, so its sine and
//! cosine at the midpoint and the end follow from the start by angle addition; the heading's
//! sine and cosine at each stage follow the same way from its value at the substep's start.
//! The increments are small, so their sines and cosines come from short Taylor series
//! (exact to rounding). The caller carries [`Trig`] across substeps and refreshes it from
//! the library functions once per env step, so no rounding drift accumulates.

use crate::dynamics::{Model, PhiTerms};

/// The continuous state advanced by the integrator. phi is linear in time within a
/// substep (its rate is held), so only p, psi, x and y need stages.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct KinState {
    /// Momentum p = v1 - beta(phi) phid (continuous across jumps of the rate).
    pub p: f64,
    /// Joint angle (rad).
    pub phi: f64,
    /// Heading of platform 1 (rad).
    pub psi: f64,
    /// Hinge position x (m).
    pub x: f64,
    /// Hinge position y (m).
    pub y: f64,
}

/// Sines and cosines of phi and psi, carried along with a [`KinState`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trig {
    /// sin(phi).
    pub sphi: f64,
    /// cos(phi).
    pub cphi: f64,
    /// sin(psi).
    pub spsi: f64,
    /// cos(psi).
    pub cpsi: f64,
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

/// sin and cos of x: Taylor series for |x| <= 0.5 (truncation below 1e-16 relative; odd and
/// even exactly, so mirrored inputs give mirrored outputs), the library otherwise.
#[inline(always)]
pub fn sin_cos_small(x: f64) -> (f64, f64) {
    let ax = x.abs();
    if ax > 0.5 {
        return x.sin_cos();
    }
    if ax <= 0.06 {
        // truncation below x^11/11! and x^10/10! (< 1e-18 here)
        let x2 = x * x;
        let s = x
            * (1.0
                - x2 * (1.0 / 6.0)
                    * (1.0
                        - x2 * (1.0 / 20.0)
                            * (1.0 - x2 * (1.0 / 42.0) * (1.0 - x2 * (1.0 / 72.0)))));
        let c = 1.0
            - x2 * 0.5
                * (1.0
                    - x2 * (1.0 / 12.0)
                        * (1.0
                            - x2 * (1.0 / 30.0)
                                * (1.0 - x2 * (1.0 / 56.0) * (1.0 - x2 * (1.0 / 90.0)))));
        return (s, c);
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

/// (sin, cos) of a + b from those of a and b.
#[inline(always)]
fn rotate(sa: f64, ca: f64, sb: f64, cb: f64) -> (f64, f64) {
    (sa * cb + ca * sb, ca * cb - sa * sb)
}

#[inline(always)]
fn deriv(t: &PhiTerms, c1: f64, u: f64, p: f64, sp: f64, cp: f64) -> [f64; 4] {
    let v1 = p + t.beta * u;
    let omega = t.omega(u, v1);
    let v2 = -c1 * omega;
    [t.p_dot(u, p), omega, v1 * cp - v2 * sp, v1 * sp + v2 * cp]
}

/// One RK4 step of length `h` with the rate `u` held, carrying the sines and cosines and
/// the angle terms: `t0` holds the terms at the start and is replaced by those at the end
/// (the next substep's start), so each substep evaluates the terms twice, not three times.
#[inline]
pub fn rk4_substep_trig(
    model: &Model,
    s: &mut KinState,
    tr: &mut Trig,
    t0: &mut PhiTerms,
    u: f64,
    h: f64,
) {
    let c1 = model.c1();
    let (sd, cd) = sin_cos_small(0.5 * h * u);
    let (sm, cm) = rotate(tr.sphi, tr.cphi, sd, cd);
    let (se, ce) = rotate(sm, cm, sd, cd);
    let tm = model.terms_sc(sm, cm);
    let t1 = model.terms_sc(se, ce);
    let (sp, cp) = (tr.spsi, tr.cpsi);
    let at = |d: f64| {
        let (sd, cd) = sin_cos_small(d);
        rotate(sp, cp, sd, cd)
    };
    let k1 = deriv(t0, c1, u, s.p, sp, cp);
    let (s2, c2) = at(0.5 * h * k1[1]);
    let k2 = deriv(&tm, c1, u, s.p + 0.5 * h * k1[0], s2, c2);
    let (s3, c3) = at(0.5 * h * k2[1]);
    let k3 = deriv(&tm, c1, u, s.p + 0.5 * h * k2[0], s3, c3);
    let (s4, c4) = at(h * k3[1]);
    let k4 = deriv(&t1, c1, u, s.p + h * k3[0], s4, c4);
    let w = h / 6.0;
    let dpsi = w * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]);
    s.p += w * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]);
    s.psi += dpsi;
    s.x += w * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]);
    s.y += w * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]);
    s.phi += h * u;
    let (spsi, cpsi) = at(dpsi);
    *tr = Trig {
        sphi: se,
        cphi: ce,
        spsi,
        cpsi,
    };
    *t0 = t1;
}

/// One RK4 step of length `h` with the rate `u` held (sines and cosines from the library).
#[inline]
pub fn rk4_substep(model: &Model, s: &mut KinState, u: f64, h: f64) {
    let mut tr = Trig::of(s);
    let mut t0 = model.terms_sc(tr.sphi, tr.cphi);
    rk4_substep_trig(model, s, &mut tr, &mut t0, u, h);
}

/// v1 = p + beta(phi) phid.
#[inline]
pub fn v1_of(model: &Model, s: &KinState, u: f64) -> f64 {
    s.p + model.beta(s.phi) * u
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
