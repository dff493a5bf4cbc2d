//! What the timing examples share.

use std::time::Instant;

/// Fastest wall time of `f` over `repeats` calls (s): the machine's noise only ever adds.
pub fn fastest(repeats: usize, mut f: impl FnMut()) -> f64 {
    (0..repeats)
        .map(|_| {
            let started = Instant::now();
            f();
            started.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}
