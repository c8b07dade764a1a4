//! Sensor noise (`obs_noise`): Gaussian noise of the given standard deviation on each of
//! the six measured components of every observation, from the env's own stream. Checked
//! against a noiseless twin (the noise does not touch the state, so the twin's observation
//! is the true one): the residuals' moments, their independence, the clock left alone; and
//! the exact state, which keeps the last observation's noise.

use roller_racer::{Batch, EnvConfig, Error, MAX_OBS_NOISE};

use crate::common::{assert_kernels_agree, Bufs};

fn action(env: usize, k: usize) -> f64 {
    (k as f64 * 0.13 + env as f64 * 0.7).sin() * 1.2
}

fn cfg(noise: f64) -> EnvConfig {
    EnvConfig {
        obs_noise: noise,
        phase_clock: Some(1.0),
        max_episode_steps: None,
        ..EnvConfig::default()
    }
}

/// Residuals against the noiseless twin over 64 envs x 300 steps (and the reset): each
/// measured component's mean is 0 and its standard deviation `obs_noise` (to the sampling
/// error of 19 264 draws), neighbouring components and consecutive steps are uncorrelated,
/// the clock is exact, and the state (reward, info) is the twin's.
#[test]
fn the_noise_is_gaussian_independent_and_leaves_the_state_alone() {
    let (sigma, n, steps) = (0.02, 64, 300);
    let mut noisy = Batch::new(cfg(sigma), n, 6).unwrap();
    let mut clean = Batch::new(cfg(0.0), n, 6).unwrap();
    let (mut bn, mut bc) = (Bufs::new(&noisy), Bufs::new(&clean));
    bn.reset(&mut noisy);
    bc.reset(&mut clean);
    let od = 8;
    // residuals per component, in (step, env) order
    let mut res: Vec<Vec<f64>> = vec![vec![]; 6];
    let mut record = |bn: &Bufs, bc: &Bufs| {
        for i in 0..n {
            for (c, r) in res.iter_mut().enumerate() {
                r.push(bn.obs[i * od + c] as f64 - bc.obs[i * od + c] as f64);
            }
            for c in 6..8 {
                assert_eq!(bn.obs[i * od + c], bc.obs[i * od + c], "the clock");
            }
        }
    };
    record(&bn, &bc);
    for k in 0..steps {
        let a: Vec<f64> = (0..n).map(|i| action(i, k)).collect();
        bn.run(&mut noisy, &a);
        bc.run(&mut clean, &a);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert!(
            bits(&bn.r) == bits(&bc.r) && bits(&bn.inf) == bits(&bc.inf),
            "step {k}"
        );
        record(&bn, &bc);
    }
    let m = res[0].len() as f64;
    for (c, r) in res.iter().enumerate() {
        let mean = r.iter().sum::<f64>() / m;
        let var = r.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / m;
        // the mean's standard error sigma / sqrt(m); the variance's sqrt(2 / m) relative
        assert!(
            mean.abs() < 4.0 * sigma / m.sqrt(),
            "component {c}: mean {mean}"
        );
        assert!(
            (var / (sigma * sigma) - 1.0).abs() < 4.0 * (2.0 / m).sqrt() + 1e-3,
            "component {c}: variance {var}"
        );
        // a Gaussian's fourth moment is 3 sigma^4 (a uniform draw's would be 1.8)
        let kurt = r.iter().map(|x| (x - mean).powi(4)).sum::<f64>() / m / (var * var);
        assert!((kurt - 3.0).abs() < 0.3, "component {c}: kurtosis {kurt}");
    }
    let corr = |a: &[f64], b: &[f64]| {
        let k = a.len().min(b.len());
        let dot: f64 = a[..k].iter().zip(&b[..k]).map(|(x, y)| x * y).sum();
        dot / (k as f64 * sigma * sigma)
    };
    for c in 0..5 {
        let r = corr(&res[c], &res[c + 1]);
        assert!(r.abs() < 4.0 / m.sqrt(), "components {c}, {}: {r}", c + 1);
    }
    for (c, r) in res.iter().enumerate() {
        // the same env one step later: n places further on
        let lag = corr(&r[..r.len() - n], &r[n..]);
        assert!(
            lag.abs() < 4.0 / m.sqrt(),
            "component {c}: lag-1 correlation {lag}"
        );
    }
}

/// The noise is the env's: deterministic from the seed, the same with every kernel and
/// thread count; the state's bytes keep the last observation's noise, so a restored batch
/// observes what the original last returned and then continues bit for bit.
#[test]
fn the_noise_is_deterministic_and_part_of_the_exact_state() {
    let base = EnvConfig {
        max_episode_steps: Some(70),
        action_delay: 2,
        phi_offset: 0.01,
        backlash: 0.03, // every option of the prototype at once
        ..cfg(0.05)
    };
    assert_kernels_agree(base, 13, 3, 200, action, "noise");

    let mut a = Batch::new(base, 4, 1).unwrap();
    let mut ba = Bufs::new(&a);
    ba.reset(&mut a);
    for k in 0..90 {
        let acts: Vec<f64> = (0..4).map(|i| action(i, k)).collect();
        ba.run(&mut a, &acts);
    }
    let mut again = vec![0f32; ba.obs.len()];
    a.observe(&mut again).unwrap();
    assert_eq!(again, ba.obs, "observing again reads the same noise");
    let saved = a.get_state();
    let mut b = Batch::new(base, 4, 0).unwrap();
    b.set_state(&saved).unwrap();
    let mut bb = Bufs::new(&b);
    b.observe(&mut bb.obs).unwrap();
    assert_eq!(bb.obs, ba.obs);
    for k in 90..200 {
        let acts: Vec<f64> = (0..4).map(|i| action(i, k)).collect();
        ba.run(&mut a, &acts);
        bb.run(&mut b, &acts);
        assert_eq!(ba.obs, bb.obs, "step {k}");
    }
}

#[test]
fn the_noise_is_checked_by_name() {
    for bad in [f64::NAN, -1e-3, MAX_OBS_NOISE * 1.01, f64::INFINITY] {
        let e = Batch::new(cfg(bad), 1, 0).unwrap_err();
        assert!(
            matches!(
                e,
                Error::InvalidParameter {
                    field: "obs_noise",
                    ..
                }
            ),
            "{bad}: {e}"
        );
    }
    Batch::new(cfg(MAX_OBS_NOISE), 1, 0).unwrap();
}
