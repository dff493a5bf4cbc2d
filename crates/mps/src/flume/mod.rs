//! The numerical wave flume (DESIGN §3): a piston wave maker, a breakwater, surface gauges and the
//! overtopping counter around the MPS [`Simulation`].
//!
//! [`FlumeCase`] says what to run, [`FlumeRun`] runs it and [`FlumeRun::result`] measures it:
//! * **Gauges.** Two wave gauges at 0.2 x_t and 0.4 x_t (1 m and 2 m for the study's toe at
//!   x_t = 5 m: close to the paddle, where the MPS wave has lost least to numerical damping) and
//!   the toe gauge at x_t − 0.1 m. Each reads the strip-volume elevation, the smoother of the two
//!   gauges of DESIGN §3.2, with a hat weight 1 − |x_i − x_g| / w of half-width w = 5 l0
//!   ([`gauges::hat_elevations`]; the box |x_i − x_g| < w/2 of `numerics.4` jumps as particle
//!   columns cross its edges, a noise of about 6 mm rms under a 16 mm wave at any l0, against
//!   0.2 mm for the hat: the `strip_gauge_reads_a_known_surface` test). The box's and the
//!   top-particle elevations are written beside it in the series. Sampled every
//!   [`SAMPLE_INTERVAL`] and smoothed by a centred moving average over T/8 before the analysis.
//! * **Windows.** A wave gauge at x_g measures until the reflection of the first crest that reached
//!   the toe gauge (at x_toe, time t_toe) can be back from the reflector x_r (the toe; the end wall
//!   without structure): t_end = t_toe + (2 x_r − x_toe − x_g)/c_max, with c_max = max(√(1.78 g h),
//!   C_linear), the speed of a solitary wave at the breaking limit H = 0.78 h, faster than any wave
//!   in the flume. Without a crest at the toe, t_end = (2 x_r − x_g)/c_max. Earlier, smaller ramp
//!   waves (below the crest threshold) reflect too, but are too small to matter.
//! * **H** is the mean crest-to-trough height of the crests in the wave gauges' windows that have a
//!   trough before them, taking only those whose trough left the paddle after the ramp when there
//!   are any. **C** is the gauge distance over the mean travel time of the same crests' maxima
//!   (matched by order) from g1 to g2, leaving out pairs whose speed lies outside
//!   [C_linear / 2, c_max] ([`gauges::crest_celerity`]), and L = C T. (Zero up-crossings were
//!   tried first: they move with the slow drift of the mean level at a gauge and gave L 15 % long
//!   on the gentle-wave test.)
//!   Where no such wave exists the theory's value is used and the result says so (`h_measured`,
//!   `c_measured`). Beside it, `H_harmonic` is the height of a least-squares fit at the forcing
//!   frequency (and its second harmonic) to the unsmoothed strip elevation of each wave gauge, from
//!   the arrival of the first post-ramp wave (ramp end + x / c_g) to the end of the gauge's
//!   window ([`gauges::harmonic_fit`]); its residual is the gauge's noise in that run.
//! * **d** is the number of crests at the toe gauge over the whole run (definition in
//!   [`gauges::crests`]), with the threshold θ = max(H_piston / 4, l0 / 2). At every gauge a crest
//!   whose up-crossing arrives before x / √(g (h + H_piston)) (less half the smoothing window),
//!   faster than any crest of the paddle's wave can travel, is a start-up disturbance: it is
//!   listed as `early_crests` and not counted ([`gauges::CrestRule::crests`]).
//! * **B** counts the distinct fluid particles that entered the reservoir (above its floor, behind the
//!   crest); Q = (B/d)(V/n_w), and Q = Q/HL = 0 with a flag when B or d is 0.
//!
//! ## Gauge noise, measured
//!
//! The particles' disorder is noise on every gauge. Against a known surface (the
//! `strip_gauge_reads_a_known_surface` test: a 16 mm linear wave carried by jittered lattice
//! particles) the hat gauge leaves 0.2 mm rms and reads H to 1 %, the box 5.7–6.2 mm and a
//! crest-to-trough H 15–30 % high, at l0 = 0.02, 0.01 and 0.005 m alike. In the solver's own runs
//! (`numerics.5`, the empty flume with A = 0.01 m, T = 1.5 s over the fit window, and the toe
//! gauge before the first wave can arrive) the floor is higher, the particles' own motion:
//!
//! | l0 | hat: fit residual at 1 / 2 m, still surface (toe, std) | box, the same |
//! |---|---|---|
//! | 0.02 m | 3.6 / 2.9 mm, 2.7 mm | 5.6 / 5.9 mm, 4.8 mm |
//! | 0.01 m | 2.1 / 1.5 mm, 2.0 mm | 4.2 / 3.9 mm, 2.8 mm |
//!
//! So a crest-to-trough H of a wave below about 4 floors (10–15 mm at these spacings) is mostly
//! noise; `H_harmonic` is the steadier figure there. The crest threshold θ = max(H/4, l0/2) sits
//! at 1–2 noise floors for small waves, which is why the toe gauge also needs its arrival rule.
//! Case 8 (H ≈ 95 mm at l0 = 0.02 m) leaves 6.7–7.5 mm (hat) and 8.5–9.3 mm (box) at 1 m, with
//! a second-harmonic ratio of 0.28–0.39: that wave is steep and shallow (Ursell number
//! H L² / h³ ≈ 260), a cnoidal wave, whose higher harmonics are real.

pub mod absorption;
pub mod audit;
pub mod gauges;
pub mod geometry;
pub mod result;
pub mod spec;
pub mod wavemaker;

use std::time::Instant;

pub use geometry::{FlumeGeometry, Region};
pub use result::FlumeResult;
pub use spec::{
    BreakwaterKind, BreakwaterSpec, FlumeCase, FlumeSpec, MeasurementSpec, SolverSpec, WaveSpec,
    paper_wave_cases,
};
pub use wavemaker::PistonWaveMaker;

use crate::error::Result;
use crate::particles::ParticleKind;
use crate::scenario::{BoundaryMotion, Scenario};
use crate::simulation::Simulation;
use crate::stats::Spread;
use absorption::{Absorber, SteeredPaddle};
use gauges::{
    CrestRule, OvertoppingCounter, crest_celerity, harmonic_fit, hat_elevations, strip_elevations,
    top_particle_elevation,
};
use result::{
    AbsorptionReport, GaugeReport, Overtopping, ParticleReport, PerWave, RunReport, SingleWindow,
    Structure, Waves,
};

/// The paddle's motion group, as the simulation indexes its motions.
const PADDLE_GROUP: usize = geometry::PADDLE as usize;

/// Interval of the gauge series (s).
pub const SAMPLE_INTERVAL: f64 = 0.01;

/// The toe gauge stands this far (m) seaward of the breakwater's toe.
pub const TOE_GAUGE_SETBACK: f64 = 0.1;

/// Breaking-limit wave height over depth, for the fastest wave speed of the windows.
const BREAKING_RATIO: f64 = 0.78;

/// The fastest wave of period `period` (s) in water of `depth` (m): a solitary wave at the
/// breaking limit, √((1 + 0.78) g h), or the linear celerity where that is faster (m/s).
fn fastest_wave(period: f64, depth: f64, gravity: f64) -> f64 {
    let c_linear = wavemaker::linear_wavelength(period, depth, gravity) / period;
    ((1.0 + BREAKING_RATIO) * gravity * depth)
        .sqrt()
        .max(c_linear)
}

/// Where the waves are first reflected (m): the breakwater's toe, or the end wall without one.
fn reflector(case: &FlumeCase) -> f64 {
    match case.breakwater.kind {
        BreakwaterKind::None => case.flume.length,
        _ => case.flume.breakwater_x,
    }
}

/// The circular mean, modulo `period`, of the `entries` (sorted times, s) from `from` on; `None`
/// when there are none or their phases cancel.
fn burst_phase(entries: &[f64], from: f64, period: f64) -> Option<f64> {
    let omega = 2.0 * std::f64::consts::PI / period;
    let (mut c, mut s) = (0.0, 0.0);
    for &e in &entries[entries.partition_point(|&e| e < from)..] {
        c += (omega * e).cos();
        s += (omega * e).sin();
    }
    (c.hypot(s) > 1e-9).then(|| s.atan2(c).rem_euclid(2.0 * std::f64::consts::PI) / omega)
}

/// The window start within half a `period` of `nominal` that puts `phase` (mod `period`) in the
/// middle of the window.
fn centred_start(nominal: f64, phase: f64, period: f64) -> f64 {
    let offset = (phase - 0.5 * period - nominal).rem_euclid(period);
    nominal
        + if offset >= 0.5 * period {
            offset - period
        } else {
            offset
        }
}

/// A surface gauge.
#[derive(Debug, Clone)]
pub struct Gauge {
    /// `g1`, `g2` or `toe`.
    pub name: &'static str,
    /// Position (m).
    pub x: f64,
}

/// The sampled time series of a run.
#[derive(Debug, Clone, Default)]
pub struct Series {
    /// Sample times (s).
    pub time: Vec<f64>,
    /// Strip-volume elevation of each gauge (m), hat-weighted (the gauge the analysis reads):
    /// `strip[g][k]`.
    pub strip: Vec<Vec<f64>>,
    /// The box strip's elevation of each gauge (m), the gauge of `numerics.4`, for comparison.
    pub boxed: Vec<Vec<f64>>,
    /// Top-particle elevation of each gauge (m).
    pub top: Vec<Vec<f64>>,
    /// Paddle position (m).
    pub paddle: Vec<f64>,
}

/// A flume experiment in progress.
#[derive(Debug)]
pub struct FlumeRun {
    case: FlumeCase,
    amplitude: f64,
    period: f64,
    geometry_info: GeometryInfo,
    simulation: Simulation,
    paddle: PistonWaveMaker,
    gauges: Vec<Gauge>,
    series: Series,
    counter: Option<OvertoppingCounter>,
    absorber: Option<Absorber>,
    next_sample: f64,
    wall_seconds: f64,
}

#[derive(Debug, Clone)]
struct GeometryInfo {
    reservoir: Option<Region>,
    area_per_particle: f64,
    fluid: usize,
    wall: usize,
    dummy: usize,
}

impl FlumeRun {
    /// Validates `case`, samples the flume and prepares the simulation.
    pub fn new(case: &FlumeCase) -> Result<Self> {
        case.validate()?;
        let (amplitude, period) = case.amplitude_period()?;
        let geometry = geometry::build(case)?;
        let counts = geometry.particles.counts();
        let paddle = PistonWaveMaker {
            amplitude,
            period,
            ramp_periods: case.wave.ramp_periods,
        };
        let geometry_info = GeometryInfo {
            reservoir: geometry.reservoir,
            area_per_particle: geometry.area_per_particle(),
            fluid: counts.fluid,
            wall: counts.wall,
            dummy: counts.dummy,
        };
        let counter = geometry
            .reservoir
            .map(|r| OvertoppingCounter::new(r, &geometry.particles));
        let x_t = case.flume.breakwater_x;
        let gauges = vec![
            Gauge {
                name: "g1",
                x: 0.2 * x_t,
            },
            Gauge {
                name: "g2",
                x: 0.4 * x_t,
            },
            Gauge {
                name: "toe",
                x: x_t - TOE_GAUGE_SETBACK,
            },
        ];
        let (motion, absorber): (Box<dyn BoundaryMotion>, _) = if case.wave.absorption {
            let params = &case.solver.params;
            let (h, g) = (case.flume.depth, params.gravity);
            let c_max = fastest_wave(period, h, g);
            let absorber = Absorber::new(
                &paddle,
                h,
                g,
                params.particle_spacing,
                2.0 * reflector(case) / c_max,
            );
            (Box::new(SteeredPaddle::new(paddle)), Some(absorber))
        } else {
            (Box::new(paddle), None)
        };
        let scenario = Scenario {
            particles: geometry.particles,
            domain: geometry.domain,
            motions: vec![motion],
        };
        // The particle cap on the count built (the spec passed it on its estimate).
        let simulation = Simulation::new(scenario, case.solver.params.clone())
            .map_err(spec::in_solver_section)?;
        let mut run = Self {
            case: case.clone(),
            amplitude,
            period,
            geometry_info,
            simulation,
            paddle,
            series: Series {
                strip: vec![Vec::new(); gauges.len()],
                boxed: vec![Vec::new(); gauges.len()],
                top: vec![Vec::new(); gauges.len()],
                ..Default::default()
            },
            gauges,
            counter,
            absorber,
            next_sample: 0.0,
            wall_seconds: 0.0,
        };
        run.sample();
        Ok(run)
    }

    /// The simulation (for frames and progress).
    pub fn simulation(&self) -> &Simulation {
        &self.simulation
    }

    /// The case being run.
    pub fn case(&self) -> &FlumeCase {
        &self.case
    }

    /// The gauges.
    pub fn gauges(&self) -> &[Gauge] {
        &self.gauges
    }

    /// The series sampled so far.
    pub fn series(&self) -> &Series {
        &self.series
    }

    /// B(t) at the series' sample times (zeros without a reservoir).
    pub fn b_series(&self) -> Vec<usize> {
        match &self.counter {
            Some(c) => c.series(&self.series.time),
            None => vec![0; self.series.time.len()],
        }
    }

    /// Runs to the case's end time, calling `observe` after every step; `observe` returning false
    /// stops the run with [`crate::MpsError::Cancelled`].
    pub fn run(&mut self, mut observe: impl FnMut(&FlumeRun) -> bool) -> Result<()> {
        let end = self.case.solver.end_time;
        let started = Instant::now();
        let outcome = loop {
            let time = self.simulation.time();
            if time >= end - 1e-12 {
                break Ok(());
            }
            if let Err(e) = self.simulation.step_toward(end) {
                break Err(e);
            }
            let t = self.simulation.time();
            // Serial measurements between two steps' parallel loops.
            crate::parallel::serial(|| {
                if let Some(counter) = &mut self.counter {
                    counter.observe(t, self.simulation.particles());
                }
                self.absorb();
                if t >= self.next_sample - 1e-12 {
                    self.sample();
                }
            });
            if !observe(self) {
                break Err(crate::MpsError::Cancelled { time: t });
            }
        };
        self.wall_seconds += started.elapsed().as_secs_f64();
        outcome
    }

    /// The paddle's position (m) now: its prescribed motion, plus the absorber's correction.
    fn paddle_position(&self) -> f64 {
        let t = self.simulation.time();
        self.simulation.motion(PADDLE_GROUP).displacement(t)[0]
    }

    /// Steers the paddle from the elevation in front of it, when it absorbs.
    fn absorb(&mut self) {
        let Some(absorber) = &mut self.absorber else {
            return;
        };
        let t = self.simulation.time();
        let x_p = self.simulation.motion(PADDLE_GROUP).displacement(t)[0];
        let width = absorber.gauge_offset();
        let gauge_x = x_p + width;
        let mut eta = Vec::with_capacity(1);
        hat_elevations(
            self.simulation.particles(),
            &[gauge_x],
            width,
            self.geometry_info.area_per_particle,
            self.case.flume.depth,
            &mut eta,
        );
        let correction = x_p - self.paddle.position(t);
        let v = absorber.velocity(&self.paddle, t, gauge_x, eta[0], correction);
        self.simulation.motion_mut(PADDLE_GROUP).steer(t, [v, 0.0]);
    }

    fn sample(&mut self) {
        let p = self.simulation.particles();
        let t = self.simulation.time();
        let (l0, h) = (
            self.case.solver.params.particle_spacing,
            self.case.flume.depth,
        );
        let width = 5.0 * l0;
        let area = self.geometry_info.area_per_particle;
        self.series.time.push(t);
        let xs: Vec<f64> = self.gauges.iter().map(|g| g.x).collect();
        let (mut strips, mut boxes) = (Vec::with_capacity(xs.len()), Vec::with_capacity(xs.len()));
        hat_elevations(p, &xs, width, area, h, &mut strips);
        strip_elevations(p, &xs, width, area, h, &mut boxes);
        for (g, ((&x, strip), boxed)) in xs.iter().zip(strips).zip(boxes).enumerate() {
            self.series.strip[g].push(strip);
            self.series.boxed[g].push(boxed);
            self.series.top[g].push(top_particle_elevation(p, x, l0, h));
        }
        self.series.paddle.push(self.paddle_position());
        self.next_sample = ((t / SAMPLE_INTERVAL).floor() + 1.0) * SAMPLE_INTERVAL;
    }

    /// The overtopping of each measured wave period (see [`PerWave`]), with `first_crest` the
    /// first counted crest's arrival at the toe gauge and `hl` the run's H L.
    fn per_wave(&self, first_crest: Option<f64>, hl: f64) -> PerWave {
        let m = self.case.measurement;
        let t = self.period;
        let (anchor, anchor_name) = match first_crest {
            Some(arrival) => (arrival, "toe crest"),
            // A validated case has a wave, so the estimate exists.
            None => (
                self.case.first_crest_estimate().unwrap_or(0.0),
                "linear theory",
            ),
        };
        let nominal = anchor - 0.25 * t + f64::from(m.skip_waves) * t;
        let end = self.simulation.time();
        let entries: &[f64] = self.counter.as_ref().map_or(&[], |c| &c.entries);
        // Centre the windows on the overtopping: the circular mean of the entry times (mod T) of
        // the measured part, half a period from the windows' edges, so that one wave's spill is
        // not cut in two. The first window moves by less than half a period from the nominal.
        let (first, anchor_name) = match burst_phase(entries, nominal - 0.5 * t, t) {
            Some(phase) => (centred_start(nominal, phase, t), "overtopping phase"),
            None => (nominal, anchor_name),
        };
        let entered_before = |time: f64| entries.partition_point(|&e| e < time);
        let b: Vec<usize> = (0..m.waves as usize)
            .map(|k| first + k as f64 * t)
            .take_while(|start| start + t <= end + 1e-9)
            .map(|start| entered_before(start + t) - entered_before(start))
            .collect();
        let area = self.geometry_info.area_per_particle;
        let volumes: Vec<f64> = b.iter().map(|&n| n as f64 * area).collect();
        let relative: Vec<f64> = volumes.iter().map(|v| v / hl).collect();
        PerWave {
            waves_requested: m.waves,
            skip_waves: m.skip_waves,
            waves: b.len(),
            period: t,
            first_window_start: first,
            anchor: anchor_name.to_string(),
            b,
            q: Spread::of(&volumes),
            q_over_hl: Spread::of(&relative),
            volumes,
        }
    }

    /// Measures the run so far (B, d, Q, H, L, C and the rest).
    pub fn result(&self) -> FlumeResult {
        let case = &self.case;
        let params = &case.solver.params;
        let (l0, h, g) = (params.particle_spacing, case.flume.depth, params.gravity);
        let (a, t) = (self.amplitude, self.period);
        let l_linear = wavemaker::linear_wavelength(t, h, g);
        let c_linear = l_linear / t;
        let h_piston = wavemaker::piston_wave_height(a, t, h, g);
        let rule = CrestRule::for_wave(t, h_piston, h, l0, (g, c_linear, SAMPLE_INTERVAL));
        let c_max = fastest_wave(t, h, g);
        let reflector = reflector(case);
        let time = &self.series.time;
        let ramp_end = case.wave.ramp_periods * t;
        let c_group = wavemaker::linear_group_velocity(t, h, g);
        let (all, early): (Vec<_>, Vec<_>) = self
            .gauges
            .iter()
            .zip(&self.series.strip)
            .map(|(gauge, strip)| rule.crests(time, strip, gauge.x))
            .unzip();
        let toe_x = self.gauges[2].x;
        let first_at_toe = all[2].first().map(|c| (c.arrival, toe_x));
        let mut reports = Vec::new();
        for (k, ((gauge, all), early_crests)) in self.gauges.iter().zip(all).zip(early).enumerate()
        {
            let window_end = match first_at_toe {
                _ if k == 2 => f64::INFINITY,
                Some((t_toe, x_toe)) => t_toe + (2.0 * reflector - x_toe - gauge.x) / c_max,
                None => (2.0 * reflector - gauge.x) / c_max,
            };
            reports.push(GaugeReport {
                name: gauge.name.to_string(),
                x: gauge.x,
                window_end: window_end.min(case.solver.end_time),
                crests: all.into_iter().filter(|c| c.time <= window_end).collect(),
                early_crests,
                harmonic: if k < 2 {
                    // From the arrival of the first full (post-ramp) wave, whose front travels
                    // at the group velocity, to the end of the gauge's window.
                    let from = ramp_end + gauge.x / c_group;
                    let to = window_end.min(case.solver.end_time);
                    harmonic_fit(time, &self.series.strip[k], t, from, to)
                } else {
                    None
                },
            });
        }
        // H from the wave gauges' crests with a trough before them.
        let mut heights: Vec<(f64, bool)> = Vec::new();
        for report in reports.iter().take(2) {
            for c in report.crests.iter().filter(|c| c.has_trough) {
                let ramped = c.trough_time - report.x / c_linear >= ramp_end;
                heights.push((c.elevation - c.trough_before, ramped));
            }
        }
        let full: Vec<f64> = heights.iter().filter(|h| h.1).map(|h| h.0).collect();
        let used: Vec<f64> = if full.is_empty() {
            heights.iter().map(|h| h.0).collect()
        } else {
            full
        };
        let h_measured = !used.is_empty();
        let wave_h = if h_measured {
            used.iter().sum::<f64>() / used.len() as f64
        } else {
            h_piston
        };
        let fits: Vec<_> = reports.iter().filter_map(|r| r.harmonic).collect();
        let mean_of = |f: fn(&gauges::HarmonicFit) -> f64| {
            (!fits.is_empty()).then(|| fits.iter().map(f).sum::<f64>() / fits.len() as f64)
        };
        let h_harmonic = mean_of(|f| f.height);
        let harmonic_residual_rms = mean_of(|f| f.residual_rms);
        // C from the crests' travel between g1 and g2, at plausible speeds only.
        let measured = crest_celerity(
            &reports[0].crests,
            &reports[1].crests,
            reports[1].x - reports[0].x,
            (0.5 * c_linear, c_max),
        );
        let c_measured = measured.is_some();
        let celerity = measured.unwrap_or(c_linear);
        let wave_l = celerity * t;
        let toe = &reports[2];
        let d = toe.crests.len();
        let b = self.counter.as_ref().map_or(0, |c| c.count());
        let area = self.geometry_info.area_per_particle;
        let hl = wave_h * wave_l;
        let q_of = |b: usize, d: usize| {
            if b > 0 && d > 0 {
                let q = b as f64 / d as f64 * area;
                (q, q / hl)
            } else {
                (0.0, 0.0)
            }
        };
        let (q, q_over_hl) = q_of(b, d);
        let per_wave = case
            .measurement
            .is_on()
            .then(|| self.per_wave(toe.crests.first().map(|c| c.arrival), hl));
        let single_window = per_wave
            .as_ref()
            .map(|_| SingleWindow { b, d, q, q_over_hl });
        // With waves measured one by one, the headline figures are theirs.
        let (b, d, q, q_over_hl) = match &per_wave {
            Some(w) => {
                let (b, d) = (w.b.iter().sum(), w.waves);
                let (q, q_over_hl) = q_of(b, d);
                (b, d, q, q_over_hl)
            }
            None => (b, d, q, q_over_hl),
        };
        let b_series = {
            let bs = self.b_series();
            let mut out: Vec<[f64; 2]> = Vec::new();
            let mut last = 0usize;
            for (k, &count) in bs.iter().enumerate() {
                if count != last {
                    out.push([time[k], count as f64]);
                    last = count;
                }
            }
            out
        };
        let stats = self.simulation.stats();
        let particles = self.simulation.particles();
        let left = particles.count(ParticleKind::Outside);
        let total = particles.len();
        let bw = &case.breakwater;
        FlumeResult {
            overtopping: Overtopping {
                b,
                d,
                q,
                q_over_hl,
                area_per_particle: area,
                quantum_q_over_hl: l0 * l0 / hl,
                overtopped: b > 0,
                waves_hit: d > 0,
                b_series,
                crest_times: toe.crests.iter().map(|c| c.arrival).collect(),
                per_wave,
                single_window,
            },
            waves: Waves {
                h: wave_h,
                l: wave_l,
                c: celerity,
                t,
                amplitude: a,
                l_linear,
                h_piston_theory: h_piston,
                steepness: wave_h / wave_l,
                h_measured,
                c_measured,
                heights: used,
                h_harmonic,
                harmonic_residual_rms,
                strip_width: 5.0 * l0,
                crest_threshold: rule.threshold,
                gauges: reports,
                absorption: self.absorber.as_ref().map(|a| AbsorptionReport {
                    gain: a.gain(),
                    calibration: a.calibration(),
                    largest_correction: a.largest_correction(),
                }),
            },
            structure: Structure {
                kind: bw.kind.as_str().to_string(),
                tan_theta: if bw.kind == BreakwaterKind::None {
                    0.0
                } else {
                    bw.tan_theta()
                },
                slope_length: bw.slope_length,
                toe_depth: bw.toe_depth,
                crest_height: bw.crest_height,
                toe_x: case.flume.breakwater_x,
                reservoir: self.geometry_info.reservoir,
            },
            particles: ParticleReport {
                fluid: self.geometry_info.fluid,
                wall: self.geometry_info.wall,
                dummy: self.geometry_info.dummy,
                left_domain: left,
                departures: self.simulation.departures().to_vec(),
                total,
            },
            run: RunReport {
                end_time: self.simulation.time(),
                steps: stats.steps,
                dt_min: if stats.steps > 0 { stats.dt_min } else { 0.0 },
                dt_max: stats.dt_max,
                max_courant: stats.max_courant,
                redone_steps: stats.redone_steps,
                wall_seconds: self.wall_seconds,
                particle_steps_per_second: total as f64 * stats.steps as f64
                    / self.wall_seconds.max(1e-9),
                ppe_iterations_per_step: stats.ppe_iterations as f64 / (stats.steps.max(1)) as f64,
                stage_seconds: stats.stage_seconds,
                threads: rayon::current_num_threads(),
                solver_version: crate::SOLVER_VERSION.to_string(),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_overtopping_phase_is_a_circular_mean() {
        let t = 3.0;
        // Bursts around 1.0 s into each period, and around the wrap (2.9 and 0.1 s).
        let around_one = [1.9, 2.0, 2.1, 4.8, 5.0, 5.2, 7.95, 8.05];
        assert!((burst_phase(&around_one, 0.0, t).unwrap() - 2.0).abs() < 0.02);
        let wrapping = [2.9, 3.1, 5.9, 6.1];
        let phase = burst_phase(&wrapping, 0.0, t).unwrap();
        assert!(phase < 1e-9 || (t - phase) < 1e-9, "{phase}");
        // Entries before `from` do not count; none, or cancelling ones, give no phase.
        assert!((burst_phase(&[0.5, 4.0, 7.0], 1.0, t).unwrap() - 1.0).abs() < 1e-9);
        assert_eq!(burst_phase(&[], 0.0, t), None);
        assert_eq!(burst_phase(&[0.0, 1.5], 0.0, t), None);
    }

    #[test]
    fn windows_are_centred_on_the_phase_within_half_a_period() {
        let t = 3.0;
        for (nominal, phase) in [
            (4.95, 2.0),
            (4.95, 0.2),
            (4.95, 2.9),
            (10.0, 1.0),
            (1.0, 2.5),
        ] {
            let start = centred_start(nominal, phase, t);
            assert!(
                (start - nominal).abs() <= 0.5 * t + 1e-12,
                "{nominal} {phase}: {start}"
            );
            let middle = (start + 0.5 * t).rem_euclid(t);
            let gap = (middle - phase).abs();
            assert!(gap < 1e-9 || (t - gap) < 1e-9, "{nominal} {phase}: {start}");
        }
    }
}
