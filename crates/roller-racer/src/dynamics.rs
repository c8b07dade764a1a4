//! The reduced equation of the Roller Racer (docs/dynamics.md §2-§5).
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
use crate::simd::Real;

/// Constants of the reduced equation for one parameter set and one variant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Model {
    /// The parameters the model was built from.
    pub params: Params,
    /// Which variant of the equation.
    pub dynamics: Dynamics,
    j1: f64,
    k: Consts<f64>,
}

/// The constants the angle terms are computed from, per env (`T = f64`) or per lane:
/// products of the parameters, with the variant's signs folded in, so that
/// [`Consts::terms_sc`] spends no multiplication on constants alone.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Consts<T = f64> {
    c1: T,
    c2: T,
    j1: T,
    m: T,
    // A^ = sin (a_j1 S2 + a_delta S1) / (S1 den): a_j1 = -J1, a_delta = -delta
    a_j1: T,
    a_delta: T,
    // C = (c_kb sin^2 + c_k1 S1^2 + c_k2 S2^2) / den: 2 (b1^2 k1 + b2^2 k2), 2 k1, 2 k2
    c_kb: T,
    c_k1: T,
    c_k2: T,
    // d_hat = sin (d_cos cos - d_const) / den, both times -2 sigma
    d_cos: T,
    d_const: T,
    // e = (e_sin2 sin^2 - S1 (e_cos cos + e_s1 S1)) / (S1 den): sigma J1 c1 c2,
    // sigma c1 delta, sigma eps c2
    e_sin2: T,
    e_cos: T,
    e_s1: T,
    // beta = sin (b_const - b_s1 S1) / den: sigma J1 c2, sigma J2; b_prime = sigma J2 c1
    b_const: T,
    b_s1: T,
    b_prime: T,
    // den' = sin (dp_cos cos - dp_s1 S1): 2 J1, 2 M c1
    dp_cos: T,
    dp_s1: T,
}

/// The angle-dependent coefficients of the reduced equation at one phi.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhiTerms<T = f64> {
    /// sin(phi).
    pub sin: T,
    /// cos(phi).
    pub cos: T,
    /// S1 = c1 cos(phi) + c2.
    pub s1: T,
    /// A / phid.
    pub a_hat: T,
    /// C, the friction decay rate.
    pub c: T,
    /// Coefficient of phid^2 in G.
    pub e: T,
    /// Coefficient of phid in G (the friction coupling D / phid, signed per variant).
    pub d_hat: T,
    /// beta(phi), the coefficient of phidd.
    pub beta: T,
    /// d beta / d phi.
    pub beta_prime: T,
    c2: T,
    inv_s1: T,
}

impl Model {
    /// Builds the model after validating `params`.
    pub fn new(params: &Params, dynamics: Dynamics) -> Result<Self> {
        params.validate()?;
        Ok(Self::new_unchecked(params, dynamics))
    }

    /// Finite inputs can still overflow in the model's constants (b1 = 1e200 gives
    /// b1^2 = inf): each constant the dynamics uses must be finite, for either equation.
    pub(crate) fn check_finite(params: &Params) -> Result<()> {
        for dynamics in [Dynamics::Derived, Dynamics::Printed] {
            let m = Self::new_unchecked(params, dynamics);
            for (name, v) in m.k.named() {
                crate::error::check(
                    v.is_finite(),
                    name,
                    v,
                    "must be finite (a quantity the dynamics derives from the parameters)",
                )?;
            }
        }
        Ok(())
    }

    /// Builds the model without validation: for limit cases such as a massless platform
    /// (docs/dynamics.md §7). The caller keeps S1 and J1 sin^2 phi + M S1^2 away from zero.
    pub fn new_unchecked(p: &Params, dynamics: Dynamics) -> Self {
        let j1 = p.j1();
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
        let m = p.m1 + p.m2;
        let kb = p.b1 * p.b1 * p.k1 + p.b2 * p.b2 * p.k2;
        let d_cos = p.c1 * p.k2 * (p.b2 * p.b2 - p.c2 * p.c2);
        let d_const = p.c2 * (p.b1 * p.b1 * p.k1 + p.c1 * p.c1 * p.k2);
        Self {
            params: *p,
            dynamics,
            j1,
            k: Consts {
                c1: p.c1,
                c2: p.c2,
                j1,
                m,
                a_j1: -j1,
                a_delta: -delta,
                c_kb: 2.0 * kb,
                c_k1: 2.0 * p.k1,
                c_k2: 2.0 * p.k2,
                d_cos: -2.0 * sigma * d_cos,
                d_const: -2.0 * sigma * d_const,
                e_sin2: sigma * j1 * p.c1 * p.c2,
                e_cos: sigma * p.c1 * delta,
                e_s1: sigma * eps * p.c2,
                b_const: sigma * j1 * p.c2,
                b_s1: sigma * j2,
                b_prime: sigma * j2 * p.c1,
                dp_cos: 2.0 * j1,
                dp_s1: 2.0 * m * p.c1,
            },
        }
    }

    /// J1 = I1 + I2 + m1 a1^2 + m2 (a2^2 + c1^2 - c2^2).
    pub fn j1(&self) -> f64 {
        self.j1
    }

    /// The constants of the angle terms.
    #[inline]
    pub fn consts(&self) -> &Consts<f64> {
        &self.k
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
        self.k.terms_sc(sin, cos)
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

    /// Reconstruction (docs/dynamics.md §3): (omega, v2) from (phi, phid, v1).
    pub fn omega_v2(&self, phi: f64, phid: f64, v1: f64) -> (f64, f64) {
        let omega = self.terms(phi).omega(phid, v1);
        (omega, -self.k.c1 * omega)
    }

    /// The hinge's distance to wheel pair 1, c1 (v2 = -c1 omega).
    #[inline]
    pub fn c1(&self) -> f64 {
        self.k.c1
    }
}

impl Consts<f64> {
    /// Every constant with what it is in terms of the parameters (for messages).
    pub fn named(&self) -> [(&'static str, f64); 19] {
        [
            ("c1", self.c1),
            ("c2", self.c2),
            ("J1 = I1 + I2 + m1 a1^2 + m2 (a2^2 + c1^2 - c2^2)", self.j1),
            ("m1 + m2", self.m),
            ("J1", self.a_j1),
            ("delta (c1 a2 m2 - c2 a1 m1)", self.a_delta),
            ("2 (b1^2 k1 + b2^2 k2)", self.c_kb),
            ("2 k1", self.c_k1),
            ("2 k2", self.c_k2),
            ("2 c1 k2 (b2^2 - c2^2)", self.d_cos),
            ("2 c2 (b1^2 k1 + c1^2 k2)", self.d_const),
            ("J1 c1 c2", self.e_sin2),
            ("c1 delta", self.e_cos),
            ("eps c2 (eps = m1 a1 - c1 m2)", self.e_s1),
            ("J1 c2", self.b_const),
            ("J2 = I2 + m2 (a2^2 - c2^2)", self.b_s1),
            ("J2 c1", self.b_prime),
            ("2 J1", self.dp_cos),
            ("2 (m1 + m2) c1", self.dp_s1),
        ]
    }
}

impl<T: Real> Consts<T> {
    /// Lane j holds the constants of `f(j)`.
    #[inline(always)]
    pub fn gather<'a>(f: impl Fn(usize) -> &'a Consts<f64>) -> Self {
        macro_rules! g {
            ($($x:ident),*) => { Self { $($x: T::from_fn(|j| f(j).$x)),* } };
        }
        g!(
            c1, c2, j1, m, a_j1, a_delta, c_kb, c_k1, c_k2, d_cos, d_const, e_sin2, e_cos, e_s1,
            b_const, b_s1, b_prime, dp_cos, dp_s1
        )
    }

    /// Every lane holds the constants `k`.
    #[inline(always)]
    pub fn splat(k: &Consts<f64>) -> Self {
        Self::gather(|_| k)
    }

    /// c1 (v2 = -c1 omega).
    #[inline(always)]
    pub fn c1(&self) -> T {
        self.c1
    }

    /// The coefficients from sin(phi) and cos(phi) (no trigonometry inside).
    #[inline(always)]
    pub fn terms_sc(&self, sin: T, cos: T) -> PhiTerms<T> {
        let s1 = self.c1 * cos + self.c2;
        let s2 = self.c2 * cos + self.c1;
        let sin2 = sin * sin;
        let s1sq = s1 * s1;
        let den = self.j1 * sin2 + self.m * s1sq;
        // one division for the three reciprocals
        let inv_s1_den = T::splat(1.0) / (s1 * den);
        let inv_den = s1 * inv_s1_den;
        let inv_s1 = den * inv_s1_den;
        // A = -phid sin(phi) (J1 S2 + delta S1) / (S1 den)
        let a_hat = sin * (self.a_j1 * s2 + self.a_delta * s1) * inv_s1_den;
        // C = 2 [(b1^2 k1 + b2^2 k2) sin^2 + k1 S1^2 + k2 S2^2] / den
        let c = (self.c_kb * sin2 + self.c_k1 * s1sq + self.c_k2 * s2 * s2) * inv_den;
        // D = 2 phid sin [c1 k2 (b2^2 - c2^2) cos - c2 (b1^2 k1 + c1^2 k2)] / den,
        // and d_hat = -sigma D / phid
        let d_hat = sin * (self.d_cos * cos - self.d_const) * inv_den;
        // B2 = phid^2 [J1 c1 c2 sin^2 - S1 (c1 delta cos + eps c2 S1)] / (S1 den), e = sigma B2
        let e = (self.e_sin2 * sin2 - s1 * (self.e_cos * cos + self.e_s1 * s1)) * inv_s1_den;
        // B1 = phidd sin (J1 c2 - J2 S1) / den, beta = sigma B1, and its derivative in phi
        let num = self.b_const - self.b_s1 * s1;
        let beta = sin * num * inv_den;
        let num_prime = self.b_prime * sin;
        let den_prime = sin * (self.dp_cos * cos - self.dp_s1 * s1);
        let beta_prime = (cos * num + sin * num_prime - beta * den_prime) * inv_den;
        PhiTerms {
            sin,
            cos,
            s1,
            a_hat,
            c,
            e,
            d_hat,
            beta,
            beta_prime,
            c2: self.c2,
            inv_s1,
        }
    }
}

impl<T: Real> PhiTerms<T> {
    /// The part of dv1/dt without phidd.
    #[inline(always)]
    pub fn g(&self, phid: T, v1: T) -> T {
        (phid * self.a_hat - self.c) * v1 + (self.e * phid + self.d_hat) * phid
    }

    /// dp/dt with the rate phid held: G - beta'(phi) phid^2, at momentum p.
    #[inline(always)]
    pub fn p_dot(&self, phid: T, p: T) -> T {
        let v1 = p + self.beta * phid;
        self.g(phid, v1) - self.beta_prime * phid * phid
    }

    /// omega = psid = -(v1 sin phi + c2 phid) / S1.
    #[inline(always)]
    pub fn omega(&self, phid: T, v1: T) -> T {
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
