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
mod measure;
pub mod result;
pub mod spec;
pub mod wavemaker;

use std::time::Instant;

pub use geometry::{FlumeGeometry, Region};
pub use result::FlumeResult;
pub use spec::{
    BreakwaterKind, BreakwaterSpec, CheckedCase, FlumeCase, FlumeSpec, MeasurementSpec, SolverSpec,
    WaveSpec, paper_wave_cases,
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
    /// Samples the checked `case`'s flume and prepares the simulation.
    pub fn new(case: &CheckedCase) -> Result<Self> {
        let (amplitude, period) = case.amplitude_period()?;
        let geometry = geometry::build(case)?;
        let counts = geometry.particles.counts();
        let paddle = PistonWaveMaker {
            amplitude,
            period,
            ramp_periods: case.wave.ramp_periods,
            periods: case.wave.periods,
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
                case.wave.stroke_reserve,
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
        let simulation =
            Simulation::new(scenario, case.params()).map_err(spec::in_solver_section)?;
        let mut run = Self {
            case: FlumeCase::clone(case),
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
}
