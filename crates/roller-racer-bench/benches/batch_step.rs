//! Env-steps per second of the batch step at n = 1, 64, 1024, 4096 (all threads), of each
//! kernel on one thread at n = 4096 (`batch_step_1_thread`), and of a scored env (the score's
//! bookkeeping at every step, `batch_step_scored`) beside the plain one at n = 1024.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use roller_racer::{info, Batch, EnvConfig, Kernel, StepOutput};
use std::hint::black_box;

fn bench_step(c: &mut Criterion) {
    let mut g = c.benchmark_group("batch_step");
    for n in [1usize, 64, 1024, 4096] {
        run(&mut g, n, Kernel::Auto, false, &n.to_string());
    }
    g.finish();
    let mut g = c.benchmark_group("batch_step_1_thread");
    for (kernel, name) in [
        (Kernel::Scalar, "scalar"),
        (Kernel::Portable, "portable"),
        (Kernel::Auto, "auto"),
    ] {
        run(&mut g, 4096, kernel, true, &format!("{name}/4096"));
    }
    g.finish();
    let mut g = c.benchmark_group("batch_step_scored");
    run(&mut g, 1024, Kernel::Auto, false, "plain/1024");
    run_cfg(&mut g, 1024, Kernel::Auto, false, "scored/1024", Some(0.0));
    g.finish();
}

fn run(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    n: usize,
    kernel: Kernel,
    one_thread: bool,
    id: &str,
) {
    run_cfg(g, n, kernel, one_thread, id, None)
}

/// As `run`, with the score measured from `score_from` (s) on, if given.
fn run_cfg(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    n: usize,
    kernel: Kernel,
    one_thread: bool,
    id: &str,
    score_from: Option<f64>,
) {
    {
        let cfg = EnvConfig {
            max_episode_steps: None,
            score_from,
            ..EnvConfig::default()
        };
        let mut b = Batch::new(cfg, n, 0).unwrap();
        b.kernel = kernel;
        if one_thread {
            b.par_chunk = usize::MAX;
        }
        let od = b.obs_dim();
        let mut obs = vec![0f32; n * od];
        let mut inf = vec![0.0; n * info::DIM];
        let (mut r, mut te, mut tr) = (vec![0.0; n], vec![false; n], vec![false; n]);
        b.reset(None, &mut obs, &mut inf).unwrap();
        // A bang-bang gait (reversing every 25 steps, a 1 s period) keeps the drive busy.
        let fwd: Vec<f32> = (0..n).map(|i| if i % 2 == 0 { 1.0 } else { 0.7 }).collect();
        let back: Vec<f32> = fwd.iter().map(|a| -a).collect();
        let mut k = 0u64;
        g.throughput(Throughput::Elements(n as u64));
        g.bench_with_input(BenchmarkId::from_parameter(id), &n, |bch, _| {
            bch.iter(|| {
                k += 1;
                let acts: &[f32] = if (k / 25) % 2 == 0 { &fwd } else { &back };
                let out = StepOutput {
                    obs: &mut obs,
                    reward: &mut r,
                    terminated: &mut te,
                    truncated: &mut tr,
                    info: &mut inf,
                    final_obs: None,
                };
                b.step(black_box(acts), out).unwrap();
            })
        });
    }
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
