//! The hinge's offset (`phi_offset`, `phi_offset_spread`): the drive and its sensor work in
//! the drive's angle, the dynamics in the hinge's true angle, which is the drive's plus the
//! offset. Each property is checked against an independent statement of it: the drive is
//! the same machine with or without an offset; the dynamics see only the true angle; a
//! spread's draws are uniform, deterministic and part of the exact state.

use roller_racer::{ActionMode, AutoReset, Batch, EnvConfig, EnvState, Error, Limits, Params};

use crate::common::{assert_kernels_agree, Bufs};

fn action(env: usize, k: usize) -> f64 {
    ((k as f64 * 0.11 + env as f64 * 0.9).sin() * 1.4).clamp(-1.0, 1.0)
}

fn offset_cfg(offset: f64) -> EnvConfig {
    EnvConfig {
        phi_offset: offset,
        max_episode_steps: None,
        ..EnvConfig::default()
    }
}

/// The drive's evolution depends only on the commands and the drive's own angle: with the
/// same seed and actions, an env whose hinge is off by 0.05 rad observes the same drive
/// angle and rate as one without an offset (to the rounding of adding and removing the
/// offset), in both action modes and at the limits, while the vehicle itself moves
/// differently. Its true angle is the drive's plus the offset.
#[test]
fn the_drive_is_the_same_machine_with_or_without_an_offset() {
    let c = 0.05;
    for mode in [ActionMode::Velocity, ActionMode::Position] {
        let run = |offset: f64| {
            let cfg = EnvConfig {
                action_mode: mode,
                ..offset_cfg(offset)
            };
            let mut b = Batch::new(cfg, 6, 3).unwrap();
            let mut bufs = Bufs::new(&b);
            bufs.reset(&mut b);
            let mut rows = vec![bufs.obs.clone()];
            let mut states = vec![];
            for k in 0..600 {
                // the first env pushes against the limit for long stretches
                let a: Vec<f64> = (0..6)
                    .map(|i| if i == 0 { 1.5 } else { action(i, k) })
                    .collect();
                bufs.run(&mut b, &a);
                rows.push(bufs.obs.clone());
                states.push((0..6).map(|i| b.env_state(i).unwrap()).collect::<Vec<_>>());
            }
            (rows, states)
        };
        let (with, with_states) = run(c);
        let (without, _) = run(0.0);
        let mut v1_apart = 0f64;
        for (k, (a, b)) in with.iter().zip(&without).enumerate() {
            for i in 0..6 {
                let (ra, rb) = (&a[i * 6..i * 6 + 6], &b[i * 6..i * 6 + 6]);
                assert!(
                    (ra[0] - rb[0]).abs() <= 1e-6,
                    "{mode:?} step {k} env {i}: phi"
                );
                assert!(
                    (ra[1] - rb[1]).abs() <= 1e-5,
                    "{mode:?} step {k} env {i}: phid"
                );
                v1_apart = v1_apart.max((ra[2] - rb[2]).abs() as f64);
            }
        }
        assert!(
            v1_apart > 1e-3,
            "{mode:?}: the offset changed nothing ({v1_apart})"
        );
        // at the limit the drive's angle is phi_max, the hinge's phi_max + c
        let last = with.last().unwrap();
        assert_eq!(last[0], Limits::default().phi_max as f32, "{mode:?}");
        let s = with_states.last().unwrap()[0];
        assert!(
            (s.phi - (Limits::default().phi_max + c)).abs() < 1e-12,
            "{mode:?}"
        );
        for (k, states) in with_states.iter().enumerate() {
            for (i, s) in states.iter().enumerate() {
                let obs = with[k + 1][i * 6] as f64;
                assert!((s.phi - c - obs).abs() < 1e-6, "step {k} env {i}");
            }
        }
    }
}

/// The dynamics see the true angle only: an env whose drive holds its zero with the hinge
/// off by c moves exactly as one without an offset whose drive holds c (position mode),
/// from the same state; only the observed angle differs, by c.
#[test]
fn the_dynamics_see_the_true_angle_only() {
    let c = 0.03;
    let lim = Limits::default();
    let start = EnvState {
        p: 0.8,
        phi: c,
        u: 0.0,
        psi: 0.4,
        x: 1.0,
        y: -2.0,
        axis_x: 0.4f64.cos(),
        axis_y: 0.4f64.sin(),
        steps: 0,
        needs_reset: false,
    };
    let mut runs = vec![];
    for (offset, action) in [(c, 0.0), (0.0, c / lim.phi_max)] {
        let cfg = EnvConfig {
            action_mode: ActionMode::Position,
            ctrl_cost_weight: 0.0, // the two envs' actions differ
            ..offset_cfg(offset)
        };
        let mut b = Batch::new(cfg, 1, 0).unwrap();
        let mut bufs = Bufs::new(&b);
        bufs.reset(&mut b);
        b.set_env_state(0, &start).unwrap();
        let mut out = vec![];
        for _ in 0..500 {
            bufs.run(&mut b, &[action]);
            let s = b.env_state(0).unwrap();
            out.push((s, bufs.obs.clone(), bufs.r[0]));
        }
        runs.push(out);
    }
    for (k, ((sa, oa, ra), (sb, ob, rb))) in runs[0].iter().zip(&runs[1]).enumerate() {
        for (name, a, b) in [
            ("phi", sa.phi, sb.phi),
            ("p", sa.p, sb.p),
            ("psi", sa.psi, sb.psi),
            ("x", sa.x, sb.x),
            ("y", sa.y, sb.y),
            ("reward", *ra, *rb),
        ] {
            assert!(
                (a - b).abs() <= 1e-12 * (1.0 + b.abs()),
                "step {k}: {name} {a} {b}"
            );
        }
        assert!(
            ((ob[0] - oa[0]) as f64 - c).abs() < 1e-6,
            "step {k}: observed angle"
        );
        for j in 1..6 {
            assert!((oa[j] - ob[j]).abs() <= 1e-6, "step {k}: obs[{j}]");
        }
    }
    // and it moved: the vehicle coasted on its held angle
    let end = runs[0].last().unwrap().0;
    assert!((end.x - 1.0).hypot(end.y + 2.0) > 0.1 && (end.psi - 0.4).abs() > 0.01);
}

/// Before any reset an env is at rest with its drive at zero: the hinge is at the offset.
/// After a reset the drive's angle carries the reset noise, within the drive's limits.
#[test]
fn reset_puts_the_noise_on_the_drives_angle() {
    let c = -0.02;
    let b = Batch::new(offset_cfg(c), 2, 0).unwrap();
    assert_eq!(b.env_state(0).unwrap().phi, c);
    assert_eq!(b.phi_offset(1).unwrap(), c);
    let mut obs = vec![0f32; 2 * 6];
    b.observe(&mut obs).unwrap();
    assert_eq!(obs[0], 0.0);
    let cfg = EnvConfig {
        reset_noise_scale: 5.0, // wider than the drive's range: clipped to it
        ..offset_cfg(c)
    };
    let mut b = Batch::new(cfg, 64, 1).unwrap();
    let mut bufs = Bufs::new(&b);
    bufs.reset(&mut b);
    let phi_max = Limits::default().phi_max;
    let mut at_limit = 0;
    for i in 0..64 {
        let drive = bufs.obs[i * 6] as f64;
        assert!(drive.abs() <= phi_max as f32 as f64, "env {i}: {drive}");
        let s = b.env_state(i).unwrap();
        assert!((s.phi - c - drive).abs() < 1e-6, "env {i}");
        at_limit += usize::from((drive.abs() - phi_max).abs() < 1e-6);
    }
    assert!(at_limit > 10, "{at_limit}");
}

/// With a spread, each reset draws an env's offset uniformly within it, from the env's own
/// stream: deterministic from the seed, different from env to env and from episode to
/// episode, with the mean and spread of a uniform draw; without one no draw is taken, so
/// the reset noise is the same as without the option.
#[test]
fn a_spread_draws_each_episodes_offset_uniformly() {
    let (c, s) = (0.01, 0.02);
    let cfg = EnvConfig {
        phi_offset_spread: s,
        ..offset_cfg(c)
    };
    let offsets = |seed: u64, resets: usize| {
        let mut b = Batch::new(cfg, 200, seed).unwrap();
        let mut bufs = Bufs::new(&b);
        let mut all = vec![];
        for _ in 0..resets {
            bufs.reset(&mut b);
            all.push(
                (0..200)
                    .map(|i| b.phi_offset(i).unwrap())
                    .collect::<Vec<_>>(),
            );
        }
        all
    };
    let draws = offsets(9, 5);
    assert_eq!(draws, offsets(9, 5));
    assert_ne!(draws[0], offsets(10, 1)[0]);
    assert_ne!(draws[0], draws[1]);
    let flat: Vec<f64> = draws.concat();
    assert!(flat.iter().all(|&o| (c - s..=c + s).contains(&o)));
    let n = flat.len() as f64;
    let mean = flat.iter().sum::<f64>() / n;
    let var = flat.iter().map(|o| (o - mean).powi(2)).sum::<f64>() / n;
    // a uniform draw on [c - s, c + s]: mean c, variance s^2 / 3 (1000 draws: 4 sigma)
    let sigma_mean = s / (3.0 * n).sqrt();
    assert!((mean - c).abs() < 4.0 * sigma_mean, "{mean}");
    assert!((var / (s * s / 3.0) - 1.0).abs() < 0.15, "{var}");
    // no spread: the reset noise (the drive's angle, v1, psi) is the one without the option
    // (omega, the fourth component, depends on the true angle)
    let mut a = Batch::new(offset_cfg(c), 8, 4).unwrap();
    let mut b = Batch::new(offset_cfg(0.0), 8, 4).unwrap();
    let (mut ba, mut bb) = (Bufs::new(&a), Bufs::new(&b));
    ba.reset(&mut a);
    bb.reset(&mut b);
    for i in 0..8 {
        for j in [0, 1, 2, 4, 5] {
            assert_eq!(ba.obs[i * 6 + j], bb.obs[i * 6 + j], "env {i} obs[{j}]");
        }
    }
}

/// The offsets are part of the exact state: a batch restored from another's bytes carries
/// its offsets and continues bit for bit; setting an env's dynamic state keeps its offset.
#[test]
fn the_offsets_are_part_of_the_exact_state() {
    let cfg = EnvConfig {
        phi_offset_spread: 0.02,
        action_mode: ActionMode::Position,
        max_episode_steps: Some(90),
        autoreset: AutoReset::NextStep,
        ..offset_cfg(-0.01)
    };
    let mut a = Batch::new(cfg, 7, 21).unwrap();
    let mut ba = Bufs::new(&a);
    ba.reset(&mut a);
    for k in 0..130 {
        let acts: Vec<f64> = (0..7).map(|i| action(i, k)).collect();
        ba.run(&mut a, &acts);
    }
    let saved = a.get_state();
    let mut b = Batch::new(cfg, 7, 0).unwrap();
    assert_ne!(b.phi_offset(3).unwrap(), a.phi_offset(3).unwrap());
    b.set_state(&saved).unwrap();
    assert_eq!(b.get_state(), saved);
    let mut bb = Bufs::new(&b);
    for k in 130..400 {
        let acts: Vec<f64> = (0..7).map(|i| action(i, k)).collect();
        ba.run(&mut a, &acts);
        bb.run(&mut b, &acts);
        assert_eq!(ba.obs, bb.obs, "step {k}");
        assert_eq!(ba.r, bb.r, "step {k}");
    }
    let before = a.phi_offset(2).unwrap();
    let mut s = a.env_state(2).unwrap();
    s.phi = before; // the drive at its zero
    a.set_env_state(2, &s).unwrap();
    assert_eq!(a.phi_offset(2).unwrap(), before);
    // beyond the drive's limit once the offset is taken off
    s.phi = before + Limits::default().phi_max + 1e-9;
    let e = a.set_env_state(2, &s).unwrap_err();
    assert!(
        matches!(&e, Error::InvalidState(m) if m.contains("offset")),
        "{e}"
    );
}

/// Every kernel gives the same bits with an offset and a spread, in both modes and under
/// domain randomisation, and so do the thread counts.
#[test]
fn every_kernel_and_thread_count_gives_the_same_bits_with_an_offset() {
    let mut spread = Params::from_array([0.0; 12]);
    spread.m1 = 0.1;
    spread.k1 = 0.2;
    for mode in [ActionMode::Velocity, ActionMode::Position] {
        let cfg = EnvConfig {
            action_mode: mode,
            phi_offset_spread: 0.03,
            domain_randomization: Some(spread),
            max_episode_steps: Some(77),
            reset_noise_scale: 0.6,
            ..offset_cfg(0.02)
        };
        let pattern = |i: usize, k: usize| {
            if (k / 25 + i) % 3 == 0 {
                1.3
            } else {
                action(i, k)
            }
        };
        assert_kernels_agree(cfg, 13, 5, 300, pattern, &format!("{mode:?}"));
    }
}

/// The options are checked and named: finite, within +-0.1 rad, a spread >= 0, and a
/// hinge that stays admissible over the drive's range widened by the offset.
#[test]
fn the_options_are_checked_and_named() {
    let field = |cfg: EnvConfig| match Batch::new(cfg, 1, 0) {
        Err(Error::InvalidParameter { field, .. }) => field,
        other => panic!("{other:?}"),
    };
    for bad in [f64::NAN, f64::INFINITY, 0.11, -0.2] {
        assert_eq!(field(offset_cfg(bad)), "phi_offset", "{bad}");
    }
    for bad in [f64::NAN, -0.01, 0.11] {
        let cfg = EnvConfig {
            phi_offset_spread: bad,
            ..EnvConfig::default()
        };
        assert_eq!(field(cfg), "phi_offset_spread", "{bad}");
    }
    // S1 = c1 cos(phi) + c2 vanishes at acos(-c2 / c1); a drive range just inside the
    // margin is admissible, the same range widened by an offset is not
    let p = Params::default();
    let margin = 0.05 * (p.c1 + p.c2);
    let edge = ((margin - p.c2) / p.c1).acos(); // S1 = margin there
    let limits = Limits {
        phi_max: edge - 0.01,
        ..Limits::default()
    };
    let fine = EnvConfig {
        limits,
        dt: 0.002,
        ..EnvConfig::default()
    };
    Batch::new(fine, 1, 0).unwrap();
    let e = Batch::new(
        EnvConfig {
            phi_offset: 0.02,
            ..fine
        },
        1,
        0,
    )
    .unwrap_err();
    assert!(
        matches!(&e, Error::InvalidParameter { field: "phi_offset", requirement, .. }
            if requirement.contains("true angle")),
        "{e}"
    );
}
