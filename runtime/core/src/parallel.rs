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
/// `first` runs on the first pool's thread: a caller already there (see
/// [`in_first_half`]) pays only for handing `second` to the other pool, a few
/// microseconds, so even a pass's single matrix products can be cut.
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
    pool_a.install(|| {
        let mut b = None;
        // The scope waits for `second` (and resumes its panic) before it returns.
        let a = pool_b.in_place_scope(|scope| {
            scope.spawn(|_| b = Some(second()));
            first()
        });
        match b {
            Some(b) => (a, b),
            None => unreachable!("a rayon scope returns only after its spawned work ran"),
        }
    })
}

/// Runs `f` on the first half's pool, so that the [`join_halves`] calls inside it start
/// at once (and the operations between them run on that pool's threads only). Without
/// the pools it runs `f` here.
pub fn in_first_half<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    match pools() {
        Some([pool_a, _]) => pool_a.install(f),
        None => f(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn halves_run_on_different_threads_and_nest_inside_the_first_half() {
        let here = || std::thread::current().id();
        let (a, b) = join_halves(here, here);
        if halves_run_together() {
            assert_ne!(a, b);
        }
        let (outer, (inner_a, inner_b)) = in_first_half(|| (here(), join_halves(here, || 2 * 21)));
        assert_eq!(inner_b, 42);
        if halves_run_together() {
            assert_eq!(
                outer, inner_a,
                "the first half runs where the caller already is"
            );
        }
    }

    #[test]
    fn a_panic_in_the_second_half_reaches_the_caller() {
        let caught = std::panic::catch_unwind(|| join_halves(|| 1, || panic!("second half")));
        assert!(caught.is_err());
    }
}
