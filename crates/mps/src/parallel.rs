//! Keeping rayon's threads awake across the short serial parts of a step.
//!
//! An idle rayon thread spins for a few microseconds and then sleeps; waking it for the next
//! parallel loop costs 20–30 µs on this project's (virtual) 2-core machine. Measured with
//! `examples/ppe_solvers.rs`: a loop of two 20 µs tasks takes 21 µs straight after another loop or
//! after 10 µs of serial work, but 40–50 µs after 30 µs to 1 ms of it — the caller does both tasks
//! before the sleeper is up — and 22 µs again when that serial work runs in [`serial`]. A step has
//! several serial parts of that length between its loops (the cell grid, joining the PPE's rows,
//! the pressure's gather and scatter, the flume's gauges).
//!
//! Not for long serial work: beside the flume's 0.7 ms envelope factorisation, a spinning thread
//! slowed it by 2–10 % (more than the wake-up it saves), so only its substitutions run in
//! [`serial`]. On the dam-break benchmark (two threads, six interleaved pairs of runs) a step took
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
