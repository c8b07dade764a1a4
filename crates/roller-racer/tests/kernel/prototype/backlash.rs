//! Play between the drive and the hinge (`backlash`): the hinge holds its angle while the
//! drive crosses the play, then follows it. Checked against a play operator written here,
//! driven by a twin env without backlash (the drive is the same machine either way, so the
//! twin's joint angle is the drive's angle), and against the momentum form's impulsive
//! limit when the drive takes the hinge along.

use roller_racer::{ActionMode, Batch, EnvConfig, Error, Limits, MAX_BACKLASH};

use crate::common::Bufs;

/// Reversals every few steps, some against the limit: the drive crosses the play often.
fn action(env: usize, k: usize) -> f64 {
    ((k as f64 * 0.31 + env as f64).sin() * 1.5 + (k as f64 * 0.07).cos() * 0.4).clamp(-1.0, 1.0)
}

fn cfg(backlash: f64, offset: f64, mode: ActionMode) -> EnvConfig {
    EnvConfig {
        backlash,
        phi_offset: offset,
        action_mode: mode,
        substeps: 1, // one play step per env step: the operator is checked at every node
        dt: 0.005,
        max_episode_steps: None,
        ..EnvConfig::default()
    }
}

#[test]
fn the_hinge_follows_the_drive_through_a_play_operator() {
    let b = 0.04;
    for mode in [ActionMode::Velocity, ActionMode::Position] {
        let n = 4;
        let mut loose = Batch::new(cfg(b, 0.01, mode), n, 5).unwrap();
        let mut twin = Batch::new(cfg(0.0, 0.0, mode), n, 5).unwrap();
        let (mut bl, mut bt) = (Bufs::new(&loose), Bufs::new(&twin));
        bl.reset(&mut loose);
        bt.reset(&mut twin);
        let (mut held, mut followed) = (0, 0);
        for k in 0..3000 {
            let before: Vec<f64> = (0..n)
                .map(|i| loose.env_state(i).unwrap().phi - 0.01)
                .collect();
            let a: Vec<f64> = (0..n).map(|i| action(i, k)).collect();
            bl.run(&mut loose, &a);
            bt.run(&mut twin, &a);
            for (i, &was) in before.iter().enumerate() {
                let drive = twin.env_state(i).unwrap().phi; // the drive's angle
                let hinge = loose.env_state(i).unwrap().phi - 0.01;
                let want = was.clamp(drive - b, drive + b);
                // (the twin integrates its angle by RK4, the drive adds u h: they agree to
                // rounding, which position mode's feedback on the angle carries along)
                assert!(
                    (hinge - want).abs() < 1e-9,
                    "{mode:?} step {k} env {i}: {hinge} {want}"
                );
                // the sensor reads the drive: its angle and rate
                assert!(
                    (bl.obs[i * 6] - bt.obs[i * 6]).abs() < 1e-6,
                    "step {k}: phi"
                );
                assert!(
                    (bl.obs[i * 6 + 1] - bt.obs[i * 6 + 1]).abs() < 1e-5,
                    "step {k}: phid"
                );
                let moved = hinge != was;
                held += usize::from(!moved);
                followed += usize::from(moved);
                // the momentum form: v1 = p + beta(phi) * the hinge's own rate (0 while the
                // drive crosses the play, the drive's once it takes the hinge along)
                let s = loose.env_state(i).unwrap();
                let uh = (hinge - was) / 0.005;
                let beta = loose.model(i).unwrap().beta(s.phi);
                let v1 = s.p + beta * uh;
                let seen = bl.obs[i * 6 + 2] as f64;
                assert!(
                    (seen - v1).abs() < 1e-6 * (1.0 + v1.abs()),
                    "step {k}: v1 {seen} {v1}"
                );
            }
        }
        // both regimes were visited often
        assert!(
            held > 1000 && followed > 1000,
            "{mode:?}: held {held}, followed {followed}"
        );
    }
}

/// The play makes a difference: the same actions drive the vehicle elsewhere than without
/// it; a play of zero is no play (the default's bits).
#[test]
fn the_play_changes_the_motion() {
    let mut loose = Batch::new(cfg(0.05, 0.0, ActionMode::Velocity), 1, 2).unwrap();
    let mut tight = Batch::new(cfg(0.0, 0.0, ActionMode::Velocity), 1, 2).unwrap();
    let (mut bl, mut bt) = (Bufs::new(&loose), Bufs::new(&tight));
    bl.reset(&mut loose);
    bt.reset(&mut tight);
    for k in 0..2000 {
        bl.run(&mut loose, &[action(0, k)]);
        bt.run(&mut tight, &[action(0, k)]);
    }
    let (a, c) = (loose.env_state(0).unwrap(), tight.env_state(0).unwrap());
    assert!((a.x - c.x).hypot(a.y - c.y) > 0.01, "{a:?} {c:?}");
}

#[test]
fn the_play_is_checked_by_name() {
    for bad in [f64::NAN, -0.01, MAX_BACKLASH * 1.01] {
        let e = Batch::new(cfg(bad, 0.0, ActionMode::Velocity), 1, 0).unwrap_err();
        assert!(
            matches!(
                e,
                Error::InvalidParameter {
                    field: "backlash",
                    ..
                }
            ),
            "{bad}: {e}"
        );
    }
    // the hinge's range widened by the play must stay admissible
    let p = roller_racer::Params::default();
    let edge = ((0.05 * (p.c1 + p.c2) - p.c2) / p.c1).acos();
    let near = EnvConfig {
        limits: Limits {
            phi_max: edge - 0.01,
            ..Limits::default()
        },
        dt: 0.002,
        ..EnvConfig::default()
    };
    Batch::new(near, 1, 0).unwrap();
    let e = Batch::new(
        EnvConfig {
            backlash: 0.02,
            ..near
        },
        1,
        0,
    )
    .unwrap_err();
    assert!(
        matches!(
            e,
            Error::InvalidParameter {
                field: "backlash",
                ..
            }
        ),
        "{e}"
    );
}
