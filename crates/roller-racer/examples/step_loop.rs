//! Steps a batch in a loop, for profilers: `step_loop [num_envs] [steps] [kernel] [substeps]`.

use roller_racer::{info, Batch, EnvConfig, StepOutput};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).map_or(64, |a| a.parse().expect("num_envs"));
    let steps: usize = args.get(2).map_or(100_000, |a| a.parse().expect("steps"));
    let kernel = args.get(3).map_or("auto", |s| s.as_str());
    let substeps: u32 = args.get(4).map_or(4, |a| a.parse().expect("substeps"));
    let cfg = EnvConfig {
        max_episode_steps: None,
        substeps,
        dt: 0.005 * substeps as f64,
        action_mode: if std::env::var("POSITION").is_ok() {
            roller_racer::ActionMode::Position
        } else {
            roller_racer::ActionMode::Velocity
        },
        ..EnvConfig::default()
    };
    let mut b = Batch::new(cfg, n, 0).expect("batch");
    b.kernel = kernel.parse().expect("kernel");
    if std::env::var("THREADS").is_err() {
        b.par_chunk = usize::MAX; // one thread
    }
    let od = b.obs_dim();
    let (mut obs, mut inf) = (vec![0f32; n * od], vec![0.0; n * info::DIM]);
    let (mut r, mut te, mut tr) = (vec![0.0; n], vec![false; n], vec![false; n]);
    b.reset(None, &mut obs, &mut inf).expect("reset");
    let amp: f32 = std::env::var("AMP").map_or(1.0, |a| a.parse().expect("AMP"));
    let fwd: Vec<f32> = (0..n)
        .map(|i| amp * if i % 2 == 0 { 1.0 } else { 0.7 })
        .collect();
    let back: Vec<f32> = fwd.iter().map(|a| -a).collect();
    let t0 = std::time::Instant::now();
    for k in 0..steps {
        let acts = if (k / 25) % 2 == 0 { &fwd } else { &back };
        let out = StepOutput {
            obs: &mut obs,
            reward: &mut r,
            terminated: &mut te,
            truncated: &mut tr,
            info: &mut inf,
            final_obs: None,
        };
        b.step(acts, out).expect("step");
    }
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "{n} envs x {steps} steps, kernel {kernel}: {:.3} M env-steps/s (x = {:.6})",
        (n * steps) as f64 / secs / 1e6,
        b.env_state(0).expect("env 0").x
    );
}
