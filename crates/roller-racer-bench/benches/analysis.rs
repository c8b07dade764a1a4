//! Time of one k_x and of the paper's Fig. 3 sweep (3 x 200 amplitudes).

use criterion::{criterion_group, criterion_main, Criterion};
use roller_racer::analysis::{family_kx, family_kx_curve};
use roller_racer::{Dynamics, Model, Params};
use std::hint::black_box;

fn bench_analysis(c: &mut Criterion) {
    let model = Model::new(&Params::default(), Dynamics::Derived).unwrap();
    let mut g = c.benchmark_group("analysis");
    for n in [1u32, 5] {
        g.bench_function(format!("kx_alpha0.5_N{n}"), |b| {
            b.iter(|| family_kx(&model, black_box(0.5), n, 1.0).unwrap())
        });
    }
    let alphas: Vec<f64> = (1..=200).map(|i| i as f64 / 200.0).collect();
    g.sample_size(10);
    g.bench_function("fig3_sweep_3x200", |b| {
        b.iter(|| {
            for n in [1u32, 3, 5] {
                black_box(family_kx_curve(&model, &alphas, n, 1.0).unwrap());
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench_analysis);
criterion_main!(benches);
