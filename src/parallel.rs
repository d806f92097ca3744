//! Data parallelism for the planner's independent checks (single grasps, grasp pairs).
//!
//! Results come back in input order whatever the thread count, so plans stay reproducible.

use std::sync::atomic::{AtomicUsize, Ordering};

/// Items handed to a thread at a time: small enough to balance checks whose cost varies a lot
/// (a failing wrench test costs several passing ones), large enough to keep the counter cold.
const BLOCK: usize = 16;

/// The threads the planner uses: the machine's available parallelism.
pub fn threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// `work` applied to every item on up to `threads` scoped threads, results in input order.
/// With one thread, or few items, it runs on the caller's thread.
pub fn map<T: Sync, R: Send>(items: &[T], threads: usize, work: impl Fn(&T) -> R + Sync) -> Vec<R> {
    map_in_blocks(items, threads, BLOCK, work)
}

/// [`map`] handing out `block` items at a time: 1 for a few items that each cost milliseconds.
pub fn map_in_blocks<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    block: usize,
    work: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let block = block.max(1);
    let threads = threads.min(items.len().div_ceil(block)).max(1);
    if threads == 1 {
        return items.iter().map(work).collect();
    }
    let next = AtomicUsize::new(0);
    let mut blocks: Vec<(usize, Vec<R>)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let start = next.fetch_add(block, Ordering::Relaxed);
                        if start >= items.len() {
                            break done;
                        }
                        let end = (start + block).min(items.len());
                        done.push((start, items[start..end].iter().map(&work).collect()));
                    }
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("planner worker thread panicked"))
            .collect()
    });
    blocks.sort_unstable_by_key(|(start, _)| *start);
    blocks.into_iter().flat_map(|(_, results)| results).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_keep_input_order_for_any_thread_count() {
        let items: Vec<u64> = (0..1000).collect();
        let expected: Vec<u64> = items.iter().map(|x| x * x).collect();
        for threads in [1, 2, 3, 8] {
            assert_eq!(map(&items, threads, |x| x * x), expected, "{threads} threads");
            for block in [0, 1, 7] {
                let got = map_in_blocks(&items, threads, block, |x| x * x);
                assert_eq!(got, expected, "{threads} threads, blocks of {block}");
            }
        }
        assert!(map(&[] as &[u64], 4, |x| *x).is_empty());
    }

    #[test]
    fn uneven_work_is_shared() {
        // Items whose cost varies: every block still comes back once, in order.
        let items: Vec<usize> = (0..200).collect();
        let out = map(&items, 2, |&i| {
            if i % 37 == 0 {
                std::thread::sleep(std::time::Duration::from_millis(2));
            }
            i
        });
        assert_eq!(out, items);
    }
}
