//! Maps over indices on scoped worker threads: the planner's per-UAV work (swarm-A* paths,
//! corridors, each round's QPs) is independent from one UAV to the next.

use std::sync::atomic::{AtomicUsize, Ordering};

/// Worker threads for `items` items: `requested`, or one per available core when it is 0,
/// never more than the items nor fewer than one.
pub fn threads(requested: usize, items: usize) -> usize {
    match requested {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        t => t,
    }
    .min(items)
    .max(1)
}

/// `f` of 0..n on `threads` threads ([`map_with`] without a per-thread state).
pub fn map<T: Send>(n: usize, threads: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    map_with(n, threads, || (), |(), i| f(i))
}

/// `f` of 0..n on `threads` scoped threads, each with its own state from `init`, each taking
/// the next index not yet taken: the items' costs differ (a QP solved again for rows it
/// violated takes two or three times as long), so a fixed share per thread would leave one
/// idle. Results in index order.
pub fn map_with<S, T: Send>(
    n: usize,
    threads: usize,
    init: impl Fn() -> S + Sync,
    f: impl Fn(&mut S, usize) -> T + Sync,
) -> Vec<T> {
    if threads <= 1 || n <= 1 {
        let mut state = init();
        return (0..n).map(|i| f(&mut state, i)).collect();
    }
    let next = AtomicUsize::new(0);
    let mut out: Vec<Option<T>> = (0..n).map(|_| None).collect();
    std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads.min(n))
            .map(|_| {
                let (init, f, next) = (&init, &f, &next);
                scope.spawn(move || {
                    let mut state = init();
                    std::iter::from_fn(|| {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        (i < n).then(|| (i, f(&mut state, i)))
                    })
                    .collect::<Vec<_>>()
                })
            })
            .collect();
        for w in workers {
            match w.join() {
                Ok(done) => {
                    for (i, r) in done {
                        out[i] = Some(r);
                    }
                }
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
    });
    // Every index was taken by exactly one worker, and every worker joined.
    out.into_iter().flatten().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_index_once_in_order_whatever_the_threads() {
        for threads in [1, 2, 3, 8] {
            let calls = AtomicUsize::new(0);
            let out = map_with(
                17,
                threads,
                || 0usize,
                |seen, i| {
                    *seen += 1;
                    calls.fetch_add(1, Ordering::Relaxed);
                    i * i
                },
            );
            assert_eq!(out, (0..17).map(|i| i * i).collect::<Vec<_>>());
            assert_eq!(calls.load(Ordering::Relaxed), 17);
        }
        assert!(map(0, 4, |i| i).is_empty());
    }
}
