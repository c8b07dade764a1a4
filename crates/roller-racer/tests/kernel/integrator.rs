//! RK4's order and the mirror symmetry of the equations (docs/dynamics.md §8).

use roller_racer::{
    info, rk4_substep, AutoReset, Batch, Dynamics, EnvConfig, EnvState, KinState, Model, Params,
    RewardAxis, StepOutput,
};

/// Integrates 0.5 s with the rate 3 rad/s for the first half and -3 rad/s for the second.
fn integrate(model: &Model, h: f64) -> KinState {
    let mut s = KinState {
        p: 0.5,
        phi: -0.4,
        psi: 0.2,
        x: 0.0,
        y: 0.0,
    };
    let n = (0.5 / h).round() as usize;
    for k in 0..n {
        let u = if k < n / 2 { 3.0 } else { -3.0 };
        rk4_substep(model, &mut s, u, h);
    }
    s
}

fn err(a: &KinState, b: &KinState) -> f64 {
    [(a.p - b.p), (a.psi - b.psi), (a.x - b.x), (a.y - b.y)]
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()))
}

#[test]
fn rk4_is_fourth_order() {
    for dynamics in [Dynamics::Derived, Dynamics::Printed] {
        let model = Model::new(&Params::default(), dynamics).unwrap();
        let reference = integrate(&model, 0.05 / 256.0);
        let e1 = err(&integrate(&model, 0.05), &reference);
        let e2 = err(&integrate(&model, 0.025), &reference);
        let e3 = err(&integrate(&model, 0.0125), &reference);
        for (a, b) in [(e1, e2), (e2, e3)] {
            let ratio = a / b;
            assert!(
                (13.0..19.0).contains(&ratio),
                "{dynamics:?}: error ratio {ratio} ({a:e} / {b:e})"
            );
        }
    }
}

fn run(b: &mut Batch, actions: &[f64], steps: usize) -> Vec<EnvState> {
    let n = b.num_envs();
    let od = b.obs_dim();
    let (mut obs, mut inf) = (vec![0f32; n * od], vec![0.0; n * info::DIM]);
    let (mut r, mut te, mut tr) = (vec![0.0; n], vec![false; n], vec![false; n]);
    let mut out = vec![];
    for k in 0..steps {
        // reverse the action every 0.5 s
        let sign = if (k / 25) % 2 == 0 { 1.0 } else { -1.0 };
        let a: Vec<f64> = actions.iter().map(|x| sign * x).collect();
        let o = StepOutput {
            obs: &mut obs,
            reward: &mut r,
            terminated: &mut te,
            truncated: &mut tr,
            info: &mut inf,
            final_obs: None,
        };
        b.step(&a, o).unwrap();
        out.push(b.env_state(0).unwrap());
    }
    out
}

#[test]
fn mirroring_phi_psi_y_maps_trajectories_onto_trajectories() {
    for dynamics in [Dynamics::Derived, Dynamics::Printed] {
        let cfg = EnvConfig {
            dynamics,
            reward_axis: RewardAxis::Fixed,
            max_episode_steps: None,
            autoreset: AutoReset::Disabled,
            ..EnvConfig::default()
        };
        let start = EnvState {
            p: 0.3,
            phi: 0.25,
            u: 1.5,
            psi: 0.4,
            x: 0.1,
            y: 0.2,
            axis_x: 1.0,
            axis_y: 0.0,
            steps: 0,
            needs_reset: false,
        };
        let mirror = EnvState {
            phi: -start.phi,
            u: -start.u,
            psi: -start.psi,
            y: -start.y,
            ..start
        };
        let mut a = Batch::new(cfg, 1, 0).unwrap();
        let mut b = Batch::new(cfg, 1, 0).unwrap();
        a.set_env_state(0, &start).unwrap();
        b.set_env_state(0, &mirror).unwrap();
        let ta = run(&mut a, &[0.9], 500);
        let tb = run(&mut b, &[-0.9], 500);
        for (k, (sa, sb)) in ta.iter().zip(&tb).enumerate() {
            let d = [
                sa.p - sb.p,
                sa.phi + sb.phi,
                sa.u + sb.u,
                sa.psi + sb.psi,
                sa.x - sb.x,
                sa.y + sb.y,
            ];
            let worst = d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(
                worst <= 1e-12,
                "{dynamics:?} step {k}: mirror mismatch {d:?}"
            );
        }
        // and the trajectory does go somewhere, so the check is not vacuous
        assert!(ta.last().unwrap().x.abs() + ta.last().unwrap().y.abs() > 0.1);
    }
}
