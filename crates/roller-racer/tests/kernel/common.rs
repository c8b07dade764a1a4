//! What the integration tests share: a batch's caller-owned output buffers.

#![allow(dead_code)] // each module uses its part of it

use roller_racer::{ActionScalar, AutoReset, Batch, EnvConfig, Error, Kernel, StepOutput};

/// The buffers of one batch: row-major observations, rewards, the flags, field-major info
/// and, with SameStep autoreset, the last observations of the envs that ended (NaN until
/// one does).
pub struct Bufs {
    pub obs: Vec<f32>,
    pub r: Vec<f64>,
    pub te: Vec<bool>,
    pub tr: Vec<bool>,
    pub inf: Vec<f64>,
    pub fin: Vec<f32>,
}

impl Bufs {
    pub fn new(b: &Batch) -> Self {
        let n = b.num_envs();
        Self {
            obs: vec![0.0; n * b.obs_dim()],
            r: vec![0.0; n],
            te: vec![false; n],
            tr: vec![false; n],
            inf: vec![0.0; n * b.info_dim()],
            fin: vec![f32::NAN; n * b.obs_dim()],
        }
    }

    /// One step of `b` with `a`, its outputs into these buffers.
    pub fn step<A: ActionScalar>(&mut self, b: &mut Batch, a: &[A]) -> Result<(), Error> {
        let same = b.config().autoreset == AutoReset::SameStep;
        let out = StepOutput {
            obs: &mut self.obs,
            reward: &mut self.r,
            terminated: &mut self.te,
            truncated: &mut self.tr,
            info: &mut self.inf,
            final_obs: if same { Some(&mut self.fin) } else { None },
        };
        b.step(a, out)
    }

    /// [`Bufs::step`] where the step cannot be refused.
    pub fn run<A: ActionScalar>(&mut self, b: &mut Batch, a: &[A]) {
        self.step(b, a).unwrap();
    }

    /// Resets every env of `b`.
    pub fn reset(&mut self, b: &mut Batch) {
        b.reset(None, &mut self.obs, &mut self.inf).unwrap();
    }
}

/// The bits of each value (NaN equals NaN).
pub fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Steps `n` envs of `cfg` (seeded with `seed`) from a reset for `steps` steps of
/// `action(env, step)` with every kernel, and with the helper threads sharing the batch in
/// pieces of one env, and asserts they all give the scalar kernel's bits: the observations
/// (the reset's too), rewards and info of every step and the state's bytes at the end.
pub fn assert_kernels_agree(
    cfg: EnvConfig,
    n: usize,
    seed: u64,
    steps: usize,
    action: impl Fn(usize, usize) -> f64,
    what: &str,
) {
    let run = |kernel: Kernel, chunk: usize| {
        let mut b = Batch::new(cfg, n, seed).unwrap();
        b.kernel = kernel;
        b.par_chunk = chunk;
        let mut bufs = Bufs::new(&b);
        bufs.reset(&mut b);
        let mut out: Vec<u64> = bufs.obs.iter().map(|v| v.to_bits() as u64).collect();
        for k in 0..steps {
            let a: Vec<f64> = (0..n).map(|i| action(i, k)).collect();
            bufs.run(&mut b, &a);
            out.extend(bufs.obs.iter().map(|v| v.to_bits() as u64));
            out.extend(bits(&bufs.r));
            out.extend(bits(&bufs.inf));
        }
        out.extend(b.get_state().iter().map(|&x| x as u64));
        out
    };
    let reference = run(Kernel::Scalar, 1 << 20);
    for kernel in [Kernel::Portable, Kernel::Avx2, Kernel::Auto] {
        assert!(run(kernel, 1 << 20) == reference, "{what}: {kernel:?}");
    }
    assert!(run(Kernel::Auto, 1) == reference, "{what}: threads");
}
