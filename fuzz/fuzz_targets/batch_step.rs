//! Fuzzes the batch step: a configuration, a seed, a sequence of actions (any f64 bits,
//! NaN and inf included) and a state blob, all from the fuzzer's bytes. The kernel must
//! never panic, and after every step the invariants hold.

#![no_main]

use libfuzzer_sys::fuzz_target;
use roller_racer::{info, ActionMode, AutoReset, Batch, EnvConfig, Kernel, Limits, StepOutput};

fn f64_in(b: &[u8], lo: f64, hi: f64) -> f64 {
    let mut x = [0u8; 8];
    x[..b.len().min(8)].copy_from_slice(&b[..b.len().min(8)]);
    lo + (hi - lo) * (u64::from_le_bytes(x) as f64 / u64::MAX as f64)
}

fuzz_target!(|data: &[u8]| {
    if data.len() < 40 {
        return;
    }
    let (head, rest) = data.split_at(40);
    let cfg = EnvConfig {
        limits: Limits {
            phi_max: f64_in(&head[0..8], 0.05, 1.9),
            phid_max: f64_in(&head[8..16], 0.1, 50.0),
            phidd_max: f64_in(&head[16..24], 1.0, 2000.0),
        },
        dt: f64_in(&head[24..32], 1e-4, 0.1),
        substeps: 1 + (head[32] % 8) as u32,
        action_mode: if head[33] & 1 == 0 { ActionMode::Velocity } else { ActionMode::Position },
        max_episode_steps: Some(1 + head[34] as u64),
        autoreset: match head[35] % 3 {
            0 => AutoReset::Disabled,
            1 => AutoReset::NextStep,
            _ => AutoReset::SameStep,
        },
        // the hinge's offset, within +-0.1 rad (a spread of half of it when it is odd)
        phi_offset: (head[39] as f64 - 127.5) / 1275.0,
        phi_offset_spread: if head[39] & 1 == 1 { (head[39] as f64 - 127.5).abs() / 2550.0 } else { 0.0 },
        ..EnvConfig::default()
    };
    // up to 11 envs: lane groups of 4 and remainders
    let n = 1 + (head[36] % 11) as usize;
    let Ok(mut b) = Batch::new(cfg, n, head[37] as u64) else { return };
    b.kernel = [Kernel::Auto, Kernel::Scalar, Kernel::Portable, Kernel::Avx2][(head[38] % 4) as usize];
    let od = b.obs_dim();
    let (mut obs, mut inf, mut fin) = (vec![0f32; n * od], vec![0.0; n * info::DIM], vec![0f32; n * od]);
    let (mut r, mut te, mut tr) = (vec![0.0; n], vec![false; n], vec![false; n]);
    b.reset(None, &mut obs, &mut inf).unwrap();
    let saved = b.get_state();
    for chunk in rest.chunks(8 * n) {
        if chunk.len() < 8 * n {
            // leftover bytes: try them as a (corrupted) state
            let mut blob = saved.clone();
            for (k, x) in chunk.iter().enumerate() {
                let i = (*x as usize * 31 + k) % blob.len();
                blob[i] ^= x;
            }
            let _ = b.set_state(&blob);
            break;
        }
        let acts: Vec<f64> = chunk.chunks(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect();
        let out = StepOutput { obs: &mut obs, reward: &mut r, terminated: &mut te, truncated: &mut tr, info: &mut inf, final_obs: Some(&mut fin) };
        let _ = b.step(&acts, out);
        for i in 0..n {
            let s = b.env_state(i).unwrap();
            assert!(s.phi.abs() <= cfg.limits.phi_max);
            assert!(s.u.abs() <= cfg.limits.phid_max);
            assert!(s.p.is_finite() && s.psi.is_finite() && s.x.is_finite() && s.y.is_finite());
        }
    }
});
