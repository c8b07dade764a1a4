//! Sharing one batch step between the calling thread and rayon's helper threads.

use std::sync::Mutex;

use super::columns::{EnvRange, Outs};
use super::step::run_piece;
use super::{ActionScalar, Ctx, Kernel};

/// The most pieces a batch step is cut into for the threads to share.
const MAX_PIECES: usize = 64;

/// The smallest piece (envs): a few microseconds of work.
const PIECE: usize = 128;

/// Steps every env. Batches of at most `chunk` envs, and every batch when there is no
/// other thread, run on the calling thread alone. Larger ones are cut into pieces of about
/// `chunk` envs (a multiple of the lane width) that the calling thread and the other
/// threads of the rayon pool take one by one: the caller starts at once and never waits
/// for a sleeping thread to wake up before working; whoever is free takes the next piece.
pub(super) fn run<A: ActionScalar>(
    ctx: &Ctx,
    envs: EnvRange<'_>,
    outs: Outs<'_>,
    actions: &[A],
    chunk: usize,
    kernel: Kernel,
) {
    let n = envs.len();
    let (pool, helpers) = helpers();
    if n <= chunk || helpers == 0 {
        run_piece(ctx, envs, outs, actions, kernel);
        return;
    }
    let size = PIECE
        .max(n.div_ceil(MAX_PIECES))
        .next_multiple_of(LANE_ALIGN);
    let pieces: [Mutex<Option<Piece<'_, A>>>; MAX_PIECES] =
        std::array::from_fn(|_| Mutex::new(None));
    let mut rest = (envs, outs, actions);
    let mut count = 0;
    while rest.0.len() > 0 {
        let k = size.min(rest.0.len());
        let (l1, l2) = rest.0.split_at(k);
        let (o1, o2) = rest.1.split_at(k, ctx.obs_dim);
        let (a1, a2) = rest.2.split_at(k);
        *lock(&pieces[count]) = Some((l1, o1, a1));
        count += 1;
        rest = (l2, o2, a2);
    }
    // The caller takes pieces from the front, the helpers from the back, so the envs one
    // thread steps stay contiguous (no cache line is written by two threads but where the
    // two ends meet).
    let ends = Mutex::new((0, count));
    let take = |front: bool| {
        let mut e = lock(&ends);
        if e.0 == e.1 {
            None
        } else if front {
            e.0 += 1;
            Some(e.0 - 1)
        } else {
            e.1 -= 1;
            Some(e.1)
        }
    };
    let work = |front: bool| {
        while let Some(k) = take(front) {
            if let Some((l, o, a)) = lock(&pieces[k]).take() {
                run_piece(ctx, l, o, a, kernel);
            }
        }
    };
    share(pool, helpers.min(count - 1), || work(false), || work(true));
}

/// Who helps the calling thread: inside a rayon pool the other threads of that pool; outside
/// one (a call from Python, say), the threads of a pool kept for this, one fewer than
/// rayon's default, so that the caller and its helpers together use the default number of
/// threads. Returns that kept pool (None inside a pool) and the number of helpers.
fn helpers() -> (Option<&'static rayon::ThreadPool>, usize) {
    if rayon::current_thread_index().is_some() {
        (None, rayon::current_num_threads() - 1)
    } else {
        let pool = helper_pool();
        (pool, pool.map_or(0, |p| p.current_num_threads()))
    }
}

/// Runs `caller` on the calling thread and `helper` on `spawned` threads of `pool` (of the
/// current rayon pool when None), and returns when all are done.
fn share(
    pool: Option<&rayon::ThreadPool>,
    spawned: usize,
    helper: impl Fn() + Sync,
    caller: impl FnOnce(),
) {
    let helper = &helper;
    match pool {
        Some(p) => p.in_place_scope(|s| {
            (0..spawned).for_each(|_| s.spawn(move |_| helper()));
            caller();
        }),
        None => rayon::in_place_scope(|s| {
            (0..spawned).for_each(|_| s.spawn(move |_| helper()));
            caller();
        }),
    }
}

/// Runs `f` on each env where `chosen` is true, as a range of that env alone, shared between
/// the calling thread and the helper threads as [`run`] shares a step: for resets that draw
/// vehicles and compute their bounds, a fraction of a second each. Each env's work depends on
/// that env alone, so the result does not depend on who runs it.
pub(super) fn each_env<F: Fn(&mut EnvRange<'_>) + Sync>(envs: EnvRange<'_>, chosen: &[bool], f: F) {
    let mut ranges = Vec::with_capacity(envs.len());
    let mut rest = envs;
    while rest.len() > 1 {
        let (one, others) = rest.split_at(1);
        ranges.push(one);
        rest = others;
    }
    ranges.push(rest);
    let jobs: Vec<Mutex<Option<EnvRange<'_>>>> = ranges
        .into_iter()
        .zip(chosen)
        .filter(|(_, &c)| c)
        .map(|(r, _)| Mutex::new(Some(r)))
        .collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let work = || loop {
        let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let Some(job) = jobs.get(k) else { break };
        if let Some(mut r) = lock(job).take() {
            f(&mut r);
        }
    };
    let (pool, helpers) = helpers();
    let spawned = helpers.min(jobs.len().saturating_sub(1));
    if spawned == 0 {
        work();
    } else {
        share(pool, spawned, work, work);
    }
}

/// The threads that help callers from outside any rayon pool: rayon's default number of
/// threads (RAYON_NUM_THREADS or the cores) less one for the caller; none on one core.
fn helper_pool() -> Option<&'static rayon::ThreadPool> {
    static POOL: std::sync::OnceLock<Option<rayon::ThreadPool>> = std::sync::OnceLock::new();
    POOL.get_or_init(|| {
        let threads = rayon::current_num_threads().saturating_sub(1);
        (threads > 0)
            .then(|| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .thread_name(|i| format!("roller-racer-{i}"))
                    .build()
                    .ok()
            })
            .flatten()
    })
    .as_ref()
}

/// Envs, outputs and actions of one piece of a batch step.
type Piece<'a, A> = (EnvRange<'a>, Outs<'a>, &'a [A]);

/// Pieces are multiples of this many envs, so lanes of up to this width stay full.
const LANE_ALIGN: usize = 8;

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // nothing panics while a piece is held; a poisoned lock still holds its piece
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}
