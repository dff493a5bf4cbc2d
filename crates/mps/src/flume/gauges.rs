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
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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
