//! The parallel runner of the batch commands (`calibrate`, `montecarlo`): runs `n` independent
//! jobs over a fixed number of worker threads, each worker taking the next job index as it
//! frees up, and returns the results in index order — so the results depend on the job
//! function alone, never on the thread count or the order the jobs finished in.

use std::sync::atomic::{AtomicUsize, Ordering};

/// The number of worker threads for `threads` (0: every core).
#[must_use]
pub fn worker_count(threads: usize) -> usize {
    if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    }
}

/// Runs `job(i)` for i in 0..n on `threads` workers (0: every core); `done(result, finished)`
/// is called after each job with the number finished so far (for progress), from the worker
/// that ran it. Results come back in index order.
pub fn run_parallel<T: Send>(
    n: usize,
    threads: usize,
    job: impl Fn(usize) -> T + Sync,
    done: impl Fn(&T, usize) + Sync,
) -> Vec<T> {
    let next = AtomicUsize::new(0);
    let finished = AtomicUsize::new(0);
    let workers = worker_count(threads).min(n.max(1));
    let mut out: Vec<(usize, T)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= n {
                            break mine;
                        }
                        let r = job(i);
                        done(&r, finished.fetch_add(1, Ordering::Relaxed) + 1);
                        mine.push((i, r));
                    }
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("a runner worker panicked"))
            .collect()
    });
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, r)| r).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_come_in_index_order_whatever_the_thread_count() {
        let square = |i: usize| i * i;
        let one = run_parallel(50, 1, square, |_, _| {});
        let three = run_parallel(50, 3, square, |_, _| {});
        assert_eq!(one, (0..50).map(square).collect::<Vec<_>>());
        assert_eq!(one, three);
        assert!(run_parallel(0, 2, square, |_, _| {}).is_empty());
    }
}
