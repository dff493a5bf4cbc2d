//! A team of threads that runs one whole iterative solve, kept in step by a spin barrier.
//!
//! A conjugate-gradient iteration with a multigrid cycle is some thirty short loops, many of them
//! a few microseconds long on the coarse levels. A fork–join region per loop (rayon) costs about as
//! much as such a loop, so the solve barely gained from a second thread. A team instead forks once
//! per solve: every member runs the same sequence of loops over its own share of the rows and waits
//! at a barrier (tens of nanoseconds) wherever a loop reads what another member wrote.
//!
//! Results never depend on the team's size: every loop writes each entry the same way whoever owns
//! its row, and every sum is taken over fixed blocks of `CHUNK` (256) rows whose partial sums are added
//! in block order — by every member alike, so that all of them take the same decisions (step
//! lengths, convergence) without a broadcast.
//!
//! Vectors that members write are [`SharedVector`]s: f64 stored as relaxed atomics, which on x86-64
//! and AArch64 compile to plain loads and stores. The barrier orders them (release on arrival,
//! acquire on departure). This keeps the workspace free of `unsafe`.
//!
//! Forming a team cannot deadlock: helpers are rayon jobs that join only if they start within
//! [`JOIN_WINDOW`]; the caller then closes the team and works with whoever came (possibly no one),
//! and a helper that starts later returns at once.

use std::ops::Range;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use super::CHUNK;

/// How long the caller waits for helpers to start before it goes on with the team it has.
pub const JOIN_WINDOW: Duration = Duration::from_micros(200);

/// Spins at a barrier before yielding the core (in case members outnumber free cores).
const SPINS_BEFORE_YIELD: u32 = 1 << 14;

/// Read access to the entries of a vector, shared by plain slices and [`SharedVector`]s so that the
/// same kernels serve both.
pub trait Entries {
    /// Entry i.
    fn entry(&self, i: usize) -> f64;
}

impl Entries for [f64] {
    #[inline(always)]
    fn entry(&self, i: usize) -> f64 {
        self[i]
    }
}

/// A vector of f64 that the members of a team read and write concurrently (each entry written by
/// one member between two barriers).
#[derive(Debug, Default)]
pub struct SharedVector {
    bits: Vec<AtomicU64>,
}

impl Clone for SharedVector {
    fn clone(&self) -> Self {
        Self {
            bits: self
                .bits
                .iter()
                .map(|b| AtomicU64::new(b.load(Ordering::Relaxed)))
                .collect(),
        }
    }
}

impl Entries for SharedVector {
    #[inline(always)]
    fn entry(&self, i: usize) -> f64 {
        self.get(i)
    }
}

impl SharedVector {
    /// Number of entries.
    pub fn len(&self) -> usize {
        self.bits.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.bits.is_empty()
    }

    /// Resizes to `n` entries, keeping what the first ones held (new ones are zero): for scratch
    /// vectors whose every entry is written before it is read.
    pub fn resize(&mut self, n: usize) {
        self.bits.truncate(n);
        self.bits.resize_with(n, || AtomicU64::new(0));
    }

    /// Entry i.
    #[inline(always)]
    pub fn get(&self, i: usize) -> f64 {
        f64::from_bits(self.bits[i].load(Ordering::Relaxed))
    }

    /// Sets entry i.
    #[inline(always)]
    pub fn set(&self, i: usize, value: f64) {
        self.bits[i].store(value.to_bits(), Ordering::Relaxed);
    }

    /// Copies `values` in (same length).
    pub fn copy_from(&self, values: &[f64]) {
        debug_assert_eq!(values.len(), self.len());
        for (b, v) in self.bits.iter().zip(values) {
            b.store(v.to_bits(), Ordering::Relaxed);
        }
    }

    /// Copies the entries out (same length).
    pub fn copy_to(&self, values: &mut [f64]) {
        debug_assert_eq!(values.len(), self.len());
        for (v, b) in values.iter_mut().zip(&self.bits) {
            *v = f64::from_bits(b.load(Ordering::Relaxed));
        }
    }
}

/// A reusable barrier for a team whose size is fixed when the team closes.
#[derive(Debug, Default)]
struct SpinBarrier {
    size: AtomicUsize,
    arrived: AtomicUsize,
    generation: AtomicUsize,
}

impl SpinBarrier {
    fn wait(&self) {
        let size = self.size.load(Ordering::Relaxed);
        let generation = self.generation.load(Ordering::Acquire);
        if self.arrived.fetch_add(1, Ordering::AcqRel) + 1 == size {
            self.arrived.store(0, Ordering::Relaxed);
            self.generation.store(generation + 1, Ordering::Release);
        } else {
            let mut spins = 0u32;
            while self.generation.load(Ordering::Acquire) == generation {
                if spins < SPINS_BEFORE_YIELD {
                    spins += 1;
                    std::hint::spin_loop();
                } else {
                    std::thread::yield_now();
                }
            }
        }
    }
}

/// One member's view of its team: which share of the rows it owns, and the barrier.
#[derive(Debug, Clone, Copy)]
pub struct Member<'a> {
    index: usize,
    size: usize,
    barrier: Option<&'a SpinBarrier>,
}

impl Member<'_> {
    /// A team of one (no barrier).
    pub fn solo() -> Member<'static> {
        Member {
            index: 0,
            size: 1,
            barrier: None,
        }
    }

    /// This member's index, 0 for the caller.
    pub fn index(&self) -> usize {
        self.index
    }

    /// Number of members.
    pub fn size(&self) -> usize {
        self.size
    }

    /// Waits until every member has arrived here.
    #[inline]
    pub fn sync(&self) {
        if let Some(barrier) = self.barrier {
            barrier.wait();
        }
    }

    /// This member's share of `count` items: a contiguous range, near-equal shares in index order.
    #[inline]
    pub fn share(&self, count: usize) -> Range<usize> {
        count * self.index / self.size..count * (self.index + 1) / self.size
    }

    /// This member's blocks of `CHUNK` (256) rows among the blocks of `n` rows.
    #[inline]
    pub fn blocks(&self, n: usize) -> Range<usize> {
        self.share(n.div_ceil(CHUNK))
    }

    /// This member's rows of `n`: whole blocks of `CHUNK` (256).
    #[inline]
    pub fn rows(&self, n: usize) -> Range<usize> {
        let blocks = self.blocks(n);
        (blocks.start * CHUNK).min(n)..(blocks.end * CHUNK).min(n)
    }
}

/// Rows of block `b` of `n` rows.
#[inline]
pub fn block_rows(b: usize, n: usize) -> Range<usize> {
    b * CHUNK..((b + 1) * CHUNK).min(n)
}

/// Runs `work` on a team of at most `wanted` members (the calling thread and rayon helpers) and
/// returns the caller's result. Members get consecutive indices; `work` must treat every member
/// alike but for its share of the rows.
pub fn run<R>(wanted: usize, work: impl Fn(Member<'_>) -> R + Sync) -> R
where
    R: Send,
{
    run_within(wanted, JOIN_WINDOW, work)
}

/// [`run`] with the time the caller waits for helpers given: tests lengthen it, so that a loaded
/// machine still forms a whole team.
fn run_within<R>(wanted: usize, window: Duration, work: impl Fn(Member<'_>) -> R + Sync) -> R
where
    R: Send,
{
    if wanted <= 1 {
        return work(Member::solo());
    }
    let barrier = SpinBarrier::default();
    // Helpers that joined so far; once `closed`, the team's size is `joined + 1`.
    let joined = AtomicUsize::new(0);
    let closed = AtomicBool::new(false);
    let registration = std::sync::Mutex::new(());
    rayon::scope(|scope| {
        for _ in 1..wanted {
            scope.spawn(|_| {
                let index = {
                    let _guard = registration.lock().unwrap_or_else(|e| e.into_inner());
                    if closed.load(Ordering::Relaxed) {
                        return;
                    }
                    joined.fetch_add(1, Ordering::Relaxed) + 1
                };
                while !closed.load(Ordering::Acquire) {
                    std::hint::spin_loop();
                }
                let size = barrier.size.load(Ordering::Relaxed);
                work(Member {
                    index,
                    size,
                    barrier: Some(&barrier),
                });
            });
        }
        let started = Instant::now();
        while joined.load(Ordering::Relaxed) + 1 < wanted && started.elapsed() < window {
            std::hint::spin_loop();
        }
        let size = {
            let _guard = registration.lock().unwrap_or_else(|e| e.into_inner());
            let size = joined.load(Ordering::Relaxed) + 1;
            barrier.size.store(size, Ordering::Relaxed);
            closed.store(true, Ordering::Release);
            size
        };
        work(Member {
            index: 0,
            size,
            barrier: (size > 1).then_some(&barrier),
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_cover_every_row_once_in_whole_blocks() {
        for n in [0, 1, 255, 256, 257, 4030, 10_000] {
            for size in 1..=5 {
                let mut next = 0;
                for index in 0..size {
                    let m = Member {
                        index,
                        size,
                        barrier: None,
                    };
                    let rows = m.rows(n);
                    assert_eq!(rows.start, next, "n {n} size {size}");
                    assert!(rows.start.is_multiple_of(CHUNK) || rows.start == n);
                    next = rows.end;
                }
                assert_eq!(next, n);
            }
        }
    }

    #[test]
    fn a_team_sums_like_one_thread_and_stays_in_step() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        let n = 3000;
        let mut values = SharedVector::default();
        values.resize(n);
        let mut partials = SharedVector::default();
        partials.resize(n.div_ceil(CHUNK));
        // Each round: every member writes its rows, then all read all rows (a barrier apart).
        let sums = |m: Member<'_>| {
            let mut total = 0.0;
            for round in 0..50 {
                for i in m.rows(n) {
                    values.set(i, (i * (round + 1)) as f64 * 0.5);
                }
                m.sync();
                for b in m.blocks(n) {
                    partials.set(b, block_rows(b, n).map(|i| values.get(i)).sum());
                }
                m.sync();
                total += (0..partials.len()).map(|b| partials.get(b)).sum::<f64>();
                m.sync();
            }
            (total, m.size())
        };
        // Helpers join only within the join window. Solves use 200 µs, which a loaded machine (the
        // tests run side by side) can miss; a window of seconds makes sure this checks a whole team.
        let (team_result, size) = pool.install(|| run_within(3, Duration::from_secs(30), sums));
        println!("team of {size}");
        assert_eq!(size, 3, "both helpers should join within 30 s");
        let expected: f64 = (0..50)
            .map(|round| {
                (0..n)
                    .map(|i| (i * (round + 1)) as f64 * 0.5)
                    .collect::<Vec<_>>()
                    .chunks(CHUNK)
                    .map(|c| c.iter().sum::<f64>())
                    .sum::<f64>()
            })
            .sum();
        assert_eq!(team_result, expected);
    }

    #[test]
    fn a_team_forms_even_when_no_helper_can_come() {
        // One thread: the helper job can only run after the caller's work, and must then leave.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let size = pool.install(|| run(4, |m| m.size()));
        assert_eq!(size, 1);
    }
}
