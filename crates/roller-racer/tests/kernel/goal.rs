//! The goal-reaching task (`goal_reward`): the goals drawn, the rewards, the end of an
//! episode on reaching the goal and its time score, against computations of the test's own
//! (in the world frame, with `hypot`, where the kernel works in the start frame).

use roller_racer::stroke::optimal_stroke;
use roller_racer::{
    info, AutoReset, Batch, EnvConfig, EnvState, Error, GoalReward, Model, RewardAxis,
};

use crate::common::{assert_kernels_agree, Bufs};

fn goal_cfg(reward: GoalReward) -> EnvConfig {
    EnvConfig {
        goal_reward: reward,
        reward_axis: RewardAxis::StartHeading,
        ..EnvConfig::default()
    }
}

/// Field `f` of env i in a field-major info buffer of n envs.
fn at(inf: &[f64], n: usize, f: usize, i: usize) -> f64 {
    inf[f * n + i]
}

/// The bound of the configured vehicle, the time score's yardstick.
fn nominal_bound(cfg: &EnvConfig) -> f64 {
    let model = Model::new(&cfg.params, cfg.dynamics).unwrap();
    optimal_stroke(&model, &cfg.limits, 0.0).unwrap().speed
}

#[test]
fn without_a_goal_the_info_has_no_goal_rows() {
    let b = Batch::new(EnvConfig::default(), 3, 0).unwrap();
    assert_eq!(b.info_dim(), info::DIM);
    let b = Batch::new(goal_cfg(GoalReward::Dense), 3, 0).unwrap();
    assert_eq!(b.info_dim(), info::ALL);
    assert_eq!(info::GOAL_NAMES.len(), info::ALL - info::DIM);
}

#[test]
fn goals_are_drawn_at_the_configured_distances_in_every_direction() {
    let cfg = goal_cfg(GoalReward::Dense);
    let n = 4000;
    let mut b = Batch::new(cfg, n, 11).unwrap();
    let mut bufs = Bufs::new(&b);
    bufs.reset(&mut b);
    let inf = &bufs.inf;
    let (mut sum, mut sectors) = (0.0, [0usize; 8]);
    for i in 0..n {
        let (gx, gy) = (at(inf, n, info::GOAL_X, i), at(inf, n, info::GOAL_Y, i));
        let d0 = gx.hypot(gy); // P starts at the origin
        assert!((5.0..=20.0).contains(&d0), "env {i}: {d0}");
        assert!((at(inf, n, info::DISTANCE, i) - d0).abs() <= 1e-12 * d0);
        sum += d0;
        // the bearing from platform 1's heading at the reset
        let psi0 = b.env_state(i).unwrap().psi;
        let bearing = (gy.atan2(gx) - psi0).rem_euclid(std::f64::consts::TAU);
        sectors[(bearing / std::f64::consts::TAU * 8.0) as usize % 8] += 1;
        // the desired goal is the goal in the start frame, the achieved one P there (0)
        let (s, c) = psi0.sin_cos();
        let (dx, dy) = (gx * c + gy * s, gy * c - gx * s);
        assert!((at(inf, n, info::DESIRED_X, i) - dx).abs() <= 1e-12 * d0);
        assert!((at(inf, n, info::DESIRED_Y, i) - dy).abs() <= 1e-12 * d0);
        assert_eq!(at(inf, n, info::ACHIEVED_X, i), 0.0);
        assert_eq!(at(inf, n, info::ACHIEVED_Y, i), 0.0);
        assert_eq!(at(inf, n, info::SUCCESS, i), 0.0);
        assert!(at(inf, n, info::TIME_SCORE, i).is_nan());
    }
    // uniform in distance: mean 12.5 m, its standard error 4.33 / sqrt(4000) = 0.07 m
    let mean = sum / n as f64;
    assert!((mean - 12.5).abs() < 0.35, "{mean}");
    // uniform in bearing: 500 per sector, standard deviation 21
    for (k, c) in sectors.iter().enumerate() {
        assert!((400..=600).contains(c), "sector {k}: {c}");
    }
}

/// Steps a goal batch with a swinging action and checks each step's reward against the
/// progress toward the goal computed in the world frame.
fn check_rewards(reward: GoalReward) {
    let cfg = goal_cfg(reward);
    let n = 16;
    let mut b = Batch::new(cfg, n, 5).unwrap();
    let mut bufs = Bufs::new(&b);
    bufs.reset(&mut b);
    let goal: Vec<(f64, f64)> = (0..n)
        .map(|i| {
            let f = |r| at(&bufs.inf, n, r, i);
            (f(info::GOAL_X), f(info::GOAL_Y))
        })
        .collect();
    let mut before: Vec<(f64, f64)> = (0..n)
        .map(|i| (at(&bufs.inf, n, info::X, i), at(&bufs.inf, n, info::Y, i)))
        .collect();
    for k in 0..400 {
        let a: Vec<f64> = (0..n).map(|i| (0.3 * k as f64 + i as f64).sin()).collect();
        bufs.run(&mut b, &a);
        for i in 0..n {
            let f = |r| at(&bufs.inf, n, r, i);
            let (gx, gy) = goal[i];
            let (x, y) = (f(info::X), f(info::Y));
            let d = (gx - x).hypot(gy - y);
            let d_before = (gx - before[i].0).hypot(gy - before[i].1);
            let ctrl = -cfg.ctrl_cost_weight * a[i].clamp(-1.0, 1.0).powi(2);
            assert!((f(info::REWARD_CTRL) - ctrl).abs() <= 1e-15);
            assert!(!bufs.te[i] && d > cfg.goal_radius, "no goal this near");
            let expected = match reward {
                GoalReward::Dense => (d_before - d) / cfg.dt + ctrl,
                _ => -1.0, // no control cost
            };
            assert!(
                (bufs.r[i] - expected).abs() <= 1e-9,
                "step {k}, env {i}: {} against {expected}",
                bufs.r[i]
            );
            assert!((f(info::DISTANCE) - d).abs() <= 1e-12 * d);
            assert_eq!((f(info::GOAL_X), f(info::GOAL_Y)), (gx, gy));
            assert_eq!(f(info::SUCCESS), 0.0);
            assert!(f(info::TIME_SCORE).is_nan());
            // the achieved goal is P in the start frame: at P's distance from the origin,
            // and the step's start is the last step's end
            let r = f(info::ACHIEVED_X).hypot(f(info::ACHIEVED_Y));
            assert!((r - x.hypot(y)).abs() <= 1e-12 * (1.0 + r));
            // the step's start in the start frame is where it was in the world: at the
            // distance from the goal the world gives
            let db = (f(info::DESIRED_X) - f(info::BEFORE_X))
                .hypot(f(info::DESIRED_Y) - f(info::BEFORE_Y));
            assert!((db - d_before).abs() <= 1e-12 * d_before);
            before[i] = (x, y);
        }
    }
    // the vehicles moved: the rewards were not those of a vehicle at rest
    let moved = (0..n)
        .filter(|&i| before[i].0.hypot(before[i].1) > 0.5)
        .count();
    assert!(moved == n, "{moved} of {n} moved 0.5 m");
}

#[test]
fn the_dense_reward_is_the_progress_toward_the_goal_less_the_control_cost() {
    check_rewards(GoalReward::Dense);
}

#[test]
fn the_sparse_reward_is_minus_one_until_the_goal_is_reached() {
    check_rewards(GoalReward::Sparse);
}

/// An env put next to its goal: the state of `b`'s env 0 with P at `gap` m short of the
/// goal along the line from the start, at rest, `steps` steps into the episode.
fn next_to_goal(b: &mut Batch, inf: &[f64], gap: f64, steps: u64) -> f64 {
    let n = b.num_envs();
    let (gx, gy) = (at(inf, n, info::GOAL_X, 0), at(inf, n, info::GOAL_Y, 0));
    let d0 = gx.hypot(gy);
    let s = b.env_state(0).unwrap();
    let k = (d0 - gap) / d0;
    let near = EnvState {
        p: 0.0,
        u: 0.0,
        x: gx * k,
        y: gy * k,
        steps,
        ..s
    };
    b.set_env_state(0, &near).unwrap();
    d0
}

#[test]
fn reaching_the_goal_ends_the_episode_with_its_time_score() {
    for autoreset in [AutoReset::NextStep, AutoReset::SameStep] {
        let cfg = EnvConfig {
            autoreset,
            ..goal_cfg(GoalReward::Sparse)
        };
        let mut b = Batch::new(cfg, 1, 3).unwrap();
        let mut bufs = Bufs::new(&b);
        bufs.reset(&mut b);
        let d0 = next_to_goal(&mut b, &bufs.inf.clone(), 0.3, 99);
        let first_goal = (bufs.inf[info::GOAL_X], bufs.inf[info::GOAL_Y]);
        bufs.run(&mut b, &[0.0]);
        assert!(bufs.te[0] && !bufs.tr[0], "{autoreset:?}");
        assert_eq!(bufs.inf[info::SUCCESS], 1.0);
        assert!(bufs.inf[info::DISTANCE] <= cfg.goal_radius);
        assert_eq!(bufs.r[0], 0.0);
        // d0 over the bound, over the 100 steps taken
        let expected = d0 / nominal_bound(&cfg) / (100.0 * cfg.dt);
        let got = bufs.inf[info::TIME_SCORE];
        assert!(
            (got - expected).abs() <= 1e-12 * expected,
            "{got} {expected}"
        );
        match autoreset {
            AutoReset::NextStep => {
                // the next step starts the next episode, with a goal of its own
                bufs.run(&mut b, &[0.0]);
                assert!(!bufs.te[0] && !bufs.tr[0] && bufs.r[0] == 0.0);
                assert_ne!((bufs.inf[info::GOAL_X], bufs.inf[info::GOAL_Y]), first_goal);
                assert_eq!(b.env_state(0).unwrap().steps, 0);
                assert!(bufs.inf[info::TIME_SCORE].is_nan());
            }
            _ => {
                // reset at once; its info is the reset's, from reset_info_of
                assert_eq!(b.env_state(0).unwrap().steps, 0);
                b.reset_info_of(&[true], &mut bufs.inf).unwrap();
                let (gx, gy) = (bufs.inf[info::GOAL_X], bufs.inf[info::GOAL_Y]);
                assert_ne!((gx, gy), first_goal);
                let d = gx.hypot(gy);
                assert!((bufs.inf[info::DISTANCE] - d).abs() <= 1e-12 * d);
                assert!(bufs.inf[info::TIME_SCORE].is_nan());
                assert_eq!(bufs.inf[info::SUCCESS], 0.0);
            }
        }
    }
}

#[test]
fn short_of_the_radius_the_episode_goes_on_and_out_of_time_it_scores_zero() {
    let cfg = EnvConfig {
        max_episode_steps: Some(50),
        ..goal_cfg(GoalReward::Dense)
    };
    let mut b = Batch::new(cfg, 1, 4).unwrap();
    let mut bufs = Bufs::new(&b);
    bufs.reset(&mut b);
    next_to_goal(&mut b, &bufs.inf.clone(), 0.7, 48);
    bufs.run(&mut b, &[0.0]);
    assert!(!bufs.te[0] && !bufs.tr[0]);
    assert!(bufs.inf[info::DISTANCE] > cfg.goal_radius);
    assert!(bufs.inf[info::TIME_SCORE].is_nan());
    bufs.run(&mut b, &[0.0]);
    assert!(!bufs.te[0] && bufs.tr[0]);
    assert_eq!(bufs.inf[info::TIME_SCORE], 0.0);
    assert_eq!(bufs.inf[info::SUCCESS], 0.0);
}

#[test]
fn every_kernel_and_thread_count_gives_the_same_bits_with_goals() {
    // goals within reach (0.6 to 1.5 m), so that lanes end episodes on reaching them
    for autoreset in [AutoReset::NextStep, AutoReset::SameStep] {
        for reward in [GoalReward::Dense, GoalReward::Sparse] {
            let cfg = EnvConfig {
                goal_min_distance: 0.6,
                goal_max_distance: 1.5,
                max_episode_steps: Some(300),
                autoreset,
                ..goal_cfg(reward)
            };
            // how many episodes end on the goal, for the test to mean something
            let n = 37;
            let mut b = Batch::new(cfg, n, 9).unwrap();
            let mut bufs = Bufs::new(&b);
            bufs.reset(&mut b);
            let mut reached = 0;
            for k in 0..600 {
                let a: Vec<f64> = (0..n).map(|i| ((k + 7 * i) as f64 * 0.25).sin()).collect();
                bufs.run(&mut b, &a);
                reached += bufs.te.iter().filter(|&&t| t).count();
            }
            assert!(reached >= 10, "{reached} goals reached");
            assert_kernels_agree(
                cfg,
                n,
                9,
                600,
                |i, k| ((k + 7 * i) as f64 * 0.25).sin(),
                &format!("{reward:?}, {autoreset:?}"),
            );
        }
    }
}

#[test]
fn a_state_round_trips_with_its_goal_and_a_goal_needs_the_start_frame() {
    let cfg = goal_cfg(GoalReward::Dense);
    let mut b = Batch::new(cfg, 5, 21).unwrap();
    let mut bufs = Bufs::new(&b);
    bufs.reset(&mut b);
    for _ in 0..10 {
        bufs.run(&mut b, &[0.5; 5]);
    }
    let saved = b.get_state();
    let mut other = Batch::new(cfg, 5, 99).unwrap();
    let mut obufs = Bufs::new(&other);
    obufs.reset(&mut other);
    other.set_state(&saved).unwrap();
    for _ in 0..20 {
        bufs.run(&mut b, &[-0.5; 5]);
        obufs.run(&mut other, &[-0.5; 5]);
        assert_eq!(
            crate::common::bits(&bufs.inf),
            crate::common::bits(&obufs.inf)
        );
        assert_eq!(crate::common::bits(&bufs.r), crate::common::bits(&obufs.r));
    }
    // a nominal batch's state is not a goal batch's, nor the other way
    let nominal = Batch::new(EnvConfig::default(), 5, 21).unwrap();
    assert!(matches!(
        other.set_state(&nominal.get_state()),
        Err(Error::InvalidState(_))
    ));
    // the goal's frame is the start heading's
    let e = Batch::new(
        EnvConfig {
            reward_axis: RewardAxis::MeanHeading,
            ..cfg
        },
        1,
        0,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("reward_axis") && e.contains("start_heading"),
        "{e}"
    );
}

#[test]
fn bad_goal_options_are_refused_naming_them() {
    let base = goal_cfg(GoalReward::Dense);
    let cases: [(&str, EnvConfig); 6] = [
        (
            "goal_radius",
            EnvConfig {
                goal_radius: 0.0,
                ..base
            },
        ),
        (
            "goal_radius",
            EnvConfig {
                goal_radius: f64::NAN,
                ..base
            },
        ),
        (
            "goal_min_distance",
            EnvConfig {
                goal_min_distance: 0.5,
                ..base
            },
        ),
        (
            "goal_max_distance",
            EnvConfig {
                goal_max_distance: 4.0,
                ..base
            },
        ),
        (
            "goal_max_distance",
            EnvConfig {
                goal_max_distance: f64::INFINITY,
                ..base
            },
        ),
        (
            "goal_max_distance",
            EnvConfig {
                goal_max_distance: 2e4,
                ..base
            },
        ),
    ];
    for (field, cfg) in cases {
        let e = Batch::new(cfg, 1, 0).unwrap_err().to_string();
        assert!(e.contains(field), "{field}: {e}");
    }
}
