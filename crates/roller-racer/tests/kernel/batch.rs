//! The batch core: determinism, autoreset, rewards, state round trips and validation.

use roller_racer::{
    info, AutoReset, Batch, EnvConfig, EnvState, Error, Limits, Params, RewardAxis, PARAM_NAMES,
};

use crate::common::Bufs;

/// A deterministic, env- and time-dependent action pattern.
fn action(env: usize, k: usize) -> f32 {
    (((k as f32) * 0.13 + env as f32 * 0.7).sin() * 1.3).clamp(-1.0, 1.0)
}

/// Runs envs `first..first + n` (by global index) for `steps` steps and returns the
/// observation rows and rewards of every step, per env.
fn trajectory(
    cfg: EnvConfig,
    first: usize,
    n: usize,
    seed: u64,
    steps: usize,
    chunk: usize,
) -> Vec<(Vec<f32>, Vec<f64>)> {
    let mut b = Batch::new(cfg, n, seed + first as u64).unwrap();
    b.par_chunk = chunk;
    let mut bufs = Bufs::new(&b);
    bufs.reset(&mut b);
    let od = b.obs_dim();
    let mut out: Vec<(Vec<f32>, Vec<f64>)> = (0..n)
        .map(|i| (bufs.obs[i * od..(i + 1) * od].to_vec(), vec![]))
        .collect();
    for k in 0..steps {
        let a: Vec<f32> = (0..n).map(|i| action(first + i, k)).collect();
        bufs.step(&mut b, &a).unwrap();
        for (i, row) in out.iter_mut().enumerate() {
            row.0.extend_from_slice(&bufs.obs[i * od..(i + 1) * od]);
            row.1.push(bufs.r[i]);
        }
    }
    out
}

fn randomized_cfg() -> EnvConfig {
    let mut spread = Params::from_array([0.0; 12]);
    spread.m1 = 0.1;
    spread.c1 = 0.05;
    spread.k2 = 0.3;
    EnvConfig {
        max_episode_steps: Some(97),
        phase_clock: Some(1.0),
        domain_randomization: Some(spread),
        ..EnvConfig::default()
    }
}

#[test]
fn results_do_not_depend_on_batch_size_or_thread_count() {
    let cfg = randomized_cfg();
    let steps = 300;
    let reference = trajectory(cfg, 0, 64, 42, steps, 1 << 20);
    // called from outside any rayon pool: the caller and the helper threads share pieces
    assert_eq!(
        trajectory(cfg, 0, 64, 42, steps, 4),
        reference,
        "outside a pool"
    );
    assert_eq!(
        trajectory(cfg, 0, 1000, 42, 30, 16)[..64],
        reference[..64]
            .iter()
            .map(|(o, r)| (o[..31 * 8].to_vec(), r[..30].to_vec()))
            .collect::<Vec<_>>()[..],
        "1000 envs"
    );
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            // batch of 64 split into rayon tasks of 4 envs
            assert_eq!(
                trajectory(cfg, 0, 64, 42, steps, 4),
                reference,
                "64 envs, {threads} threads"
            );
            // batches of 7 covering the same envs
            for first in (0..64).step_by(7) {
                let n = 7.min(64 - first);
                let part = trajectory(cfg, first, n, 42, steps, 2);
                assert_eq!(
                    part[..],
                    reference[first..first + n],
                    "batch of 7 from {first}"
                );
            }
            // batches of one
            for i in [0, 13, 63] {
                let one = trajectory(cfg, i, 1, 42, steps, 1);
                assert_eq!(one[0], reference[i], "env {i} alone");
            }
        });
    }
    // different seeds differ
    assert_ne!(trajectory(cfg, 0, 2, 43, 10, 8)[0], reference[0]);
}

#[test]
fn next_step_autoreset_follows_gymnasium() {
    let cfg = EnvConfig {
        max_episode_steps: Some(5),
        ..EnvConfig::default()
    };
    let mut b = Batch::new(cfg, 2, 9).unwrap();
    // the same envs without autoreset, reset by hand: the oracle for the reset draws
    let mut manual = Batch::new(
        EnvConfig {
            autoreset: AutoReset::Disabled,
            ..cfg
        },
        2,
        9,
    )
    .unwrap();
    let (mut bufs, mut mb) = (Bufs::new(&b), Bufs::new(&manual));
    bufs.reset(&mut b);
    mb.reset(&mut manual);
    for k in 0..5 {
        bufs.step(&mut b, &[0.5f32, -0.5]).unwrap();
        mb.step(&mut manual, &[0.5f32, -0.5]).unwrap();
        assert_eq!(bufs.obs, mb.obs);
        assert_eq!(bufs.tr, vec![k == 4; 2], "step {k}");
        assert_eq!(bufs.te, vec![false; 2]);
    }
    // the step after the end resets: reward 0, flags false, the reset observation
    bufs.step(&mut b, &[1.0f32, 1.0]).unwrap();
    mb.reset(&mut manual);
    assert_eq!(bufs.obs, mb.obs);
    assert_eq!(bufs.r, vec![0.0; 2]);
    assert_eq!(bufs.tr, vec![false; 2]);
    assert_eq!(b.env_state(0).unwrap().steps, 0);
}

#[test]
fn same_step_autoreset_returns_the_reset_obs_and_keeps_the_last_one() {
    let cfg = EnvConfig {
        max_episode_steps: Some(3),
        autoreset: AutoReset::SameStep,
        ..EnvConfig::default()
    };
    let mut b = Batch::new(cfg, 3, 1).unwrap();
    let mut manual = Batch::new(
        EnvConfig {
            autoreset: AutoReset::Disabled,
            ..cfg
        },
        3,
        1,
    )
    .unwrap();
    let (mut bufs, mut mb) = (Bufs::new(&b), Bufs::new(&manual));
    bufs.reset(&mut b);
    mb.reset(&mut manual);
    for _ in 0..3 {
        bufs.step(&mut b, &[0.2f32, 0.4, 0.6]).unwrap();
        mb.step(&mut manual, &[0.2f32, 0.4, 0.6]).unwrap();
    }
    assert_eq!(bufs.tr, vec![true; 3]);
    assert_eq!(bufs.fin, mb.obs, "final_obs is the true last observation");
    assert_eq!(bufs.r, mb.r, "the ending step's reward is kept");
    mb.reset(&mut manual);
    assert_eq!(bufs.obs, mb.obs, "obs is the reset observation");
}

#[test]
fn reward_is_progress_along_the_axis_minus_control_cost() {
    for axis in [
        RewardAxis::Fixed,
        RewardAxis::MeanHeading,
        RewardAxis::StartHeading,
    ] {
        let cfg = EnvConfig {
            reward_axis: axis,
            ctrl_cost_weight: 0.01,
            ..EnvConfig::default()
        };
        let mut b = Batch::new(cfg, 1, 5).unwrap();
        let mut bufs = Bufs::new(&b);
        bufs.reset(&mut b);
        let psi0 = b.env_state(0).unwrap().psi; // the reset's heading, drawn with its noise
        assert!(psi0 != 0.0);
        for k in 0..200 {
            let before = b.env_state(0).unwrap();
            let a = action(0, k);
            bufs.step(&mut b, &[a]).unwrap();
            let after = b.env_state(0).unwrap();
            let progress = ((after.x - before.x) * before.axis_x
                + (after.y - before.y) * before.axis_y)
                / cfg.dt;
            let ctrl = 0.01 * (a as f64) * (a as f64);
            assert!((bufs.r[0] - (progress - ctrl)).abs() < 1e-12);
            assert!((bufs.inf[info::FORWARD] - progress).abs() < 1e-12);
            // a batch of one: field f of env 0 is at f
            assert!((bufs.inf[info::REWARD_CTRL] + ctrl).abs() < 1e-15);
            assert_eq!(bufs.inf[info::X], after.x);
            if axis == RewardAxis::MeanHeading {
                // the axis is the renormalised exponential average of the heading
                let w = 1.0 - (-cfg.dt / cfg.heading_tau).exp();
                let nx = before.axis_x + w * (after.psi.cos() - before.axis_x);
                let ny = before.axis_y + w * (after.psi.sin() - before.axis_y);
                let norm = nx.hypot(ny);
                assert!(
                    (after.axis_x - nx / norm).abs() < 1e-14
                        && (after.axis_y - ny / norm).abs() < 1e-14
                );
            } else if axis == RewardAxis::StartHeading {
                // the heading of the reset, wherever the vehicle turns since
                assert_eq!((after.axis_x, after.axis_y), (psi0.cos(), psi0.sin()));
                let turned = after.psi - psi0;
                let o = &bufs.obs;
                assert!((o[4] as f64 - turned.sin()).abs() < 1e-6);
                assert!((o[5] as f64 - turned.cos()).abs() < 1e-6);
            } else {
                assert_eq!((after.axis_x, after.axis_y), (1.0, 0.0));
            }
        }
    }
}

#[test]
fn observation_layout() {
    let cfg = EnvConfig {
        phase_clock: Some(0.8),
        ..EnvConfig::default()
    };
    let mut b = Batch::new(cfg, 1, 3).unwrap();
    let mut bufs = Bufs::new(&b);
    bufs.reset(&mut b);
    for k in 0..30 {
        bufs.step(&mut b, &[action(0, k)]).unwrap();
    }
    let s = b.env_state(0).unwrap();
    let m = *b.model(0).unwrap();
    let v1 = s.p + m.beta(s.phi) * s.u;
    let omega = -(v1 * s.phi.sin() + m.params.c2 * s.u) / (m.params.c1 * s.phi.cos() + m.params.c2);
    let rel = s.psi - s.axis_y.atan2(s.axis_x);
    let t = 30.0 * cfg.dt;
    let expect = [
        s.phi,
        s.u,
        v1,
        omega,
        rel.sin(),
        rel.cos(),
        (std::f64::consts::TAU * t / 0.8).sin(),
        (std::f64::consts::TAU * t / 0.8).cos(),
    ];
    for (o, e) in bufs.obs.iter().zip(expect) {
        assert!(
            (*o as f64 - e).abs() < 1e-6 * (1.0 + e.abs()),
            "{:?} vs {expect:?}",
            bufs.obs
        );
    }
}

#[test]
fn reset_is_at_rest_with_bounded_noise() {
    let cfg = EnvConfig {
        reset_noise_scale: 0.1,
        ..EnvConfig::default()
    };
    let mut b = Batch::new(cfg, 256, 0).unwrap();
    let mut bufs = Bufs::new(&b);
    bufs.reset(&mut b);
    let mut spread = 0.0f64;
    for i in 0..256 {
        let s = b.env_state(i).unwrap();
        assert_eq!((s.u, s.x, s.y, s.steps), (0.0, 0.0, 0.0, 0));
        for v in [s.phi, s.p, s.psi] {
            assert!(v.abs() <= 0.1);
            spread = spread.max(v.abs());
        }
    }
    assert!(spread > 0.09, "noise does not fill its range");
}

#[test]
fn bad_actions_are_refused_and_change_nothing() {
    let mut b = Batch::new(EnvConfig::default(), 3, 0).unwrap();
    let mut bufs = Bufs::new(&b);
    bufs.reset(&mut b);
    bufs.step(&mut b, &[0.3f32, 0.1, -0.2]).unwrap();
    let before = b.get_state();
    let obs_before = bufs.obs.clone();
    assert!(matches!(
        bufs.step(&mut b, &[0.3f32, f32::NAN, 0.0]),
        Err(Error::NonFiniteAction { index: 1, .. })
    ));
    assert!(matches!(
        bufs.step(&mut b, &[0.0f64, 0.0, f64::INFINITY]),
        Err(Error::NonFiniteAction { index: 2, .. })
    ));
    assert!(matches!(
        bufs.step(&mut b, &[0.0f32, 0.0]),
        Err(Error::ShapeMismatch {
            what: "actions",
            got: 2,
            expected: 3
        })
    ));
    assert_eq!(b.get_state(), before);
    assert_eq!(bufs.obs, obs_before);
}

#[test]
fn a_non_finite_state_ends_the_episode_and_keeps_the_last_finite_state() {
    let cfg = EnvConfig {
        autoreset: AutoReset::Disabled,
        ..EnvConfig::default()
    };
    let mut b = Batch::new(cfg, 2, 0).unwrap();
    let mut bufs = Bufs::new(&b);
    bufs.reset(&mut b);
    // the largest momentum a state may hold is float32's largest value; a state beyond it
    // is refused, and one step from here leaves the range
    let too_big = EnvState {
        p: 1e308,
        phi: 0.1,
        u: 0.0,
        psi: 0.0,
        x: 0.0,
        y: 0.0,
        axis_x: 1.0,
        axis_y: 0.0,
        steps: 0,
        needs_reset: false,
    };
    assert!(matches!(
        b.set_env_state(0, &too_big),
        Err(Error::InvalidState(_))
    ));
    let huge = EnvState { p: 3e38, ..too_big };
    b.set_env_state(0, &huge).unwrap();
    bufs.step(&mut b, &[0.0f32, 0.0]).unwrap();
    assert_eq!(bufs.te, vec![true, false]);
    // field-major: field f of env i at f * n + i
    assert_eq!(bufs.inf[info::FAILURE * 2], 1.0);
    assert_eq!(bufs.inf[info::FAILURE * 2 + 1], 0.0);
    assert_eq!(bufs.inf[info::FORWARD * 2], 0.0);
    assert_eq!(bufs.r[0], 0.0);
    let s = b.env_state(0).unwrap();
    assert_eq!((s.p, s.phi, s.x), (huge.p, huge.phi, huge.x));
}

#[test]
fn state_round_trips_exactly_and_continues_identically() {
    let cfg = randomized_cfg();
    let mut a = Batch::new(cfg, 5, 77).unwrap();
    let mut bufs = Bufs::new(&a);
    bufs.reset(&mut a);
    for k in 0..150 {
        let acts: Vec<f32> = (0..5).map(|i| action(i, k)).collect();
        bufs.step(&mut a, &acts).unwrap();
    }
    let saved = a.get_state();
    let mut b = Batch::new(cfg, 5, 0).unwrap();
    b.set_state(&saved).unwrap();
    assert_eq!(b.get_state(), saved);
    let mut bb = Bufs::new(&b);
    for k in 150..400 {
        let acts: Vec<f32> = (0..5).map(|i| action(i, k)).collect();
        bufs.step(&mut a, &acts).unwrap();
        bb.step(&mut b, &acts).unwrap();
        assert_eq!(bufs.obs, bb.obs, "step {k}");
        assert_eq!(bufs.r, bb.r);
    }
}

#[test]
fn foreign_or_corrupted_states_are_refused_and_change_nothing() {
    let cfg = EnvConfig::default();
    let mut a = Batch::new(cfg, 2, 1).unwrap();
    let mut bufs = Bufs::new(&a);
    bufs.reset(&mut a);
    let good = a.get_state();
    let mut b = Batch::new(cfg, 2, 2).unwrap();
    let mut bb = Bufs::new(&b);
    bb.reset(&mut b);
    let before = b.get_state();
    let mut flipped = good.clone();
    flipped[40] ^= 0x10;
    let other_cfg = Batch::new(EnvConfig { dt: 0.01, ..cfg }, 2, 1)
        .unwrap()
        .get_state();
    let other_n = Batch::new(cfg, 3, 1).unwrap().get_state();
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (vec![], "bad magic"),
        (
            b"nonsense bytes that are long enough to pass the first check".to_vec(),
            "bad magic",
        ),
        (good[..good.len() - 3].to_vec(), "checksum"),
        (flipped, "checksum"),
        (other_cfg, "different configuration"),
        (other_n, "holds 3 envs"),
    ];
    for (bytes, why) in cases {
        match b.set_state(&bytes) {
            Err(Error::InvalidState(m)) => assert!(m.contains(why), "{m:?} should mention {why:?}"),
            other => panic!("expected InvalidState({why}), got {other:?}"),
        }
        assert_eq!(b.get_state(), before);
    }
    // out-of-range values are refused even with a valid checksum
    let bad = EnvState {
        phi: 0.9,
        ..a.env_state(0).unwrap()
    };
    assert!(
        matches!(b.set_env_state(0, &bad), Err(Error::InvalidState(m)) if m.contains("phi_max"))
    );
    let bad = EnvState {
        u: 11.0,
        ..a.env_state(0).unwrap()
    };
    assert!(
        matches!(b.set_env_state(0, &bad), Err(Error::InvalidState(m)) if m.contains("phid_max"))
    );
    let bad = EnvState {
        x: f64::NAN,
        ..a.env_state(0).unwrap()
    };
    assert!(b.set_env_state(0, &bad).is_err());
    assert_eq!(b.get_state(), before);
}

fn field_of(e: Error) -> &'static str {
    match e {
        Error::InvalidParameter { field, .. } | Error::InvalidOption { field, .. } => field,
        other => panic!("not a parameter error: {other:?}"),
    }
}

#[test]
fn every_parameter_is_validated_and_named() {
    for (k, name) in PARAM_NAMES.iter().enumerate() {
        let mut v = Params::default().to_array();
        // NaN is refused everywhere
        v[k] = f64::NAN;
        let cfg = EnvConfig {
            params: Params::from_array(v),
            ..EnvConfig::default()
        };
        assert_eq!(field_of(Batch::new(cfg, 1, 0).unwrap_err()), *name);
        v[k] = f64::INFINITY;
        let cfg = EnvConfig {
            params: Params::from_array(v),
            ..EnvConfig::default()
        };
        assert_eq!(field_of(Batch::new(cfg, 1, 0).unwrap_err()), *name);
        // a negative value is refused for every size and friction; a1, a2 are signed offsets
        v[k] = -0.01;
        let cfg = EnvConfig {
            params: Params::from_array(v),
            ..EnvConfig::default()
        };
        match *name {
            "a1" | "a2" => assert!(Batch::new(cfg, 1, 0).is_ok()),
            _ => assert_eq!(field_of(Batch::new(cfg, 1, 0).unwrap_err()), *name),
        }
        // zero is refused for sizes, allowed for friction and offsets
        v[k] = 0.0;
        let cfg = EnvConfig {
            params: Params::from_array(v),
            ..EnvConfig::default()
        };
        match *name {
            "a1" | "a2" | "k1" | "k2" => assert!(Batch::new(cfg, 1, 0).is_ok(), "{name} = 0"),
            _ => assert_eq!(field_of(Batch::new(cfg, 1, 0).unwrap_err()), *name),
        }
    }
}

#[test]
fn limits_and_options_are_validated_and_named() {
    let d = EnvConfig::default();
    let lim = |phi_max, phid_max, phidd_max| EnvConfig {
        limits: Limits {
            phi_max,
            phid_max,
            phidd_max,
        },
        ..d
    };
    let cases: Vec<(EnvConfig, &str)> = vec![
        (lim(0.0, 10.0, 120.0), "phi_max"),
        (lim(-0.5, 10.0, 120.0), "phi_max"),
        (lim(f64::NAN, 10.0, 120.0), "phi_max"),
        // S1 = 0.19 cos(1.8) + 0.05 = 0.0069 < 5% of c1 + c2: too close to the singularity
        (lim(1.8, 10.0, 120.0), "phi_max"),
        (lim(2.0, 10.0, 120.0), "phi_max"),
        (lim(0.8, 0.0, 120.0), "phid_max"),
        (lim(0.8, f64::INFINITY, 120.0), "phid_max"),
        (lim(0.8, 10.0, -1.0), "phidd_max"),
        (EnvConfig { dt: 0.0, ..d }, "dt"),
        (EnvConfig { dt: -0.02, ..d }, "dt"),
        (EnvConfig { dt: f64::NAN, ..d }, "dt"),
        (EnvConfig { substeps: 0, ..d }, "substeps"),
        (
            EnvConfig {
                heading_tau: 0.0,
                ..d
            },
            "heading_tau",
        ),
        (
            EnvConfig {
                ctrl_cost_weight: -1.0,
                ..d
            },
            "ctrl_cost_weight",
        ),
        (
            EnvConfig {
                reset_noise_scale: f64::NAN,
                ..d
            },
            "reset_noise_scale",
        ),
        (
            EnvConfig {
                phase_clock: Some(0.0),
                ..d
            },
            "phase_clock",
        ),
        (
            EnvConfig {
                max_episode_steps: Some(0),
                ..d
            },
            "max_episode_steps",
        ),
        (
            EnvConfig {
                domain_randomization: Some(Params::from_array([1.0; 12])),
                ..d
            },
            "domain_randomization",
        ),
    ];
    for (cfg, name) in cases {
        let e = Batch::new(cfg, 1, 0).unwrap_err();
        assert!(e.to_string().contains(name), "{e}");
        assert_eq!(field_of(e), name);
    }
    // phi_max = 1.7: S1 = 0.0262 > 0.012 is still admissible
    assert!(Batch::new(lim(1.7, 10.0, 120.0), 1, 0).is_ok());
    assert_eq!(field_of(Batch::new(d, 0, 0).unwrap_err()), "num_envs");
    assert_eq!(
        field_of("fast".parse::<roller_racer::Dynamics>().unwrap_err()),
        "dynamics"
    );
    assert_eq!(
        field_of("torque".parse::<roller_racer::ActionMode>().unwrap_err()),
        "action_mode"
    );
    assert_eq!(
        field_of("north".parse::<RewardAxis>().unwrap_err()),
        "reward_axis"
    );
    assert_eq!(
        field_of("sometimes".parse::<AutoReset>().unwrap_err()),
        "autoreset_mode"
    );
}

#[test]
fn index_and_buffer_errors() {
    let mut b = Batch::new(EnvConfig::default(), 2, 0).unwrap();
    assert!(matches!(
        b.env_state(2),
        Err(Error::IndexOutOfRange {
            index: 2,
            num_envs: 2
        })
    ));
    assert!(b.seed_env(5, 1).is_err());
    let mut obs = vec![0f32; 3];
    let mut inf = vec![0.0; 2 * info::DIM];
    assert!(matches!(
        b.reset(None, &mut obs, &mut inf),
        Err(Error::ShapeMismatch { what: "obs", .. })
    ));
    let mut obs = vec![0f32; 12];
    assert!(matches!(
        b.reset(Some(&[true]), &mut obs, &mut inf),
        Err(Error::ShapeMismatch { what: "mask", .. })
    ));
}

/// Steps `b` with `actions(k)` for `steps` steps and returns every output of every step,
/// as bits, and the state bytes every 50 steps.
fn record(b: &mut Batch, steps: usize, actions: impl Fn(usize, usize) -> f64) -> Vec<Vec<u64>> {
    let n = b.num_envs();
    let mut bufs = Bufs::new(b);
    bufs.reset(b);
    let mut out = vec![];
    for k in 0..steps {
        let a: Vec<f64> = (0..n).map(|i| actions(i, k)).collect();
        bufs.step(b, &a).unwrap();
        let mut row: Vec<u64> = bufs.obs.iter().map(|v| v.to_bits() as u64).collect();
        row.extend(bufs.r.iter().map(|v| v.to_bits()));
        row.extend(bufs.inf.iter().map(|v| v.to_bits()));
        row.extend(bufs.te.iter().chain(&bufs.tr).map(|&f| f as u64));
        row.extend(bufs.fin.iter().map(|v| v.to_bits() as u64));
        if k % 50 == 49 {
            row.extend(b.get_state().iter().map(|&x| x as u64));
        }
        out.push(row);
    }
    out
}

#[test]
fn every_kernel_gives_the_same_bits() {
    use roller_racer::{ActionMode, Dynamics, Kernel};
    let position = EnvConfig {
        action_mode: ActionMode::Position,
        dynamics: Dynamics::Printed,
        reward_axis: RewardAxis::Fixed,
        max_episode_steps: Some(150),
        reset_noise_scale: 0.5,
        ..EnvConfig::default()
    };
    let same_step = EnvConfig {
        autoreset: AutoReset::SameStep,
        ..randomized_cfg()
    };
    // the score's bookkeeping (NaN before score_from, bound and score rows after)
    let scored = EnvConfig {
        score_from: Some(1.0),
        max_episode_steps: Some(150),
        ..EnvConfig::default()
    };
    // a bang-bang pattern that holds the joint at its limits (the braking branch), and a
    // smooth one; 13 envs: three groups of lanes and a remainder of one
    let bang = |i: usize, k: usize| if (k / 20 + i) % 2 == 0 { 1.4 } else { -0.9 };
    let smooth = |i: usize, k: usize| action(i, k) as f64;
    for (name, cfg) in [
        ("default", EnvConfig::default()),
        ("position/printed", position),
        ("randomized/same_step", same_step),
        ("scored", scored),
    ] {
        for (pattern, f) in [
            ("bang", &bang as &dyn Fn(usize, usize) -> f64),
            ("smooth", &smooth),
        ] {
            let run = |kernel: Kernel| {
                let mut b = Batch::new(cfg, 13, 5).unwrap();
                b.kernel = kernel;
                b.par_chunk = 1 << 20;
                record(&mut b, 400, f)
            };
            let reference = run(Kernel::Scalar);
            for kernel in [Kernel::Portable, Kernel::Avx2, Kernel::Auto] {
                let got = run(kernel);
                for (k, (g, r)) in got.iter().zip(&reference).enumerate() {
                    assert!(g == r, "{name}, {pattern}: {kernel:?} differs at step {k}");
                }
            }
        }
    }
}

#[test]
fn carried_sines_and_cosines_stay_those_of_the_angles() {
    // 50 000 steps (200 000 substeps) of one episode, the joint swinging from limit to limit
    let cfg = EnvConfig {
        max_episode_steps: None,
        ..EnvConfig::default()
    };
    let mut b = Batch::new(cfg, 4, 1).unwrap();
    let mut bufs = Bufs::new(&b);
    bufs.reset(&mut b);
    let (mut worst, mut max_psi) = (0.0f64, 0.0f64);
    for k in 0..50_000 {
        let a: Vec<f32> = (0..4)
            .map(|i| {
                if (k / (20 + 7 * i)) % 2 == 0 {
                    1.0
                } else {
                    -0.8
                }
            })
            .collect();
        bufs.step(&mut b, &a).unwrap();
        if k % 1000 == 999 {
            for i in 0..4 {
                let s = b.env_state(i).unwrap();
                let t = b.carried_trig(i).unwrap();
                let (sphi, cphi) = s.phi.sin_cos();
                let (spsi, cpsi) = s.psi.sin_cos();
                max_psi = max_psi.max(s.psi.abs());
                for e in [t.sphi - sphi, t.cphi - cphi, t.spsi - spsi, t.cpsi - cpsi] {
                    worst = worst.max(e.abs());
                }
            }
        }
    }
    eprintln!("largest deviation from the library over 200 000 substeps: {worst:e}");
    // Each substep rounds psi's sum by half an ulp of |psi| and the rotations by a few ulps
    // of 1: at most this much in 200 000 substeps (the racer circles, |psi| grows).
    let bound = 200_000.0 * (0.5 * max_psi + 4.0) * f64::EPSILON;
    eprintln!("max |psi| {max_psi}, bound {bound:e}");
    assert!(worst < bound, "{worst} >= {bound}");
}

#[test]
fn sizes_that_cannot_be_allocated_and_counts_that_would_hang_are_refused() {
    let d = EnvConfig::default();
    for n in [1usize << 40, 1 << 50, 1 << 60, usize::MAX / 2, usize::MAX] {
        match Batch::new(d, n, 0) {
            Err(Error::TooLarge { what, count }) => assert_eq!((what, count), ("num_envs", n)),
            other => panic!("{n} envs: {:?}", other.map(|b| b.num_envs())),
        }
    }
    for substeps in [10_001, 1 << 20, u32::MAX] {
        let cfg = EnvConfig { substeps, ..d };
        assert_eq!(field_of(Batch::new(cfg, 1, 0).unwrap_err()), "substeps");
    }
    let b = Batch::new(d, 8, 0).unwrap();
    for steps in [0, 1 << 31, usize::MAX] {
        assert_eq!(field_of(b.bench(steps, 1).unwrap_err()), "steps");
    }
}

#[test]
fn stiff_friction_beyond_rk4s_stability_is_refused_and_runs_with_the_substeps_it_asks_for() {
    // k2 = 1200 kg/s: RK4 at the default step (0.005 s) would diverge within a few steps
    let params = Params {
        k2: 1200.0,
        ..Default::default()
    };
    let cfg = EnvConfig {
        params,
        autoreset: AutoReset::Disabled,
        max_episode_steps: None,
        ..EnvConfig::default()
    };
    let h_max = roller_racer::largest_stable_step(
        &roller_racer::Model::new(&params, cfg.dynamics).unwrap(),
        &cfg.limits,
    );
    let need = (cfg.dt / h_max).ceil() as u32;
    let e = Batch::new(cfg, 4, 0).unwrap_err().to_string();
    assert!(
        e.contains("invalid dt = 0.02") && e.contains(&format!("substeps to >= {need}")),
        "{e}"
    );
    // with those substeps the same vehicle steps with finite, decaying speeds
    let cfg = EnvConfig {
        substeps: need,
        ..cfg
    };
    let mut b = Batch::new(cfg, 4, 0).unwrap();
    let mut bufs = Bufs::new(&b);
    bufs.reset(&mut b);
    for k in 0..200 {
        let a = if k % 10 < 5 { 1.0f32 } else { -1.0 };
        bufs.step(&mut b, &[a; 4]).unwrap();
        assert!(
            bufs.obs.iter().all(|v| v.is_finite() && v.abs() < 1e3),
            "step {k}"
        );
        assert!(
            bufs.te.iter().all(|&t| !t),
            "step {k}: no numerical failure"
        );
    }
    // one substep fewer is refused (the bound is tight to the substep)
    let fewer = EnvConfig {
        substeps: need - 1,
        ..EnvConfig {
            params,
            ..EnvConfig::default()
        }
    };
    assert!(Batch::new(fewer, 4, 0).is_err());
}

#[test]
fn a_step_whose_outputs_leave_float32_is_a_numerical_failure() {
    // a control cost so large that the reward leaves float32 at the first full command;
    // every output is then either finite in float32 or the step is a failure that keeps the
    // last state
    let cfg = EnvConfig {
        ctrl_cost_weight: 1e300,
        autoreset: AutoReset::Disabled,
        max_episode_steps: None,
        ..EnvConfig::default()
    };
    let mut b = Batch::new(cfg, 4, 0).unwrap();
    let mut bufs = Bufs::new(&b);
    bufs.reset(&mut b);
    let mut failures = 0;
    for k in 0..40 {
        let a = if k % 10 < 5 { 1.0f32 } else { -1.0 };
        bufs.step(&mut b, &[a; 4]).unwrap();
        for i in 0..4 {
            let finite = bufs.obs[i * b.obs_dim()..(i + 1) * b.obs_dim()]
                .iter()
                .all(|v| v.is_finite())
                && (bufs.r[i] as f32).is_finite();
            assert!(
                finite,
                "step {k}, env {i}: the observation must stay finite"
            );
            failures += bufs.te[i] as usize;
            assert_eq!(bufs.te[i], bufs.inf[info::FAILURE * 4 + i] == 1.0);
        }
    }
    assert!(
        failures > 0,
        "this configuration diverges: the failure must be reported"
    );
}

/// A batch of `n` envs under `cfg`, reset with `seed`.
fn reset_batch(cfg: EnvConfig, n: usize, seed: u64) -> (Batch, Bufs) {
    let mut b = Batch::new(cfg, n, seed).unwrap();
    let mut bufs = Bufs::new(&b);
    bufs.reset(&mut b);
    (b, bufs)
}

fn best_stroke(params: &Params) -> f64 {
    let m = roller_racer::Model::new(params, roller_racer::Dynamics::Derived).unwrap();
    roller_racer::stroke::optimal_stroke(&m, &Limits::default(), 0.0)
        .unwrap()
        .speed
}

#[test]
fn slow_vehicles_are_drawn_again_and_the_others_keep_their_first_draw() {
    // +-30%: about one vehicle in six has no forward stroke at 0.5 m/s
    let spread = Params::from_array([0.3; 12]);
    let plain = EnvConfig {
        domain_randomization: Some(spread),
        ..EnvConfig::default()
    };
    let kept = EnvConfig {
        min_bound: Some(0.5),
        ..plain
    };
    let n = 24;
    let (first, _) = reset_batch(plain, n, 7);
    let (b, bufs) = reset_batch(kept, n, 7);
    // the draws are shared between threads; on one thread they are the same
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let (again, again_bufs) = one.install(|| reset_batch(kept, n, 7));
    assert_eq!(again_bufs.obs, bufs.obs);
    let mut redrawn = 0;
    for i in 0..n {
        let p0 = first.model(i).unwrap().params;
        let p = b.model(i).unwrap().params;
        // the bound the info reports is the closed form of the vehicle it runs
        let bound = bufs.inf[info::BOUND * n + i];
        assert_eq!(bound, best_stroke(&p), "env {i}");
        assert!(bound >= 0.5, "env {i}: {bound}");
        if best_stroke(&p0) >= 0.5 {
            assert_eq!(p, p0, "env {i} had a forward stroke and was drawn again");
        } else {
            assert_ne!(p, p0, "env {i}");
            redrawn += 1;
        }
        // deterministic from the seed, whatever the threads
        assert_eq!(again.model(i).unwrap().params, p, "env {i}");
        assert_eq!(again_bufs.inf[info::BOUND * n + i], bound, "env {i}");
    }
    assert!(
        redrawn >= 1,
        "no slow vehicle among {n}: the test checks nothing"
    );
}

#[test]
fn the_score_is_the_progress_along_the_mean_heading_over_the_bound() {
    let n = 3;
    let cfg = EnvConfig {
        score_from: Some(0.4), // 20 steps
        max_episode_steps: Some(150),
        domain_randomization: Some(Params::from_array([0.05; 12])),
        ..EnvConfig::default()
    };
    let (mut b, mut bufs) = reset_batch(cfg, n, 3);
    for i in 0..n {
        assert!(bufs.inf[info::SCORE * n + i].is_nan());
    }
    let bounds: Vec<f64> = (0..n)
        .map(|i| best_stroke(&b.model(i).unwrap().params))
        .collect();
    // an independent tally of the same measure from the state after every step
    let mut start = vec![(0.0, 0.0); n];
    let mut psi_sum = vec![0.0; n];
    for k in 1..=150usize {
        let a: Vec<f32> = (0..n)
            .map(|i| if (k / 9 + i) % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        bufs.step(&mut b, &a).unwrap();
        for i in 0..n {
            let s = b.env_state(i).unwrap();
            let got = bufs.inf[info::SCORE * n + i];
            assert_eq!(bufs.inf[info::BOUND * n + i], bounds[i]);
            if k < 20 {
                assert!(got.is_nan(), "step {k}");
                continue;
            }
            if k == 20 {
                start[i] = (s.x, s.y);
                assert!(got.is_nan());
                continue;
            }
            psi_sum[i] += s.psi;
            let m = (k - 20) as f64;
            let h = psi_sum[i] / m;
            let d = (s.x - start[i].0) * h.cos() + (s.y - start[i].1) * h.sin();
            let want = d / (m * 0.02) / bounds[i];
            assert!(
                (got - want).abs() <= 1e-12 * want.abs().max(1.0),
                "env {i} step {k}: {got} vs {want}"
            );
        }
    }
    assert!(bufs.tr.iter().all(|&t| t), "the episode ends at 150 steps");
}

#[test]
fn score_options_are_checked() {
    let bad = [
        (
            EnvConfig {
                score_from: Some(0.03),
                ..EnvConfig::default()
            },
            "score_from",
        ),
        (
            EnvConfig {
                score_from: Some(-0.02),
                ..EnvConfig::default()
            },
            "score_from",
        ),
        (
            EnvConfig {
                min_bound: Some(f64::NAN),
                ..EnvConfig::default()
            },
            "min_bound",
        ),
        (
            // above Table II's own bound (2.4758 m/s)
            EnvConfig {
                min_bound: Some(2.5),
                ..EnvConfig::default()
            },
            "min_bound",
        ),
    ];
    for (cfg, field) in bad {
        match Batch::new(cfg, 1, 0) {
            Err(Error::InvalidParameter { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {other:?}"),
        }
    }
    // an episode that ends before score_from is never scored, and is no error: training
    // episodes may be shorter than the task's
    let short = EnvConfig {
        score_from: Some(0.5),
        max_episode_steps: Some(20),
        ..EnvConfig::default()
    };
    let (mut b, mut bufs) = reset_batch(short, 1, 0);
    for _ in 0..60 {
        bufs.step(&mut b, &[1.0f32]).unwrap();
        assert!(bufs.inf[info::SCORE].is_nan());
        assert_eq!(bufs.inf[info::BOUND], best_stroke(&Params::default()));
    }
}
