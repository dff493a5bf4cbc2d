//! What the timing examples share (each example compiles this module and uses part of it).
#![allow(dead_code)]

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

/// The spacing (m, default 0.005) and time (s, default `time`) of the first two arguments, as
/// the flume examples take them.
pub fn spacing_and_time(args: &mut impl Iterator<Item = String>, time: f64) -> (f64, f64) {
    let spacing = args
        .next()
        .map_or(0.005, |s| s.parse().expect("spacing (m)"));
    let time = args.next().map_or(time, |t| t.parse().expect("time (s)"));
    (spacing, time)
}

/// Runs `work` on a rayon pool of `threads` threads.
pub fn on_threads(threads: usize, work: impl FnOnce() + Send) {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool")
        .install(work)
}

/// The multigrid's pairing order: by fewest options first, or in index order.
pub fn pairing(fewest: bool) -> overtop_mps::linear::MultigridPairing {
    use overtop_mps::linear::MultigridPairing;
    if fewest {
        MultigridPairing::FewestOptions
    } else {
        MultigridPairing::Index
    }
}

/// The median number density of the fluid particles.
pub fn fluid_median_density(p: &overtop_mps::Particles) -> f64 {
    let mut n: Vec<f64> = (0..p.len())
        .filter(|&i| p.kind[i] == overtop_mps::ParticleKind::Fluid)
        .map(|i| p.number_density[i])
        .collect();
    n.sort_by(f64::total_cmp);
    n[n.len() / 2]
}

/// The entry of `windows` (each `window` seconds long) that holds time `t` (s), added as needed.
pub fn window_at<W: Default>(windows: &mut Vec<W>, t: f64, window: f64) -> &mut W {
    let k = (t / window) as usize;
    if windows.len() <= k {
        windows.resize_with(k + 1, W::default);
    }
    &mut windows[k]
}
