//! Two halves of a batch at the same time, each on its own thread pool.
//!
//! Neural passes over small batches on the CPU (the U-Net's ten candidates, a few dozen
//! sentences) are cut in two by their callers: each half's operations run on half the
//! cores and never wait for the other's, where operation-level parallelism on such small
//! tensors mostly waits. The cut is always in two, whatever the core count, so the same
//! input gives the same output on every machine.

use std::sync::OnceLock;

fn pools() -> Option<&'static [rayon::ThreadPool; 2]> {
    static POOLS: OnceLock<Option<[rayon::ThreadPool; 2]>> = OnceLock::new();
    POOLS
        .get_or_init(|| {
            let cores = std::thread::available_parallelism().map_or(1, usize::from);
            let pool = |half: usize| {
                rayon::ThreadPoolBuilder::new()
                    .num_threads((cores / 2).max(1))
                    .thread_name(move |i| format!("drom-half{half}.{i}"))
                    .build()
                    .ok()
            };
            Some([pool(0)?, pool(1)?])
        })
        .as_ref()
}

/// Whether [`join_halves`] runs its halves at the same time (false where the thread pools
/// could not be built: then it runs them one after the other).
pub fn halves_run_together() -> bool {
    pools().is_some()
}

/// Runs `first` and `second` at the same time, each in its own pool of half the cores,
/// and returns both results. A panic in either is resumed on the caller's thread.
///
/// ```
/// let (a, b) = drom_core::parallel::join_halves(|| 1 + 1, || "two");
/// assert_eq!((a, b), (2, "two"));
/// ```
pub fn join_halves<A, B, RA, RB>(first: A, second: B) -> (RA, RB)
where
    A: FnOnce() -> RA + Send,
    B: FnOnce() -> RB + Send,
    RA: Send,
    RB: Send,
{
    let Some([pool_a, pool_b]) = pools() else {
        return (first(), second());
    };
    std::thread::scope(|scope| {
        let handle = scope.spawn(|| pool_b.install(second));
        let a = pool_a.install(first);
        match handle.join() {
            Ok(b) => (a, b),
            Err(panic) => std::panic::resume_unwind(panic),
        }
    })
}
