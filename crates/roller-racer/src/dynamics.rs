//! The reduced equation of the Roller Racer (spec/dynamics.md §2-§5).
//!
//! Everything that depends on the joint angle alone is gathered in [`PhiTerms`]; with it the
//! reduced equation reads
//!
//! ```text
//! dv1/dt = G(phi, phid, v1) + beta(phi) phidd,
//! G      = (phid A^(phi) - C(phi)) v1 + E(phi) phid^2 + D^(phi) phid,
//! ```
//!
//! where `A = phid A^`, and for the derived model `E = -B2/phid^2`, `D^ phid = D`,
//! `beta = -B1/phidd` (the printed eq. (3) flips the signs of those three and uses
//! delta', eps'). The momentum p = v1 - beta(phi) phid obeys dp/dt = G - beta'(phi) phid^2.

use crate::error::Result;
use crate::params::{Dynamics, Params};

/// Constants of the reduced equation for one parameter set and one variant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Model {
    /// The parameters the model was built from.
    pub params: Params,
    /// Which variant of the equation.
    pub dynamics: Dynamics,
    c1: f64,
    c2: f64,
    m: f64,
    j1: f64,
    j2: f64,
    delta: f64,
    eps: f64,
    /// -1 for derived (dv1 = ... - B + D), +1 for printed (dv1 = ... + B1 + B2 - D).
    sigma: f64,
    kb: f64,
    k1: f64,
    k2: f64,
    d_cos: f64,
    d_const: f64,
}

/// The angle-dependent coefficients of the reduced equation at one phi.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhiTerms {
    /// sin(phi).
    pub sin: f64,
    /// cos(phi).
    pub cos: f64,
    /// S1 = c1 cos(phi) + c2.
    pub s1: f64,
    /// A / phid.
    pub a_hat: f64,
    /// C, the friction decay rate.
    pub c: f64,
    /// Coefficient of phid^2 in G.
    pub e: f64,
    /// Coefficient of phid in G (the friction coupling D / phid, signed per variant).
    pub d_hat: f64,
    /// beta(phi), the coefficient of phidd.
    pub beta: f64,
    /// d beta / d phi.
    pub beta_prime: f64,
    c2: f64,
    inv_s1: f64,
}

impl Model {
    /// Builds the model after validating `params`.
    pub fn new(params: &Params, dynamics: Dynamics) -> Result<Self> {
        params.validate()?;
        Ok(Self::new_unchecked(params, dynamics))
    }

    /// Builds the model without validation: for limit cases such as a massless platform
    /// (spec §7). The caller keeps S1 and J1 sin^2 phi + M S1^2 away from zero.
    pub fn new_unchecked(p: &Params, dynamics: Dynamics) -> Self {
        let j1 =
            p.i1 + p.i2 + p.m1 * p.a1 * p.a1 + p.m2 * (p.a2 * p.a2 + p.c1 * p.c1 - p.c2 * p.c2);
        let j2 = p.i2 + p.m2 * (p.a2 * p.a2 - p.c2 * p.c2);
        let (delta, eps, sigma) = match dynamics {
            Dynamics::Derived => (
                p.c1 * p.a2 * p.m2 - p.c2 * p.a1 * p.m1,
                p.m1 * p.a1 - p.c1 * p.m2,
                -1.0,
            ),
            // The printed eq. (3): delta' and eps' with + signs, B and D terms reversed.
            Dynamics::Printed => (
                p.c1 * p.a2 * p.m2 + p.c2 * p.a1 * p.m1,
                p.m1 * p.a1 + p.c1 * p.m2,
                1.0,
            ),
        };
        Self {
            params: *p,
            dynamics,
            c1: p.c1,
            c2: p.c2,
            m: p.m1 + p.m2,
            j1,
            j2,
            delta,
            eps,
            sigma,
            kb: p.b1 * p.b1 * p.k1 + p.b2 * p.b2 * p.k2,
            k1: p.k1,
            k2: p.k2,
            d_cos: p.c1 * p.k2 * (p.b2 * p.b2 - p.c2 * p.c2),
            d_const: p.c2 * (p.b1 * p.b1 * p.k1 + p.c1 * p.c1 * p.k2),
        }
    }

    /// J1 = I1 + I2 + m1 a1^2 + m2 (a2^2 + c1^2 - c2^2).
    pub fn j1(&self) -> f64 {
        self.j1
    }

    /// J2 = I2 + m2 (a2^2 - c2^2).
    pub fn j2(&self) -> f64 {
        self.j2
    }

    /// The coefficients at angle phi.
    #[inline]
    pub fn terms(&self, phi: f64) -> PhiTerms {
        let (s, c) = phi.sin_cos();
        self.terms_sc(s, c)
    }

    /// The coefficients from sin(phi) and cos(phi) (no trigonometry inside).
    #[inline]
    pub fn terms_sc(&self, sin: f64, cos: f64) -> PhiTerms {
        let (c1, c2, j1, j2, m) = (self.c1, self.c2, self.j1, self.j2, self.m);
        let s1 = c1 * cos + c2;
        let s2 = c1 + c2 * cos;
        let sin2 = sin * sin;
        let den = j1 * sin2 + m * s1 * s1;
        // one division for the three reciprocals
        let inv_s1_den = 1.0 / (s1 * den);
        let inv_den = s1 * inv_s1_den;
        let inv_s1 = den * inv_s1_den;
        // A = -phid sin(phi) (J1 S2 + delta S1) / (S1 den)
        let a_hat = -sin * (j1 * s2 + self.delta * s1) * inv_s1_den;
        // C = 2 [(b1^2 k1 + b2^2 k2) sin^2 + k1 S1^2 + k2 S2^2] / den
        let c = 2.0 * (self.kb * sin2 + self.k1 * s1 * s1 + self.k2 * s2 * s2) * inv_den;
        // D = 2 phid sin [c1 k2 (b2^2 - c2^2) cos - c2 (b1^2 k1 + c1^2 k2)] / den
        let d = 2.0 * sin * (self.d_cos * cos - self.d_const) * inv_den;
        // B2 = phid^2 [J1 c1 c2 sin^2 - S1 (c1 delta cos + eps c2 S1)] / (S1 den)
        let b2 =
            (j1 * c1 * c2 * sin2 - s1 * (c1 * self.delta * cos + self.eps * c2 * s1)) * inv_s1_den;
        // B1 = phidd sin (J1 c2 - J2 S1) / den, and its derivative in phi.
        let num = j1 * c2 - j2 * s1;
        let b1 = sin * num * inv_den;
        let num_prime = j2 * c1 * sin;
        let den_prime = 2.0 * sin * (j1 * cos - m * c1 * s1);
        let b1_prime =
            (cos * num + sin * num_prime) * inv_den - sin * num * den_prime * inv_den * inv_den;
        let sg = self.sigma;
        PhiTerms {
            sin,
            cos,
            s1,
            a_hat,
            c,
            e: sg * b2,
            d_hat: -sg * d,
            beta: sg * b1,
            beta_prime: sg * b1_prime,
            c2,
            inv_s1,
        }
    }

    /// dv1/dt at (phi, phid, phidd, v1): the reduced equation itself.
    pub fn v1_dot(&self, phi: f64, phid: f64, phidd: f64, v1: f64) -> f64 {
        let t = self.terms(phi);
        t.g(phid, v1) + t.beta * phidd
    }

    /// beta(phi), the coefficient of phidd in dv1/dt.
    pub fn beta(&self, phi: f64) -> f64 {
        self.terms(phi).beta
    }

    /// d beta / d phi in closed form.
    pub fn beta_prime(&self, phi: f64) -> f64 {
        self.terms(phi).beta_prime
    }

    /// Reconstruction (spec §3): (omega, v2) from (phi, phid, v1).
    pub fn omega_v2(&self, phi: f64, phid: f64, v1: f64) -> (f64, f64) {
        let omega = self.terms(phi).omega(phid, v1);
        (omega, -self.c1 * omega)
    }

    /// The hinge's distance to wheel pair 1, c1 (v2 = -c1 omega).
    #[inline]
    pub fn c1(&self) -> f64 {
        self.c1
    }
}

impl PhiTerms {
    /// The part of dv1/dt without phidd.
    #[inline]
    pub fn g(&self, phid: f64, v1: f64) -> f64 {
        (phid * self.a_hat - self.c) * v1 + (self.e * phid + self.d_hat) * phid
    }

    /// dp/dt with the rate phid held: G - beta'(phi) phid^2, at momentum p.
    #[inline]
    pub fn p_dot(&self, phid: f64, p: f64) -> f64 {
        let v1 = p + self.beta * phid;
        self.g(phid, v1) - self.beta_prime * phid * phid
    }

    /// omega = psid = -(v1 sin phi + c2 phid) / S1.
    #[inline]
    pub fn omega(&self, phid: f64, v1: f64) -> f64 {
        -(v1 * self.sin + self.c2 * phid) * self.inv_s1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beta_prime_matches_central_difference() {
        for dynamics in [Dynamics::Derived, Dynamics::Printed] {
            let m = Model::new(&Params::default(), dynamics).unwrap();
            for i in 0..=40 {
                let phi = -1.2 + 2.4 * i as f64 / 40.0;
                let h = 1e-5;
                let fd = (m.beta(phi + h) - m.beta(phi - h)) / (2.0 * h);
                let exact = m.beta_prime(phi);
                assert!(
                    (fd - exact).abs() <= 1e-8 * (1.0 + exact.abs()),
                    "phi {phi}: {fd} vs {exact}"
                );
            }
        }
    }

    #[test]
    fn printed_beta_is_minus_derived() {
        let p = Params::default();
        let d = Model::new(&p, Dynamics::Derived).unwrap();
        let q = Model::new(&p, Dynamics::Printed).unwrap();
        for phi in [-0.7, -0.1, 0.3, 0.8] {
            assert_eq!(d.beta(phi), -q.beta(phi));
        }
    }
}
