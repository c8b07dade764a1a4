//! Steps a batch in a loop, for profilers (`perf record`):
//! `step_loop [num_envs] [steps] [kernel] [substeps] [threads]`, with the bang-bang action
//! pattern of `Batch::bench` (threads 0: rayon's default).

#![allow(clippy::print_stdout)] // an example reports on stdout

use roller_racer::{Batch, EnvConfig};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |i: usize, default: &str| args.get(i).cloned().unwrap_or(default.into());
    let n: usize = arg(1, "64").parse().expect("num_envs");
    let steps: usize = arg(2, "100000").parse().expect("steps");
    let kernel = arg(3, "auto");
    let substeps: u32 = arg(4, "4").parse().expect("substeps");
    let threads: usize = arg(5, "1").parse().expect("threads");
    let cfg = EnvConfig {
        max_episode_steps: None,
        substeps,
        dt: 0.005 * substeps as f64,
        ..EnvConfig::default()
    };
    let mut b = Batch::new(cfg, n, 0).expect("batch");
    b.kernel = kernel.parse().expect("kernel");
    let secs = b.bench(steps, threads).expect("bench");
    println!(
        "{n} envs x {steps} steps, kernel {kernel}, {threads} threads: {:.3} M env-steps/s",
        (n * steps) as f64 / secs / 1e6
    );
}
