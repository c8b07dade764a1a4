//! Classical RK4 on (p, phi, psi, x, y) with the joint rate held over the substep (spec §5).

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

#[inline]
fn deriv(t: &PhiTerms, c1: f64, u: f64, p: f64, psi: f64) -> [f64; 4] {
    let v1 = p + t.beta * u;
    let omega = t.omega(u, v1);
    let v2 = -c1 * omega;
    let (sp, cp) = psi.sin_cos();
    [t.p_dot(u, p), omega, v1 * cp - v2 * sp, v1 * sp + v2 * cp]
}

/// One RK4 step of length `h` with the rate `u` held.
#[inline]
pub fn rk4_substep(model: &Model, s: &mut KinState, u: f64, h: f64) {
    let c1 = model.c1();
    let t0 = model.terms(s.phi);
    let tm = model.terms(s.phi + 0.5 * h * u);
    let t1 = model.terms(s.phi + h * u);
    let k1 = deriv(&t0, c1, u, s.p, s.psi);
    let k2 = deriv(&tm, c1, u, s.p + 0.5 * h * k1[0], s.psi + 0.5 * h * k1[1]);
    let k3 = deriv(&tm, c1, u, s.p + 0.5 * h * k2[0], s.psi + 0.5 * h * k2[1]);
    let k4 = deriv(&t1, c1, u, s.p + h * k3[0], s.psi + h * k3[1]);
    let w = h / 6.0;
    s.p += w * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]);
    s.psi += w * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]);
    s.x += w * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]);
    s.y += w * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]);
    s.phi += h * u;
}

/// v1 = p + beta(phi) phid.
#[inline]
pub fn v1_of(model: &Model, s: &KinState, u: f64) -> f64 {
    s.p + model.beta(s.phi) * u
}
