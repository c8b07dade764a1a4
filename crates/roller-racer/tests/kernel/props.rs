//! Property tests of the kernel: random configurations, action sequences (finite and not)
//! and corrupted states never panic, and the invariants hold after every step.

use proptest::prelude::*;
use roller_racer::{
    info, ActionMode, AutoReset, Batch, Dynamics, EnvConfig, Limits, Params, RewardAxis, StepOutput,
};

fn config() -> impl Strategy<Value = EnvConfig> {
    (
        prop::collection::vec(0.5f64..1.5, 12),
        0.2f64..1.2,
        1.0f64..20.0,
        10.0f64..500.0,
        0.002f64..0.05,
        1u32..8,
        any::<bool>(),
        0u8..3,
        any::<bool>(),
        prop::option::of(0.2f64..3.0),
        prop::option::of(1u64..50),
    )
        .prop_map(
            |(
                scale,
                phi_max,
                phid_max,
                phidd_max,
                dt,
                substeps,
                pos,
                axis,
                printed,
                clock,
                max_steps,
            )| {
                let base = Params::default().to_array();
                let mut v = [0.0; 12];
                for i in 0..12 {
                    v[i] = base[i] * scale[i];
                }
                EnvConfig {
                    params: Params::from_array(v),
                    limits: Limits {
                        phi_max,
                        phid_max,
                        phidd_max,
                    },
                    dynamics: if printed {
                        Dynamics::Printed
                    } else {
                        Dynamics::Derived
                    },
                    dt,
                    substeps,
                    action_mode: if pos {
                        ActionMode::Position
                    } else {
                        ActionMode::Velocity
                    },
                    reward_axis: [
                        RewardAxis::Fixed,
                        RewardAxis::MeanHeading,
                        RewardAxis::StartHeading,
                    ][axis as usize],
                    phase_clock: clock,
                    max_episode_steps: max_steps,
                    autoreset: AutoReset::SameStep,
                    ..EnvConfig::default()
                }
            },
        )
}

fn action() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -2.0f64..2.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(96))]
    #[test]
    fn random_configs_and_actions_keep_the_invariants(
        cfg in config(),
        acts in prop::collection::vec(prop::collection::vec(action(), 3), 1..120),
        seed in any::<u64>(),
    ) {
        // some random configurations are invalid (S1 too close to 0): they must be refused
        let Ok(mut b) = Batch::new(cfg, 3, seed) else {
            prop_assert!(cfg.limits.validate(&cfg.params).is_err());
            return Ok(());
        };
        let od = b.obs_dim();
        let (mut obs, mut inf, mut fin) = (vec![0f32; 3 * od], vec![0.0; 3 * info::DIM], vec![0f32; 3 * od]);
        let (mut r, mut te, mut tr) = (vec![0.0; 3], vec![false; 3], vec![false; 3]);
        b.reset(None, &mut obs, &mut inf).unwrap();
        for a in &acts {
            let before = b.get_state();
            let out = StepOutput { obs: &mut obs, reward: &mut r, terminated: &mut te, truncated: &mut tr, info: &mut inf, final_obs: Some(&mut fin) };
            match b.step(a, out) {
                Ok(()) => prop_assert!(a.iter().all(|x| x.is_finite())),
                Err(_) => {
                    prop_assert!(a.iter().any(|x| !x.is_finite()));
                    prop_assert_eq!(b.get_state(), before);
                }
            }
            for i in 0..3 {
                let s = b.env_state(i).unwrap();
                prop_assert!(s.phi.abs() <= cfg.limits.phi_max);
                prop_assert!(s.u.abs() <= cfg.limits.phid_max);
                prop_assert!([s.p, s.psi, s.x, s.y].iter().all(|v| v.is_finite()));
                prop_assert!((s.axis_x.hypot(s.axis_y) - 1.0).abs() < 1e-9);
            }
            prop_assert!(obs.iter().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn corrupted_states_are_refused_without_panic(flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6), cut in any::<prop::sample::Index>()) {
        let mut b = Batch::new(EnvConfig::default(), 2, 3).unwrap();
        let good = b.get_state();
        let mut bad = good.clone();
        for (i, x) in &flips {
            let k = i.index(bad.len());
            bad[k] ^= x | 1;
        }
        prop_assert!(b.set_state(&bad).is_err());
        let short = &good[..cut.index(good.len())];
        prop_assert!(b.set_state(short).is_err());
        prop_assert_eq!(b.get_state(), good);
    }
}
