//! The drive's latency (`action_delay`): the drive receives at each step the action issued
//! `action_delay` steps before. The independent statement: an env with a delay of d fed
//! the actions a_0, a_1, ... moves exactly as an env without one fed d zeros and then
//! a_0, a_1, ... (clipped as the drive takes them).

use roller_racer::{ActionMode, AutoReset, Batch, EnvConfig, Error, MAX_ACTION_DELAY};

use crate::common::{assert_kernels_agree, bits, Bufs};

/// Actions beyond [-1, 1] too: the drive clips them when it takes them.
fn action(env: usize, k: usize) -> f64 {
    (k as f64 * 0.17 + env as f64 * 1.3).sin() * 1.6
}

fn cfg(delay: u32, mode: ActionMode) -> EnvConfig {
    EnvConfig {
        action_delay: delay,
        action_mode: mode,
        ctrl_cost_weight: 0.0, // charged on the issued action, which differs between the two
        max_episode_steps: None,
        phi_offset: 0.01,
        ..EnvConfig::default()
    }
}

#[test]
fn a_delayed_drive_moves_as_a_prompt_one_fed_the_same_actions_later() {
    for mode in [ActionMode::Velocity, ActionMode::Position] {
        for d in [1, 3, MAX_ACTION_DELAY] {
            let n = 5;
            let mut late = Batch::new(cfg(d, mode), n, 8).unwrap();
            let mut prompt = Batch::new(cfg(0, mode), n, 8).unwrap();
            let (mut bl, mut bp) = (Bufs::new(&late), Bufs::new(&prompt));
            bl.reset(&mut late);
            bp.reset(&mut prompt);
            assert_eq!(bl.obs, bp.obs);
            let d = d as usize;
            for k in 0..400 {
                let issued: Vec<f64> = (0..n).map(|i| action(i, k)).collect();
                let arriving: Vec<f64> = (0..n)
                    .map(|i| {
                        if k < d {
                            0.0
                        } else {
                            action(i, k - d).clamp(-1.0, 1.0)
                        }
                    })
                    .collect();
                bl.run(&mut late, &issued);
                bp.run(&mut prompt, &arriving);
                assert!(bl.obs == bp.obs, "{mode:?} d {d}: step {k}");
                // bits: the unmeasured bound and score are NaN
                assert!(bits(&bl.r) == bits(&bp.r), "{mode:?} d {d}: step {k}");
                assert!(bits(&bl.inf) == bits(&bp.inf), "{mode:?} d {d}: step {k}");
            }
        }
    }
}

/// Each episode starts with nothing on its way: after an autoreset the first d steps drive
/// with 0 again, in both autoreset modes; the control cost is the issued action's.
#[test]
fn each_episode_starts_with_nothing_on_its_way_and_pays_for_what_it_issues() {
    for autoreset in [AutoReset::NextStep, AutoReset::SameStep] {
        let d = 4;
        let base = EnvConfig {
            max_episode_steps: Some(30),
            autoreset,
            ctrl_cost_weight: 0.5,
            ..cfg(d, ActionMode::Velocity)
        };
        let mut late = Batch::new(base, 1, 2).unwrap();
        let mut prompt = Batch::new(
            EnvConfig {
                action_delay: 0,
                ..base
            },
            1,
            2,
        )
        .unwrap();
        let (mut bl, mut bp) = (Bufs::new(&late), Bufs::new(&prompt));
        bl.reset(&mut late);
        bp.reset(&mut prompt);
        let mut since_reset = 0usize;
        let mut history: Vec<f64> = vec![];
        let mut pending_reset = false; // NextStep: the step after an end resets the env
        let mut episodes = 0;
        for k in 0..200 {
            let a = action(0, k).clamp(-1.0, 1.0);
            let arriving = if since_reset < d as usize {
                0.0
            } else {
                history[history.len() - d as usize]
            };
            bl.run(&mut late, &[a]);
            bp.run(&mut prompt, &[arriving]);
            // the same motion; the reward differs only by the control costs of the two actions
            assert_eq!(bl.obs, bp.obs, "{autoreset:?} step {k}");
            if pending_reset {
                assert!(bl.r[0] == 0.0 && bp.r[0] == 0.0, "step {k}");
                pending_reset = false;
                since_reset = 0;
                history.clear();
                continue;
            }
            let forward = bl.inf[2]; // reward_forward
            assert_eq!(forward, bp.inf[2]);
            assert!(
                (bl.r[0] - (forward - 0.5 * a * a)).abs() < 1e-12,
                "step {k}"
            );
            history.push(a);
            since_reset += 1;
            if bl.tr[0] || bl.te[0] {
                episodes += 1;
                if autoreset == AutoReset::SameStep {
                    since_reset = 0;
                    history.clear();
                } else {
                    pending_reset = true;
                }
            }
        }
        assert!(episodes >= 6, "{autoreset:?}: {episodes} episodes ended");
    }
}

/// Every kernel and thread count gives the same bits with a delay; a state restored from
/// bytes carries the actions on their way and continues bit for bit; bad values refused.
#[test]
fn the_queue_is_part_of_the_exact_state_and_every_kernel_agrees() {
    let base = EnvConfig {
        max_episode_steps: Some(61),
        ctrl_cost_weight: 1e-3,
        phi_offset_spread: 0.02,
        ..cfg(5, ActionMode::Position)
    };
    assert_kernels_agree(base, 13, 3, 250, action, "delay");

    let mut a = Batch::new(base, 3, 11).unwrap();
    let mut ba = Bufs::new(&a);
    ba.reset(&mut a);
    for k in 0..40 {
        let acts: Vec<f64> = (0..3).map(|i| action(i, k)).collect();
        ba.run(&mut a, &acts);
    }
    let saved = a.get_state();
    let mut b = Batch::new(base, 3, 0).unwrap();
    b.set_state(&saved).unwrap();
    assert_eq!(b.get_state(), saved);
    let mut bb = Bufs::new(&b);
    for k in 40..200 {
        let acts: Vec<f64> = (0..3).map(|i| action(i, k)).collect();
        ba.run(&mut a, &acts);
        bb.run(&mut b, &acts);
        assert_eq!(ba.obs, bb.obs, "step {k}");
    }
    // a batch without the delay takes none of it: another configuration
    let mut other = Batch::new(
        EnvConfig {
            action_delay: 4,
            ..base
        },
        3,
        0,
    )
    .unwrap();
    assert!(matches!(
        other.set_state(&saved),
        Err(Error::InvalidState(_))
    ));
}

#[test]
fn a_delay_beyond_the_largest_is_refused_by_name() {
    let e = Batch::new(cfg(MAX_ACTION_DELAY + 1, ActionMode::Velocity), 1, 0).unwrap_err();
    assert!(
        matches!(
            e,
            Error::InvalidParameter {
                field: "action_delay",
                ..
            }
        ),
        "{e}"
    );
}
