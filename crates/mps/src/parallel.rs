//! Keeping rayon's threads awake across the short serial parts of a step, and filling one array
//! from per-task pieces in parallel ([`for_each_block`], [`fill_pieces`], [`join_parts`]).
//!
//! An idle rayon thread spins for a few microseconds and then sleeps; waking it for the next
//! parallel loop costs 20–30 µs on this project's (virtual) 2-core machine. Measured with
//! `examples/ppe_solvers.rs`: a loop of two 20 µs tasks takes 21 µs straight after another loop or
//! after 10 µs of serial work, but 40–50 µs after 30 µs to 1 ms of it — the caller does both tasks
//! before the sleeper is up — and 22 µs again when that serial work runs in [`serial`]. A step has
//! several serial parts of that length between its loops (the cell grid's counting sort, the PPE's
//! numbering, the pressure's gather and scatter, the flume's gauges).
//!
//! What used to be serial and is not any more: the cell grid's bounding box, cells and sorted
//! positions, joining the neighbour lists and the PPE's rows (the tasks copy their own pieces),
//! the floating-cluster flood and the collision guard's position update. Measured with a counter
//! around each [`serial`] call on the dam-break benchmark (two threads): the serial parts took
//! 285 µs per step before (grid 77, joining the neighbour lists 30, joining the rows and the flood
//! 138), in a step of about 3.5 ms. Two sets of ten paired, alternating runs of the benchmark
//! (medians of the ratios; single ratios scatter by ±15 %): the grid and the joins took the
//! neighbour stage to 0.97 and the assembly to 0.96 of before; the flood, the collision update and
//! dropping the step's allocations then took the explicit stage to 0.89, the assembly to 0.93 and
//! the neighbours to 0.95.
//!
//! Not for long serial work: beside the flume's 0.7 ms envelope factorisation (when it was one
//! serial factor), a spinning thread slowed it by 2–10 % (more than the wake-up it saves). It now
//! runs in two slabs side by side ([`crate::linear::split_envelope`]), and only the sort and cut of
//! its ordering run in [`serial`]. On the dam-break benchmark (two threads, six interleaved pairs of runs) a step took
//! 0–13 % less (median 5 %); on the flume, case 8, 8 % less in two pairs of three and 2 % more in
//! the third.

use std::sync::atomic::{AtomicBool, Ordering};

/// Spins between two yields of a waiting thread's core.
const SPINS_BEFORE_YIELD: u32 = 1 << 12;

/// Runs `work` on this thread while the pool's other threads spin, and returns its result (or
/// passes its panic on). `work` should not use rayon itself: its loops would run on this thread
/// alone. The spinning jobs run nothing else and stop as soon as `work` returns, so they hold up
/// nothing for longer than `work` takes: a thread that has not started one by then starts and ends
/// it at once. Outside a rayon pool, or on a pool of one thread, this is just `work()`.
pub fn serial<R>(work: impl FnOnce() -> R) -> R {
    let helpers = rayon::current_num_threads().saturating_sub(1);
    if helpers == 0 || rayon::current_thread_index().is_none() {
        return work();
    }
    let done = AtomicBool::new(false);
    rayon::in_place_scope(|s| {
        for _ in 0..helpers {
            s.spawn(|_| {
                let mut spins = 0u32;
                while !done.load(Ordering::Acquire) {
                    // Give the core up now and then, in case threads outnumber free cores.
                    spins = spins.wrapping_add(1);
                    if spins.is_multiple_of(SPINS_BEFORE_YIELD) {
                        std::thread::yield_now();
                    } else {
                        std::hint::spin_loop();
                    }
                }
            });
        }
        // Set when `work` returns or unwinds: a panic in it must not leave the spinners spinning
        // (the scope waits for them before it passes the panic on).
        let _stop = StopOnDrop(&done);
        work()
    })
}

/// Runs `work(k, part)` for every block k of `blocks` (a range of block indices) in parallel. Each
/// block's part is cut from `parts`: `split(parts, start, middle)` divides the parts of blocks
/// `start..end` into those of `start..middle` and `middle..end`. So a task can fill its own
/// pieces of several arrays at once, pieces of different lengths included, without a list of
/// pieces to allocate. Which thread runs a block never changes what the block computes.
pub fn for_each_block<P: Send>(
    blocks: std::ops::Range<usize>,
    parts: P,
    split: &(impl Fn(P, usize, usize) -> (P, P) + Sync),
    work: &(impl Fn(usize, P) + Sync),
) {
    match blocks.len() {
        0 => {}
        1 => work(blocks.start, parts),
        len => {
            let middle = blocks.start + len / 2;
            let (left, right) = split(parts, blocks.start, middle);
            rayon::join(
                || for_each_block(blocks.start..middle, left, split, work),
                || for_each_block(middle..blocks.end, right, split, work),
            );
        }
    }
}

/// Fills `dest` from `blocks` in parallel: `dest` is cut into consecutive pieces, `length(b)`
/// entries for block `b` (the lengths must add up to `dest.len()`), and `fill(k, &blocks[k], piece)`
/// writes piece k. This is how the per-task pieces of a step (neighbour lists, matrix rows) are
/// joined into one array without a serial copy; the result does not depend on the thread count.
pub fn fill_pieces<T: Send, B: Sync>(
    dest: &mut [T],
    blocks: &[B],
    length: &(impl Fn(&B) -> usize + Sync),
    fill: &(impl Fn(usize, &B, &mut [T]) + Sync),
) {
    debug_assert_eq!(blocks.iter().map(length).sum::<usize>(), dest.len());
    for_each_block(
        0..blocks.len(),
        dest,
        &|dest: &mut [T], start, middle| {
            dest.split_at_mut(blocks[start..middle].iter().map(length).sum())
        },
        &|k, piece| fill(k, &blocks[k], piece),
    );
}

/// Joins the blocks' parts, `part(b)` of each block b in order, into `dest` (resized to hold them
/// all), copying in parallel ([`fill_pieces`]).
pub fn join_parts<T: Copy + Default + Send + Sync, B: Sync>(
    dest: &mut Vec<T>,
    blocks: &[B],
    part: &(impl Fn(&B) -> &[T] + Sync),
) {
    dest.resize(blocks.iter().map(|b| part(b).len()).sum(), T::default());
    fill_pieces(dest, blocks, &|b| part(b).len(), &|_, b, piece| {
        piece.copy_from_slice(part(b))
    });
}

/// Joins the blocks' row counts into compressed-row offsets: `rows(b)` gives block b's row counts
/// and their total (the length of the block's entries, which the block already knows), and
/// `offsets` becomes [0, c₀, c₀ + c₁, …] over all the rows (one more entry than rows), filled in
/// parallel. `block_start` receives the entries before each block, and their total last.
pub fn join_offsets<B: Sync>(
    offsets: &mut Vec<u32>,
    block_start: &mut Vec<u32>,
    blocks: &[B],
    rows: &(impl Fn(&B) -> (&[u32], usize) + Sync),
) {
    block_start.clear();
    block_start.push(0);
    let mut row_count = 0;
    for block in blocks {
        let (counts, entries) = rows(block);
        debug_assert_eq!(counts.iter().sum::<u32>() as usize, entries);
        row_count += counts.len();
        let start = block_start.last().copied().unwrap_or(0);
        block_start.push(start + entries as u32);
    }
    let starts = &*block_start;
    offsets.resize(row_count + 1, 0);
    offsets[0] = 0;
    fill_pieces(
        &mut offsets[1..],
        blocks,
        &|b| rows(b).0.len(),
        &|k, b, piece| {
            let mut total = starts[k];
            for (offset, &count) in piece.iter_mut().zip(rows(b).0) {
                total += count;
                *offset = total;
            }
        },
    );
}

/// Sets its flag when dropped.
struct StopOnDrop<'a>(&'a AtomicBool);

impl Drop for StopOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serial_work_returns_its_result_on_any_pool_and_outside_one() {
        let sum = || (1..=1000u64).sum::<u64>();
        assert_eq!(serial(sum), 500_500);
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            // Back to back, and between parallel loops, as in a step.
            let total = pool.install(|| {
                use rayon::prelude::*;
                (0..200)
                    .map(|k| {
                        let a = serial(sum);
                        let b: u64 = (0..1000u64).into_par_iter().map(|i| i + 1).sum();
                        a + b + k
                    })
                    .sum::<u64>()
            });
            assert_eq!(total, 200 * 2 * 500_500 + 199 * 100, "{threads} threads");
        }
    }

    #[test]
    fn pieces_fill_their_own_part_of_the_array_on_any_pool() {
        let blocks: Vec<Vec<u32>> = (0..37u32)
            .map(|k| (0..k % 5).map(|i| 100 * k + i).collect())
            .collect();
        let expected: Vec<u32> = blocks.concat();
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            let mut joined = vec![u32::MAX; expected.len()];
            let mut owner = vec![usize::MAX; expected.len()];
            pool.install(|| {
                fill_pieces(&mut joined, &blocks, &|b| b.len(), &|_, b, piece| {
                    piece.copy_from_slice(b)
                });
                fill_pieces(&mut owner, &blocks, &|b| b.len(), &|k, _, piece| {
                    piece.fill(k)
                });
            });
            assert_eq!(joined, expected, "{threads} threads");
            let owners: Vec<usize> = blocks
                .iter()
                .enumerate()
                .flat_map(|(k, b)| std::iter::repeat_n(k, b.len()))
                .collect();
            assert_eq!(owner, owners, "{threads} threads");
        }
        let mut nothing: [u32; 0] = [];
        fill_pieces(
            &mut nothing,
            &Vec::<Vec<u32>>::new(),
            &|b| b.len(),
            &|_, _, _| {},
        );
    }

    #[test]
    fn offsets_join_the_blocks_row_counts() {
        let blocks: Vec<Vec<u32>> = vec![vec![2, 0, 3], vec![], vec![1], vec![4, 4]];
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .expect("pool");
        let (mut offsets, mut starts) = (vec![9; 20], Vec::new());
        pool.install(|| {
            join_offsets(&mut offsets, &mut starts, &blocks, &|b| {
                (b, b.iter().sum::<u32>() as usize)
            })
        });
        assert_eq!(offsets, [0, 2, 2, 5, 6, 10, 14]);
        assert_eq!(starts, [0, 5, 5, 6, 14]);
    }

    #[test]
    fn a_panic_in_the_serial_work_reaches_the_caller_and_stops_the_spinners() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .expect("pool");
        let outcome = pool.install(|| {
            std::panic::catch_unwind(|| serial(|| -> u32 { panic!("serial work failed") }))
        });
        assert!(outcome.is_err());
        // The pool's other thread is free again.
        let sum: u64 = pool.install(|| {
            use rayon::prelude::*;
            (0..1000u64).into_par_iter().sum()
        });
        assert_eq!(sum, 499_500);
    }
}
