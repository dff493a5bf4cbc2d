//! Surface gauges, the crest counter behind d, the wave analysis (H, C, L) and the overtopping
//! counter behind B (DESIGN §3.2).

use serde::{Deserialize, Serialize};

use super::geometry::Region;
use crate::particles::{ParticleKind, Particles};

/// Surface elevations η (m, relative to still water) at every `x` of `gauges` by the strip-volume
/// gauge, in one pass over the particles: the water area of the fluid particles in |x_i − x| < w/2
/// (each standing for `area_per_particle`) over w, minus the still-water depth. Written into `out`.
pub fn strip_elevations(
    particles: &Particles,
    gauges: &[f64],
    width: f64,
    area_per_particle: f64,
    depth: f64,
    out: &mut Vec<f64>,
) {
    let half = 0.5 * width;
    let mut counts = vec![0usize; gauges.len()];
    for (&xi, &k) in particles.x.iter().zip(&particles.kind) {
        if k == ParticleKind::Fluid {
            for (count, &g) in counts.iter_mut().zip(gauges) {
                if (xi - g).abs() < half {
                    *count += 1;
                }
            }
        }
    }
    out.clear();
    out.extend(
        counts
            .iter()
            .map(|&c| c as f64 * area_per_particle / width - depth),
    );
}

/// Surface elevations η (m) at every `x` of `gauges` by the hat-weighted strip gauge: each fluid
/// particle's area counts with the weight max(0, 1 − |x_i − x| / w), over w (the weight's
/// integral), minus the still-water depth. Written into `out`.
///
/// The box of [`strip_elevations`] jumps by a particle's area over w whenever a particle crosses
/// one of its edges, and a wave's orbital motion moves whole columns of h / l0 particles across
/// them, so its noise does not shrink with l0 (about 6.6 mm rms for a 16 mm wave at both
/// l0 = 0.02 and 0.01 m with w = 5 l0). Under the hat a particle's weight changes in proportion
/// to its displacement, and the reading follows the water's motion smoothly.
pub fn hat_elevations(
    particles: &Particles,
    gauges: &[f64],
    half_width: f64,
    area_per_particle: f64,
    depth: f64,
    out: &mut Vec<f64>,
) {
    let mut sums = vec![0.0f64; gauges.len()];
    for (&xi, &k) in particles.x.iter().zip(&particles.kind) {
        if k == ParticleKind::Fluid {
            for (sum, &g) in sums.iter_mut().zip(gauges) {
                let d = (xi - g).abs();
                if d < half_width {
                    *sum += 1.0 - d / half_width;
                }
            }
        }
    }
    out.clear();
    out.extend(
        sums.iter()
            .map(|&s| s * area_per_particle / half_width - depth),
    );
}

/// Surface elevation η (m) at `x` by the top-particle gauge: the highest fluid particle centre in
/// |x_i − x| < l0/2 minus the still-water level (the top row starts at y = depth); −depth when the
/// column is dry.
pub fn top_particle_elevation(particles: &Particles, x: f64, l0: f64, depth: f64) -> f64 {
    let half = 0.5 * l0;
    particles
        .x
        .iter()
        .zip(&particles.y)
        .zip(&particles.kind)
        .filter(|&((&xi, _), &k)| k == ParticleKind::Fluid && (xi - x).abs() < half)
        .map(|((_, &yi), _)| yi)
        .fold(0.0, f64::max)
        - depth
}

/// Centred moving average over `window` samples (odd; shortened at the ends).
pub fn smooth(signal: &[f64], window: usize) -> Vec<f64> {
    let half = window / 2;
    let n = signal.len();
    let mut prefix = Vec::with_capacity(n + 1);
    prefix.push(0.0);
    for &v in signal {
        prefix.push(prefix.last().unwrap() + v);
    }
    (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(half), (i + half + 1).min(n));
            (prefix[b] - prefix[a]) / (b - a) as f64
        })
        .collect()
}

/// One crest seen by a gauge.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Crest {
    /// Arrival time (s): the zero up-crossing before the crest, linearly interpolated, which does not
    /// depend on the crest's height; the threshold crossing for a first crest out of still water.
    pub arrival: f64,
    /// Time of the crest's maximum (s).
    pub time: f64,
    /// Crest elevation (m).
    pub elevation: f64,
    /// Lowest elevation since the previous crest (or the start) (m): the trough before the crest.
    pub trough_before: f64,
    /// Time of that trough (s).
    pub trough_time: f64,
    /// Whether a trough was seen before this crest (false for a first crest into still water).
    pub has_trough: bool,
}

/// Counts wave crests in `eta(t)` (m) with threshold θ > 0.
///
/// **Definition of a crest (and of d).** The counter starts armed. A crest is counted when the
/// surface, while armed, rises through +θ; the counter is then disarmed and re-armed only when the
/// surface falls below 0 (the still-water level). So every wave whose crest exceeds θ counts once,
/// noise around θ cannot count twice, a still (or merely noisy, |η| < θ) surface gives no crest, and
/// a last wave counts only if its rising front has reached +θ before the end of the signal. The
/// crest's maximum is the largest η before the re-arming (or the end).
pub fn crests(times: &[f64], eta: &[f64], threshold: f64) -> Vec<Crest> {
    let mut out: Vec<Crest> = Vec::new();
    let mut armed = true;
    let (mut trough, mut trough_time, mut seen_trough) = (f64::INFINITY, 0.0, false);
    let mut up_crossing: Option<f64> = None;
    for k in 0..eta.len() {
        let (t, e) = (times[k], eta[k]);
        if armed {
            if e < trough {
                (trough, trough_time) = (e, t);
            }
            if e < 0.0 {
                seen_trough = true;
                up_crossing = None;
            } else if k > 0 && eta[k - 1] < 0.0 {
                let (t0, e0) = (times[k - 1], eta[k - 1]);
                up_crossing = Some(t0 + (0.0 - e0) / (e - e0) * (t - t0));
            }
            if e >= threshold {
                let arrival = if let Some(zero) = up_crossing {
                    zero
                } else if k > 0 && eta[k - 1] < threshold {
                    let (t0, e0) = (times[k - 1], eta[k - 1]);
                    t0 + (threshold - e0) / (e - e0) * (t - t0)
                } else {
                    t
                };
                out.push(Crest {
                    arrival,
                    time: t,
                    elevation: e,
                    trough_before: trough,
                    trough_time,
                    has_trough: seen_trough,
                });
                armed = false;
            }
        } else if e < 0.0 {
            armed = true;
            (trough, trough_time, seen_trough) = (e, t, true);
        } else if let Some(last) = out.last_mut()
            && e > last.elevation
        {
            last.elevation = e;
            last.time = t;
        }
    }
    out
}

/// The fastest a crest of height up to `height` (m) can travel in water of `depth` (m): the
/// solitary wave's √(g (h + H)) (the amplitude-corrected long-wave speed, above every shallow-water
/// crest's), or the linear phase speed `c_linear` (m/s) where that is larger (deeper water).
pub fn fastest_crest_speed(depth: f64, height: f64, gravity: f64, c_linear: f64) -> f64 {
    (gravity * (depth + height)).sqrt().max(c_linear)
}

/// How a gauge's elevation series becomes crests: smoothing, the crest counter and the
/// plausibility of each crest's arrival. One rule for every gauge of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrestRule {
    /// Samples of the centred moving average (odd).
    pub window: usize,
    /// Threshold θ of [`crests`] (m).
    pub threshold: f64,
    /// The fastest a crest of the paddle's wave travels (m/s), [`fastest_crest_speed`].
    pub c_fast: f64,
    /// Allowance (s) for the smoothing, which can move an up-crossing earlier by half its window.
    pub slack: f64,
}

impl CrestRule {
    /// The rule of the flume for a wave of period `period` (s) and piston-theory height
    /// `height` (m) in water of `depth` (m) at spacing `l0` (m), sampled every `interval` (s):
    /// smoothing over T/8, θ = max(H/4, l0/2), c_fast for that height.
    pub fn for_wave(
        period: f64,
        height: f64,
        depth: f64,
        l0: f64,
        (gravity, c_linear, interval): (f64, f64, f64),
    ) -> Self {
        let window = (period / 8.0 / interval).round() as usize | 1;
        Self {
            window,
            threshold: (0.25 * height).max(0.5 * l0),
            c_fast: fastest_crest_speed(depth, height, gravity, c_linear),
            slack: (window / 2) as f64 * interval,
        }
    }

    /// The crests of `eta` (m) at `times` (s) seen by a gauge at distance `x` (m) from the
    /// paddle, split into those that can have come from the paddle and those that arrived too
    /// early to be a wave of it.
    ///
    /// The paddle starts at t = 0, so a crest's zero up-crossing cannot reach x before
    /// t_first = x / c_fast − slack. The counter of [`crests`] therefore starts at t_first, and
    /// what it would have counted before is listed apart: a start-up disturbance of the particles
    /// (in an empty flume at l0 = 0.01 m, A = 0.01 m, T = 1.5 s: a 6 mm bump at x = 4.9 m at
    /// 1.62 s, 3 m/s, where √(g (h + H)) = 1.46 m/s), reported, never counted. Starting the
    /// counter there, rather than dropping early crests afterwards, keeps a disturbance that
    /// never falls below still water from swallowing the first real crest. A surface already
    /// above θ at t_first belongs to what came before: that crest is early too.
    pub fn crests(&self, times: &[f64], eta: &[f64], x: f64) -> (Vec<Crest>, Vec<Crest>) {
        let smoothed = smooth(eta, self.window);
        let first = times.partition_point(|&t| t < x / self.c_fast - self.slack);
        let mut early = crests(&times[..first], &smoothed[..first], self.threshold);
        let mut kept = crests(&times[first..], &smoothed[first..], self.threshold);
        if smoothed.get(first).is_some_and(|&e| e >= self.threshold) && !kept.is_empty() {
            early.push(kept.remove(0));
        }
        (kept, early)
    }
}

/// Wave celerity (m/s) from the travel of crest maxima over `distance` (m) from one gauge's
/// crests to the next one's, matched by order; `None` without a plausible pair.
///
/// A pair is plausible if its speed lies within (`lowest`, `highest`): a long, low wave's
/// crest is broad, and the time of its smoothed maximum can shift by a good part of the travel
/// time (case 7 of the study, T = 3 s: 0.39 s over 1 m, 2.6 m/s, where no wave in 0.2 m of water
/// exceeds √(1.78 g h) = 1.9 m/s). Such pairs are left out rather than averaged in.
pub fn crest_celerity(
    first: &[Crest],
    second: &[Crest],
    distance: f64,
    (lowest, highest): (f64, f64),
) -> Option<f64> {
    let travel: Vec<f64> = first
        .iter()
        .zip(second)
        .map(|(c1, c2)| c2.time - c1.time)
        .filter(|&dt| dt > 0.0 && distance / dt >= lowest && distance / dt <= highest)
        .collect();
    (!travel.is_empty()).then(|| distance / (travel.iter().sum::<f64>() / travel.len() as f64))
}

/// A least-squares fit of a gauge's elevation at the forcing frequency and its second harmonic:
/// η(t) ≈ η̄ + a₁ cos ωt + b₁ sin ωt + a₂ cos 2ωt + b₂ sin 2ωt over a window, ω = 2π/T.
///
/// Beside the crest-to-trough height it gives a height that the gauge's noise hardly moves (the
/// noise spreads over all frequencies, the fit keeps one), the noise itself (the residual) and the
/// wave's nonlinearity (the second harmonic).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct HarmonicFit {
    /// Start of the window (s).
    pub from: f64,
    /// End of the window (s).
    pub to: f64,
    /// Samples in the window.
    pub samples: usize,
    /// Mean level η̄ (m).
    pub mean: f64,
    /// Height of the first harmonic, 2 √(a₁² + b₁²) (m).
    pub height: f64,
    /// Amplitude of the second harmonic over that of the first, √(a₂² + b₂²) / √(a₁² + b₁²).
    pub second_harmonic_ratio: f64,
    /// RMS of what the fit leaves (m): the gauge's noise and any other frequency.
    pub residual_rms: f64,
    /// Phase φ of the first harmonic (rad, in (−π, π]): a₁ cos ωt + b₁ sin ωt = A cos(ωt − φ).
    /// A wave cos(kx − ωt) has φ = kx: its growth along the flume gives k. 0 in results stored
    /// before it was reported.
    #[serde(default)]
    pub phase: f64,
}

/// The first harmonics of the wave travelling away from the paddle (incident, +x) and of the one
/// travelling back (reflected), from two gauges' fits over the same window (Goda & Suzuki 1976):
/// with the complex amplitude Z = (H/2) e^{iφ} of each fit (η = Re Z e^{−iωt}),
/// Z_j = I e^{ikx_j} + R e^{−ikx_j} at x_1, x_2 is solved for I and R. `k` (1/m) is the wave
/// number; `None` when the gauges stand near a multiple of half a wavelength apart
/// (|sin kΔx| < 0.1), where the two readings cannot tell the waves apart.
///
/// Returns (I, R) as [real, imaginary] (m); |I| and |R| are the amplitudes, |R| / |I| the
/// reflection coefficient there.
pub fn incident_and_reflected(
    first: (&HarmonicFit, f64),
    second: (&HarmonicFit, f64),
    k: f64,
) -> Option<([f64; 2], [f64; 2])> {
    let ((f1, x1), (f2, x2)) = (first, second);
    let sine = (k * (x2 - x1)).sin();
    if sine.abs() < 0.1 {
        return None;
    }
    let z = |f: &HarmonicFit| {
        let (s, c) = f.phase.sin_cos();
        [0.5 * f.height * c, 0.5 * f.height * s]
    };
    let mul = |a: [f64; 2], b: [f64; 2]| [a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0]];
    let turn = |angle: f64| {
        let (s, c) = angle.sin_cos();
        [c, s]
    };
    let (z1, z2) = (z(f1), z(f2));
    // det = e^{ik(x1 − x2)} − e^{ik(x2 − x1)} = −2i sin kΔx; 1/det = i / (2 sin kΔx).
    let over_det = |v: [f64; 2]| [-v[1] / (2.0 * sine), v[0] / (2.0 * sine)];
    let i = mul(z1, turn(-k * x2));
    let i2 = mul(z2, turn(-k * x1));
    let r = mul(z2, turn(k * x1));
    let r2 = mul(z1, turn(k * x2));
    Some((
        over_det([i[0] - i2[0], i[1] - i2[1]]),
        over_det([r[0] - r2[0], r[1] - r2[1]]),
    ))
}

/// Fits [`HarmonicFit`] to the samples of `eta` (m) at `times` (s) within [`from`, `to`] for the
/// period `period` (s); `None` when the window is shorter than one period (too little to tell a
/// wave from the mean) or holds fewer than 10 samples.
pub fn harmonic_fit(
    times: &[f64],
    eta: &[f64],
    period: f64,
    from: f64,
    to: f64,
) -> Option<HarmonicFit> {
    if to - from < period - 1e-9 {
        return None;
    }
    let omega = 2.0 * std::f64::consts::PI / period;
    let basis = |t: f64| {
        let (s1, c1) = (omega * t).sin_cos();
        let (s2, c2) = (2.0 * omega * t).sin_cos();
        [1.0, c1, s1, c2, s2]
    };
    let mut normal = [[0.0f64; 5]; 5];
    let mut rhs = [0.0f64; 5];
    let mut samples = 0usize;
    for (&t, &e) in times.iter().zip(eta) {
        if t < from - 1e-9 || t > to + 1e-9 {
            continue;
        }
        let f = basis(t);
        for r in 0..5 {
            rhs[r] += f[r] * e;
            for c in 0..5 {
                normal[r][c] += f[r] * f[c];
            }
        }
        samples += 1;
    }
    if samples < 10 {
        return None;
    }
    let x = solve_small(normal, rhs)?;
    let mut residual = 0.0;
    for (&t, &e) in times.iter().zip(eta) {
        if t < from - 1e-9 || t > to + 1e-9 {
            continue;
        }
        let f = basis(t);
        let fitted: f64 = f.iter().zip(&x).map(|(a, b)| a * b).sum();
        residual += (e - fitted).powi(2);
    }
    let first = x[1].hypot(x[2]);
    Some(HarmonicFit {
        from,
        to,
        samples,
        mean: x[0],
        height: 2.0 * first,
        second_harmonic_ratio: if first > 0.0 {
            x[3].hypot(x[4]) / first
        } else {
            0.0
        },
        residual_rms: (residual / samples as f64).sqrt(),
        phase: x[2].atan2(x[1]),
    })
}

/// Solves a small symmetric positive definite system by Gaussian elimination with partial
/// pivoting; `None` if it is singular to working precision (a pivot below 10⁻¹² of the
/// matrix's largest entry).
pub(crate) fn solve_small<const N: usize>(
    mut a: [[f64; N]; N],
    mut b: [f64; N],
) -> Option<[f64; N]> {
    let scale = a.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
    for k in 0..N {
        let pivot = (k..N).max_by(|&i, &j| a[i][k].abs().total_cmp(&a[j][k].abs()))?;
        let largest = a[pivot][k].abs();
        if largest.is_nan() || largest <= 1e-12 * scale {
            return None;
        }
        a.swap(k, pivot);
        b.swap(k, pivot);
        let (pivot_row, pivot_b) = (a[k], b[k]);
        for (row, bi) in a.iter_mut().zip(b.iter_mut()).skip(k + 1) {
            let f = row[k] / pivot_row[k];
            for (aij, akj) in row[k..].iter_mut().zip(&pivot_row[k..]) {
                *aij -= f * akj;
            }
            *bi -= f * pivot_b;
        }
    }
    let mut x = [0.0; N];
    for k in (0..N).rev() {
        let s: f64 = (k + 1..N).map(|j| a[k][j] * x[j]).sum();
        x[k] = (b[k] - s) / a[k][k];
    }
    Some(x)
}

/// Tracks which fluid particles have entered the reservoir region and when.
#[derive(Debug, Clone)]
pub struct OvertoppingCounter {
    region: Region,
    entered: Vec<bool>,
    /// Entry times (s), in order: B(t) is the number of entries up to t.
    pub entries: Vec<f64>,
}

impl OvertoppingCounter {
    /// A counter for `particles` (indexed by their stable id).
    pub fn new(region: Region, particles: &Particles) -> Self {
        let max_id = particles
            .id
            .iter()
            .copied()
            .max()
            .map_or(0, |m| m as usize + 1);
        Self {
            region,
            entered: vec![false; max_id],
            entries: Vec::new(),
        }
    }

    /// Records the fluid particles inside the region at time `t` that were never there before.
    pub fn observe(&mut self, t: f64, particles: &Particles) {
        for i in 0..particles.len() {
            if particles.kind[i] == ParticleKind::Fluid
                && self.region.contains(particles.x[i], particles.y[i])
            {
                let id = particles.id[i] as usize;
                if !self.entered[id] {
                    self.entered[id] = true;
                    self.entries.push(t);
                }
            }
        }
    }

    /// B: distinct particles that have entered so far.
    pub fn count(&self) -> usize {
        self.entries.len()
    }

    /// B(t) for each of `times`.
    pub fn series(&self, times: &[f64]) -> Vec<usize> {
        times
            .iter()
            .map(|&t| self.entries.partition_point(|&e| e <= t))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn celerity_leaves_out_implausible_crest_pairs() {
        let crest = |time: f64| Crest {
            arrival: time,
            time,
            elevation: 0.05,
            trough_before: -0.05,
            trough_time: time - 1.0,
            has_trough: true,
        };
        let bounds = (0.7, 1.9);
        // Two pairs at 1.5 and 1.6 m/s over 1 m: the mean travel time gives the celerity.
        let g1 = [crest(2.0), crest(5.0)];
        let g2 = [crest(2.0 + 1.0 / 1.5), crest(5.0 + 1.0 / 1.6)];
        let c = crest_celerity(&g1, &g2, 1.0, bounds).unwrap();
        let expected = 1.0 / ((1.0 / 1.5 + 1.0 / 1.6) / 2.0);
        assert!((c - expected).abs() < 1e-12, "{c} against {expected}");
        // A pair at 2.6 m/s (a broad crest's maximum shifted) is left out; the other decides.
        let g2 = [crest(2.0 + 1.0 / 2.6), crest(5.0 + 1.0 / 1.6)];
        let c = crest_celerity(&g1, &g2, 1.0, bounds).unwrap();
        assert!((c - 1.6).abs() < 1e-12, "{c}");
        // Only implausible pairs (too fast, too slow, backwards) or none: no measured celerity.
        let g2 = [crest(2.0 + 1.0 / 2.6), crest(5.0 + 1.0 / 0.5)];
        assert_eq!(crest_celerity(&g1, &g2, 1.0, bounds), None);
        assert_eq!(crest_celerity(&g1, &[crest(1.0)], 1.0, bounds), None);
        assert_eq!(crest_celerity(&g1, &[], 1.0, bounds), None);
    }

    fn sine(periods: f64, amplitude: f64, period: f64, dt: f64) -> (Vec<f64>, Vec<f64>) {
        let n = (periods * period / dt).round() as usize;
        let t: Vec<f64> = (0..=n).map(|k| k as f64 * dt).collect();
        let e = t
            .iter()
            .map(|&t| amplitude * (2.0 * PI * t / period).sin())
            .collect();
        (t, e)
    }

    #[test]
    fn harmonic_fit_recovers_a_known_wave_under_noise() {
        // A Stokes-like wave of height 20 mm, second harmonic 10 % of the first, mean +1 mm,
        // plus a deterministic pseudo-noise of ±3 mm at no particular frequency.
        let (period, a1, a2) = (1.5, 0.010, 0.001);
        let omega = 2.0 * PI / period;
        let t: Vec<f64> = (0..800).map(|k| k as f64 * 0.01).collect();
        let mut state = 12345u64;
        let eta: Vec<f64> = t
            .iter()
            .map(|&t| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let noise = ((state >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.006;
                0.001 + a1 * (omega * t - 0.3).cos() + a2 * (2.0 * omega * t + 0.2).cos() + noise
            })
            .collect();
        let fit = harmonic_fit(&t, &eta, period, 1.0, 7.0).unwrap();
        assert!((fit.height - 0.020).abs() < 0.0005, "{fit:?}");
        assert!((fit.second_harmonic_ratio - 0.1).abs() < 0.03, "{fit:?}");
        assert!((fit.mean - 0.001).abs() < 0.0003, "{fit:?}");
        // The residual is the noise: uniform on ±3 mm has an rms of 3/√3 = 1.73 mm.
        assert!(
            (fit.residual_rms - 0.003 / 3f64.sqrt()).abs() < 0.0002,
            "{fit:?}"
        );
        assert_eq!(fit.samples, 601);
        // a₁ cos ωt + b₁ sin ωt = A cos(ωt − φ) with the wave's cos(ωt − 0.3): φ = 0.3.
        assert!((fit.phase - 0.3).abs() < 0.03, "{fit:?}");
        // Crest to trough reads the noise too: more than the wave's 2 (a1 + a2) = 22 mm.
        let c = crests(&t, &eta, 0.005);
        let ctt = c
            .iter()
            .filter(|c| c.has_trough)
            .map(|c| c.elevation - c.trough_before);
        assert!(ctt.fold(0.0, f64::max) > 0.023);
        // Less than one period is no fit.
        assert!(harmonic_fit(&t, &eta, period, 1.0, 2.0).is_none());
        // Samples that cannot tell the harmonics apart (all at one time) are no fit either.
        let same = vec![0.5; 50];
        assert!(harmonic_fit(&same, &eta[..50], period, 0.0, 2.0).is_none());
    }

    #[test]
    fn crests_faster_than_any_wave_are_early() {
        // The empty-flume case of the regression: 0.2 m deep, H = 16 mm, T = 1.5 s, l0 = 0.01 m.
        let rule = CrestRule::for_wave(1.5, 0.016, 0.2, 0.01, (9.81, 1.27, 0.01));
        assert!((rule.c_fast - (9.81f64 * 0.216).sqrt()).abs() < 1e-12 && rule.c_fast < 1.46);
        assert_eq!((rule.window, rule.threshold), (19, 0.005));
        // At x = 4.9 m a bump of 8 mm at 1.6 s (3 m/s: no wave of the paddle), then the wave
        // train arriving at 3.6 s (1.36 m/s).
        let t: Vec<f64> = (0..800).map(|k| k as f64 * 0.01).collect();
        let eta: Vec<f64> = t
            .iter()
            .map(|&t| {
                let bump = 0.008 * (-((t - 1.6) / 0.1).powi(2)).exp();
                let wave = if t > 3.6 {
                    0.008 * (2.0 * PI * (t - 3.6) / 1.5).sin()
                } else {
                    0.0
                };
                bump + wave
            })
            .collect();
        let (kept, early) = rule.crests(&t, &eta, 4.9);
        assert_eq!(early.len(), 1, "{early:?}");
        assert!((early[0].time - 1.6).abs() < 0.02, "{early:?}");
        assert_eq!(kept.len(), 3, "{kept:?}");
        assert!(kept[0].arrival >= 4.9 / rule.c_fast - rule.slack);
        // The same wave seen at 1 m: nothing is early there once the bump is gone.
        let wave_only: Vec<f64> = t
            .iter()
            .map(|&t| {
                if t > 0.8 {
                    0.008 * (2.0 * PI * (t - 0.8) / 1.5).sin()
                } else {
                    0.0
                }
            })
            .collect();
        let (kept, early) = rule.crests(&t, &wave_only, 1.0);
        assert!(early.is_empty() && kept.len() == 5, "{kept:?} {early:?}");
    }

    #[test]
    fn a_still_surface_has_no_crest() {
        let t: Vec<f64> = (0..1000).map(|k| k as f64 * 0.01).collect();
        assert!(crests(&t, &vec![0.0; 1000], 0.01).is_empty());
        // Noise below the threshold does not count either.
        let noise: Vec<f64> = (0..1000)
            .map(|k| 0.009 * ((k * 7919) % 13) as f64 / 13.0 - 0.004)
            .collect();
        assert!(crests(&t, &noise, 0.01).is_empty());
    }

    #[test]
    fn whole_and_partial_waves() {
        // 3.2 periods of a sine starting upward: crests at T/4, 5T/4, 9T/4 and the rising start of a
        // fourth that at 3.2 T has reached sin(0.4π) = 0.95 of the amplitude: counted (it passed θ).
        let (t, e) = sine(3.2, 0.05, 2.0, 0.01);
        let c = crests(&t, &e, 0.02);
        assert_eq!(c.len(), 4);
        assert!((c[0].time - 0.5).abs() < 0.011 && (c[0].elevation - 0.05).abs() < 1e-4);
        assert!(!c[0].has_trough && c[1].has_trough);
        assert!((c[1].trough_before + 0.05).abs() < 1e-4 && (c[1].trough_time - 1.5).abs() < 0.011);
        // A first crest out of still water arrives where it crosses θ: t = asin(0.4) T / 2π; later
        // ones at their zero up-crossing, t = k T.
        let expected = (0.4f64).asin() * 2.0 / (2.0 * PI);
        assert!((c[0].arrival - expected).abs() < 1e-3, "{}", c[0].arrival);
        assert!((c[1].arrival - 2.0).abs() < 1e-9 && (c[2].arrival - 4.0).abs() < 1e-9);
        // Ending at 3.03 T the last wave has risen only to sin(0.06π) = 0.19 A < θ: not counted.
        let (t, e) = sine(3.03, 0.05, 2.0, 0.01);
        assert_eq!(crests(&t, &e, 0.02).len(), 3);
    }

    #[test]
    fn noise_at_the_threshold_counts_once() {
        // A crest that wobbles around θ several times before falling below 0 is one crest.
        let e = [
            0.0, 0.011, 0.009, 0.0105, 0.0095, 0.012, 0.005, -0.001, 0.011, -0.002,
        ];
        let t: Vec<f64> = (0..e.len()).map(|k| k as f64).collect();
        let c = crests(&t, &e, 0.01);
        assert_eq!(c.len(), 2);
        assert_eq!(c[0].elevation, 0.012);
        assert_eq!(c[0].time, 5.0);
    }

    #[test]
    fn smoothing_keeps_the_mean_and_damps_noise() {
        let s = smooth(&[0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0], 3);
        assert!((s[2] - 2.0 / 3.0).abs() < 1e-12 && (s[3] - 1.0 / 3.0).abs() < 1e-12);
        assert!((s[0] - 0.5).abs() < 1e-12);
        assert_eq!(smooth(&[2.0; 5], 5), vec![2.0; 5]);
    }

    #[test]
    fn overtopping_counts_distinct_particles_once() {
        let mut p = Particles::new();
        p.push(1.0, 0.1, ParticleKind::Fluid, 0);
        p.push(1.0, 0.1, ParticleKind::Fluid, 0);
        p.push(5.5, 0.3, ParticleKind::Wall, 0);
        let region = Region {
            x_min: 5.0,
            x_max: 6.0,
            y_min: 0.2,
        };
        let mut counter = OvertoppingCounter::new(region, &p);
        counter.observe(0.0, &p);
        assert_eq!(counter.count(), 0, "walls never count");
        // Particle 0 jumps in, leaves, comes back: one entry. Particle 1 enters later.
        (p.x[0], p.y[0]) = (5.5, 0.25);
        counter.observe(1.0, &p);
        (p.x[0], p.y[0]) = (4.9, 0.25);
        counter.observe(2.0, &p);
        (p.x[0], p.y[0]) = (5.1, 0.21);
        (p.x[1], p.y[1]) = (5.9, 0.5);
        counter.observe(3.0, &p);
        // On the region's floor (y = y_min) is not inside; outside particles never count.
        p.kind[1] = ParticleKind::Outside;
        counter.observe(4.0, &p);
        assert_eq!(counter.entries, vec![1.0, 3.0]);
        assert_eq!(
            counter.series(&[0.5, 1.0, 2.5, 3.0, 9.0]),
            vec![0, 1, 1, 2, 2]
        );
    }
}
