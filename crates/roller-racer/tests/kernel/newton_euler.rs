//! The reduced equation against an independent Newton-Euler model (docs/dynamics.md §8),
//! and the hand-solvable point-mass case that separates eq. (2.6) from the printed eq. (3).

use nalgebra::{SMatrix, SVector, Vector2};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use roller_racer::{rk4_substep, Dynamics, KinState, Limits, Model, Params};

type V2 = Vector2<f64>;

fn rot(th: f64) -> (V2, V2) {
    (V2::new(th.cos(), th.sin()), V2::new(-th.sin(), th.cos()))
}

fn cross(a: V2, b: V2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Velocities of the two bodies compatible with the wheel constraints, from (v1, phid):
/// solves the two no-slip conditions for (v2, omega) as a 2x2 linear system.
struct Kin {
    e1: V2,
    e2: V2,
    f1: V2,
    f2: V2,
    pdot: V2,
    th1d: f64,
    th2d: f64,
}

fn kinematics(p: &Params, psi: f64, phi: f64, phid: f64, v1: f64) -> Kin {
    let (e1, e2) = rot(psi);
    let (f1, f2) = rot(psi + phi);
    // Unknowns (v2, omega); Pdot = v1 e1 + v2 e2.
    // wheel 1: vC1 . e2 = 0, vC1 = Pdot + c1 omega e2
    // wheel 2: vC2 . f2 = 0, vC2 = Pdot - c2 (omega + phid) f2
    let a = SMatrix::<f64, 2, 2>::new(1.0, p.c1, e2.dot(&f2), -p.c2);
    let b = SVector::<f64, 2>::new(0.0, -v1 * e1.dot(&f2) + p.c2 * phid);
    let sol = a.lu().solve(&b).expect("regular");
    let (v2, omega) = (sol[0], sol[1]);
    Kin {
        e1,
        e2,
        f1,
        f2,
        pdot: v1 * e1 + v2 * e2,
        th1d: omega,
        th2d: omega + phid,
    }
}

/// dv1/dt by Newton-Euler: two rigid bodies with coordinates (centre of mass, angle), the
/// hinge, the two wheel constraints and phi(t) imposed at the acceleration level, viscous
/// friction on each of the four wheels, one linear solve [M G^T; G 0].
fn newton_euler_v1_dot(p: &Params, psi: f64, phi: f64, phid: f64, phidd: f64, v1: f64) -> f64 {
    let k = kinematics(p, psi, phi, phid, v1);
    let (e1, e2, f1, f2) = (k.e1, k.e2, k.f1, k.f2);
    let r1d = k.pdot + (p.c1 + p.a1) * k.th1d * e2; // A1 = P + (c1 + a1) e1
    let r2d = k.pdot + (p.a2 - p.c2) * k.th2d * f2; // A2 = P + (a2 - c2) f1

    // Generalised friction forces on (r1, th1, r2, th2).
    let mut q = SVector::<f64, 6>::zeros();
    let wheel = |rd: V2, thd: f64, arm: V2, roll: V2, kk: f64| -> (V2, f64) {
        // velocity of the contact point: rd + thd k x arm
        let v = rd + thd * V2::new(-arm.y, arm.x);
        let force = -kk * v.dot(&roll) * roll;
        (force, cross(arm, force))
    };
    for side in [1.0, -1.0] {
        // body 1: C1 = A1 - a1 e1, wheels at C1 +- b1 e2
        let arm1 = -p.a1 * e1 + side * p.b1 * e2;
        let (f, t) = wheel(r1d, k.th1d, arm1, e1, p.k1);
        q[0] += f.x;
        q[1] += f.y;
        q[2] += t;
        // body 2: C2 = A2 - a2 f1, wheels at C2 +- b2 f2
        let arm2 = -p.a2 * f1 + side * p.b2 * f2;
        let (f, t) = wheel(r2d, k.th2d, arm2, f1, p.k2);
        q[3] += f.x;
        q[4] += f.y;
        q[5] += t;
    }

    // Constraint rows G (5 x 6) and right-hand sides gamma = -(dG/dt) qdot (+ phidd).
    let mut g = SMatrix::<f64, 5, 6>::zeros();
    let mut gamma = SVector::<f64, 5>::zeros();
    // hinge: r1 - (c1 + a1) e1 - r2 + (a2 - c2) f1 = 0
    let l1 = p.c1 + p.a1;
    let l2 = p.a2 - p.c2;
    for d in 0..2 {
        g[(d, d)] = 1.0;
        g[(d, 2)] = -l1 * e2[d];
        g[(d, 3 + d)] = -1.0;
        g[(d, 5)] = l2 * f2[d];
        gamma[d] = -(l1 * k.th1d * k.th1d * e1[d] - l2 * k.th2d * k.th2d * f1[d]);
    }
    // wheel 1: r1d . e2 - a1 th1d = 0
    g[(2, 0)] = e2.x;
    g[(2, 1)] = e2.y;
    g[(2, 2)] = -p.a1;
    gamma[2] = k.th1d * r1d.dot(&e1);
    // wheel 2: r2d . f2 - a2 th2d = 0
    g[(3, 3)] = f2.x;
    g[(3, 4)] = f2.y;
    g[(3, 5)] = -p.a2;
    gamma[3] = k.th2d * r2d.dot(&f1);
    // imposed joint: th2 - th1 = phi(t)
    g[(4, 2)] = -1.0;
    g[(4, 5)] = 1.0;
    gamma[4] = phidd;

    let mass = [p.m1, p.m1, p.i1, p.m2, p.m2, p.i2];
    let mut sys = SMatrix::<f64, 11, 11>::zeros();
    let mut rhs = SVector::<f64, 11>::zeros();
    for i in 0..6 {
        sys[(i, i)] = mass[i];
        rhs[i] = q[i];
    }
    for r in 0..5 {
        for c in 0..6 {
            sys[(6 + r, c)] = g[(r, c)];
            sys[(c, 6 + r)] = g[(r, c)];
        }
        rhs[6 + r] = gamma[r];
    }
    let sol = sys.lu().solve(&rhs).expect("regular system");
    let (r1dd, th1dd) = (V2::new(sol[0], sol[1]), sol[2]);
    // P = A1 - (c1 + a1) e1, v1 = Pdot . e1
    let pdd = r1dd - l1 * (th1dd * e2 - k.th1d * k.th1d * e1);
    pdd.dot(&e1) + k.pdot.dot(&(k.th1d * e2))
}

fn random_params(rng: &mut ChaCha8Rng) -> Params {
    Params {
        m1: rng.random_range(0.1..1.5),
        m2: rng.random_range(0.1..1.5),
        i1: rng.random_range(0.001..0.05),
        i2: rng.random_range(0.001..0.05),
        a1: rng.random_range(-0.05..0.05),
        a2: rng.random_range(-0.05..0.05),
        c1: rng.random_range(0.08..0.3),
        c2: rng.random_range(0.02..0.2),
        b1: rng.random_range(0.03..0.12),
        b2: rng.random_range(0.03..0.12),
        k1: rng.random_range(0.0..0.1),
        k2: rng.random_range(0.0..0.1),
    }
}

#[test]
fn derived_equation_equals_newton_euler_at_random_states_and_parameters() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for case in 0..2000 {
        let p = if case == 0 {
            Params::default()
        } else {
            random_params(&mut rng)
        };
        let model = Model::new(&p, Dynamics::Derived).unwrap();
        let phi = rng.random_range(-0.8..0.8);
        let phid = rng.random_range(-10.0..10.0);
        let phidd = rng.random_range(-120.0..120.0);
        let v1 = rng.random_range(-1.0..1.0);
        let psi = rng.random_range(-3.0..3.0);
        let ne = newton_euler_v1_dot(&p, psi, phi, phid, phidd, v1);
        let red = model.v1_dot(phi, phid, phidd, v1);
        let scale = 1.0 + ne.abs();
        assert!(
            (ne - red).abs() <= 1e-9 * scale,
            "case {case}: newton-euler {ne} vs eq. (2.6) {red}, {p:?}"
        );
    }
}

#[test]
fn printed_equation_disagrees_with_newton_euler() {
    let p = Params::default();
    let model = Model::new(&p, Dynamics::Printed).unwrap();
    let (phi, phid, phidd, v1) = (0.4, 3.0, 20.0, 0.3);
    let ne = newton_euler_v1_dot(&p, 0.0, phi, phid, phidd, v1);
    let pr = model.v1_dot(phi, phid, phidd, v1);
    assert!(
        (ne - pr).abs() > 0.1 * ne.abs(),
        "printed {pr} should differ from {ne}"
    );
}

#[test]
fn reconstruction_satisfies_the_wheel_constraints() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..200 {
        let p = random_params(&mut rng);
        let model = Model::new(&p, Dynamics::Derived).unwrap();
        let (phi, phid, v1) = (
            rng.random_range(-0.8..0.8),
            rng.random_range(-5.0..5.0),
            rng.random_range(-1.0..1.0),
        );
        let k = kinematics(&p, 0.0, phi, phid, v1);
        let (omega, v2) = model.omega_v2(phi, phid, v1);
        assert!((omega - k.th1d).abs() < 1e-12 * (1.0 + omega.abs()));
        assert!((v2 - k.pdot.dot(&k.e2)).abs() < 1e-12 * (1.0 + v2.abs()));
    }
}

/// Platform 1 massless, platform 2 a point mass at C2, no friction (docs/dynamics.md §7): the point
/// mass's speed along its wheels is conserved, so no gait propels the vehicle from rest.
fn point_mass_speed_drift(dynamics: Dynamics, v1_start: f64) -> f64 {
    let p = Params {
        m1: 0.0,
        i1: 0.0,
        a1: 0.0,
        m2: 0.33,
        a2: 0.0,
        i2: 0.0,
        k1: 0.0,
        k2: 0.0,
        ..Params::default()
    };
    let model = Model::new_unchecked(&p, dynamics);
    let limits = Limits::default();
    let h = 0.002;
    let dv = limits.phidd_max * h;
    let speed = |s: &KinState, u: f64| {
        let v1 = s.p + model.beta(s.phi) * u;
        let k = kinematics(&p, s.psi, s.phi, u, v1);
        let vc2 = k.pdot - p.c2 * k.th2d * k.f2;
        vc2.dot(&k.f1)
    };
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut s = KinState {
        p: v1_start,
        phi: 0.1,
        ..KinState::default()
    };
    let mut u = 0.0;
    let s0 = speed(&s, u);
    let mut drift: f64 = 0.0;
    for step in 0..4000 {
        if step % 20 == 0 {
            // a new random rate target every 40 ms, reached through the braking drive
            let target: f64 = rng.random_range(-10.0..10.0);
            u = roller_racer::drive_rate(u, target, s.phi, &limits, h, dv);
        } else {
            u = roller_racer::drive_rate(u, u, s.phi, &limits, h, dv);
        }
        drift = drift.max((speed(&s, u) - s0).abs());
        rk4_substep(&model, &mut s, u, h);
        drift = drift.max((speed(&s, u) - s0).abs());
    }
    drift
}

#[test]
fn point_mass_case_derived_conserves_the_speed() {
    for v1_start in [0.0, 0.4] {
        let d = point_mass_speed_drift(Dynamics::Derived, v1_start);
        assert!(d < 1e-9, "derived drifts by {d}");
    }
}

#[test]
fn point_mass_case_printed_self_propels() {
    let d = point_mass_speed_drift(Dynamics::Printed, 0.0);
    assert!(d > 1e-2, "printed drift only {d}");
}
