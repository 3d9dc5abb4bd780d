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
    // Every index is taken by exactly one worker, so every slot is filled.
    take(n, threads, init, |state, i| Some((i, f(state, i))))
        .into_iter()
        .flatten()
        .collect()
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
    let failed = AtomicUsize::new(usize::MAX);
    let slots = take(
        order.len(),
        threads,
        || (),
        |(), taken| {
            let i = order[taken];
            if i > failed.load(Ordering::Relaxed) {
                return None;
            }
            let r = f(i);
            if r.is_err() {
                failed.fetch_min(i, Ordering::Relaxed);
            }
            Some((i, r))
        },
    );
    // Below the lowest failure every slot is filled, so collecting stops at that failure;
    // past it, the skipped slots are empty.
    slots.into_iter().flatten().collect()
}

/// The workers of [`map_with`] and [`try_map`]: `threads` scoped threads take the numbers
/// 0..n in turn, each with its own state from `init`; `f` of a number is the slot it fills
/// and what goes in it, or None to leave it. Returns the n slots; a worker's panic is
/// raised again here.
fn take<S, T: Send>(
    n: usize,
    threads: usize,
    init: impl Fn() -> S + Sync,
    f: impl Fn(&mut S, usize) -> Option<(usize, T)> + Sync,
) -> Vec<Option<T>> {
    let mut out: Vec<Option<T>> = (0..n).map(|_| None).collect();
    let mut fill = |done: Vec<(usize, T)>| {
        for (i, r) in done {
            if let Some(slot) = out.get_mut(i) {
                *slot = Some(r);
            }
        }
    };
    if threads <= 1 || n <= 1 {
        let mut state = init();
        fill((0..n).filter_map(|i| f(&mut state, i)).collect());
        return out;
    }
    let next = AtomicUsize::new(0);
    std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads.min(n))
            .map(|_| {
                let (init, f, next) = (&init, &f, &next);
                scope.spawn(move || {
                    let mut state = init();
                    let mut done = Vec::new();
                    loop {
                        let taken = next.fetch_add(1, Ordering::Relaxed);
                        if taken >= n {
                            break done;
                        }
                        done.extend(f(&mut state, taken));
                    }
                })
            })
            .collect();
        for w in workers {
            match w.join() {
                Ok(done) => fill(done),
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
    });
    out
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
