//! The braking drive (docs/dynamics.md §6, §8): joint limit, slew limit, impulsive jumps.

use proptest::prelude::*;
use roller_racer::{ActionMode, AutoReset, Batch, Dynamics, EnvConfig, Limits, Model, Params};

use crate::common::Bufs;

/// A batch whose env step is a single substep, so every substep can be observed.
fn one_substep_batch(dt: f64, mode: ActionMode, limits: Limits) -> Batch {
    let cfg = EnvConfig {
        dt,
        substeps: 1,
        action_mode: mode,
        limits,
        max_episode_steps: None,
        autoreset: AutoReset::Disabled,
        ..EnvConfig::default()
    };
    let mut b = Batch::new(cfg, 1, 0).unwrap();
    let mut bufs = Bufs::new(&b);
    b.reset(None, &mut bufs.obs, &mut bufs.inf).unwrap();
    b
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn joint_and_slew_limits_hold_at_every_substep(
        actions in prop::collection::vec(-1.5f64..1.5, 1..400),
        dt in 0.001f64..0.02,
        position in any::<bool>(),
        phi_max in 0.2f64..1.2,
        phidd_max in 20.0f64..400.0,
    ) {
        let limits = Limits { phi_max, phid_max: 10.0, phidd_max };
        let mode = if position { ActionMode::Position } else { ActionMode::Velocity };
        let mut b = one_substep_batch(dt, mode, limits);
        let mut bufs = Bufs::new(&b);
        let dv = phidd_max * dt;
        let mut prev = b.env_state(0).unwrap();
        for &a in &actions {
            // hold each action a few substeps so that the drive reaches the limits
            for _ in 0..5 {
                bufs.run(&mut b, &[a]);
                let s = b.env_state(0).unwrap();
                prop_assert!(s.phi.abs() <= phi_max, "phi {} beyond {}", s.phi, phi_max);
                prop_assert!((s.u - prev.u).abs() <= dv * (1.0 + 1e-12), "rate jump {}", s.u - prev.u);
                prop_assert!(s.u.abs() <= limits.phid_max);
                prev = s;
            }
        }
    }
}

#[test]
fn full_rate_toward_the_limit_comes_to_rest_at_phi_max() {
    for (mode, a) in [
        (ActionMode::Velocity, 1.0),
        (ActionMode::Velocity, -1.0),
        (ActionMode::Position, 1.0),
    ] {
        let cfg = EnvConfig {
            action_mode: mode,
            reset_noise_scale: 0.0,
            max_episode_steps: None,
            ..EnvConfig::default()
        };
        let mut b = Batch::new(cfg, 1, 0).unwrap();
        let mut bufs = Bufs::new(&b);
        b.reset(None, &mut bufs.obs, &mut bufs.inf).unwrap();
        for _ in 0..200 {
            bufs.run(&mut b, &[a]);
        }
        let s = b.env_state(0).unwrap();
        let target = 0.8 * f64::signum(a);
        assert!(
            (s.phi - target).abs() <= 1e-12,
            "{mode:?}: phi {} vs {target}",
            s.phi
        );
        assert!(s.u.abs() <= 1e-12, "{mode:?}: still moving at {}", s.u);
    }
}

/// The momentum form's jump v1 -> v1 + beta(phi) du against the reduced equation with
/// phidd written out: ramp the rate from u to u' over eps with phidd = du/eps and integrate
/// dv1/dt = G + beta phidd finely; as eps -> 0 the result tends to the jump.
#[test]
fn v1_jumps_by_beta_times_the_change_of_rate() {
    let model = Model::new(&Params::default(), Dynamics::Derived).unwrap();
    for (phi0, u0, u1, v10) in [
        (0.3, 0.0, 0.6, 0.2),
        (-0.5, 2.0, 1.4, -0.1),
        (0.7, -3.0, -2.4, 0.5),
    ] {
        let du = u1 - u0;
        let jump = model.beta(phi0) * du;
        let mut errs = vec![];
        for eps in [1e-4, 1e-5] {
            let n = 2000;
            let h = eps / n as f64;
            let phidd = du / eps;
            let (mut phi, mut u, mut v1) = (phi0, u0, v10);
            let f = |phi: f64, u: f64, v1: f64| model.v1_dot(phi, u, phidd, v1);
            for _ in 0..n {
                // RK4 on (phi, u, v1) with phidd constant
                let k1 = (u, phidd, f(phi, u, v1));
                let k2 = (
                    u + 0.5 * h * phidd,
                    phidd,
                    f(
                        phi + 0.5 * h * k1.0,
                        u + 0.5 * h * phidd,
                        v1 + 0.5 * h * k1.2,
                    ),
                );
                let k3 = (
                    u + 0.5 * h * phidd,
                    phidd,
                    f(
                        phi + 0.5 * h * k2.0,
                        u + 0.5 * h * phidd,
                        v1 + 0.5 * h * k2.2,
                    ),
                );
                let k4 = (
                    u + h * phidd,
                    phidd,
                    f(phi + h * k3.0, u + h * phidd, v1 + h * k3.2),
                );
                phi += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
                v1 += h / 6.0 * (k1.2 + 2.0 * k2.2 + 2.0 * k3.2 + k4.2);
                u += h * phidd;
            }
            errs.push(v1 - v10 - jump);
        }
        // The ramp's error is first order in eps (phi and G move during the ramp), so
        // Richardson extrapolation to eps = 0 must land on the jump far closer than either.
        let limit = (10.0 * errs[1] - errs[0]) / 9.0;
        assert!(
            errs[1].abs() < 0.15 * errs[0].abs(),
            "not first order: {errs:?}"
        );
        assert!(
            limit.abs() < 1e-3 * errs[1].abs() + 1e-12,
            "jump {jump}: extrapolated error {limit}, errors {errs:?}"
        );
    }
}

#[test]
fn the_batch_applies_the_jump_through_the_momentum() {
    // With substeps = 1 the env's rate changes once per step; p is continuous across it,
    // so the observed v1 right after the change is p + beta(phi) u.
    let mut b = one_substep_batch(0.005, ActionMode::Velocity, Limits::default());
    let mut bufs = Bufs::new(&b);
    bufs.run(&mut b, &[1.0]);
    let s = b.env_state(0).unwrap();
    let model = *b.model(0).unwrap();
    let v1_obs = bufs.obs[2] as f64;
    let v1 = s.p + model.beta(s.phi) * s.u;
    assert!((v1_obs - v1).abs() < 1e-6 * (1.0 + v1.abs()));
}
