//! Maps over indices on scoped worker threads: the planner's per-UAV work (swarm-A* paths,
//! corridors, each round's QPs) is independent from one UAV to the next.

use std::sync::Mutex;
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

/// `f` of every index in `order` (a permutation of 0..n) on `threads` scoped threads, taken
/// in that order: a caller that knows the items' costs puts the longest first, so the last
/// ones taken are short and no thread idles long at the end. Once an item fails, the items
/// after it (by index) that no thread has taken yet are skipped: their results would be
/// thrown away. The result is every item's in index order, or the error of the lowest index
/// that fails — the same whatever the threads and the order, since every index below a
/// failing one still runs.
pub fn try_map<T: Send, E: Send>(
    order: &[usize],
    threads: usize,
    f: impl Fn(usize) -> Result<T, E> + Sync,
) -> Result<Vec<T>, E> {
    let n = order.len();
    let next = AtomicUsize::new(0);
    let failed = AtomicUsize::new(usize::MAX);
    let out: Mutex<Vec<Option<Result<T, E>>>> = Mutex::new((0..n).map(|_| None).collect());
    let work = || {
        loop {
            let taken = next.fetch_add(1, Ordering::Relaxed);
            let Some(&i) = order.get(taken) else { break };
            if i > failed.load(Ordering::Relaxed) {
                continue;
            }
            let r = f(i);
            if r.is_err() {
                failed.fetch_min(i, Ordering::Relaxed);
            }
            // A worker that panicked cannot have left the vector half-written: a slot is
            // written whole under the lock.
            let mut slots = out.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
            if let Some(slot) = slots.get_mut(i) {
                *slot = Some(r);
            }
        }
    };
    let threads = threads.clamp(1, n.max(1));
    if threads == 1 {
        work();
    } else {
        std::thread::scope(|scope| {
            let workers: Vec<_> = (0..threads).map(|_| scope.spawn(work)).collect();
            for w in workers {
                if let Err(panic) = w.join() {
                    std::panic::resume_unwind(panic);
                }
            }
        });
    }
    let slots = out
        .into_inner()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    // Below the lowest failure every slot was filled; past it, the skipped ones are empty.
    slots.into_iter().flatten().collect()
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

    #[test]
    fn try_map_returns_the_lowest_failure_and_skips_what_follows_it() {
        for threads in [1, 2, 3] {
            let order: Vec<usize> = (0..40).rev().collect();
            let calls = AtomicUsize::new(0);
            let out = try_map(&order, threads, |i| {
                calls.fetch_add(1, Ordering::Relaxed);
                if i % 7 == 3 { Err(i) } else { Ok(i) }
            });
            // Taken from 39 down, 38 fails first; 3 is the lowest failure and every index
            // below it still runs.
            assert_eq!(out, Err(3));
            assert_eq!(calls.load(Ordering::Relaxed), 40);
            let order: Vec<usize> = (0..40).collect();
            let calls = AtomicUsize::new(0);
            let out = try_map(&order, threads, |i| {
                calls.fetch_add(1, Ordering::Relaxed);
                if i == 5 { Err(i) } else { Ok(i) }
            });
            assert_eq!(out, Err(5));
            if threads == 1 {
                // Nothing past the failure runs (with more threads, what the others took
                // before it failed does).
                assert_eq!(calls.load(Ordering::Relaxed), 6);
            }
            let out: Result<Vec<usize>, ()> = try_map(&[2, 0, 1], threads, |i| Ok(i * 10));
            assert_eq!(out, Ok(vec![0, 10, 20]));
        }
    }
}
