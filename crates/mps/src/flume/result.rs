//! The result of one flume experiment, in the shape and with the key names of DESIGN §3.2.

use serde::{Deserialize, Serialize};

use super::absorption::Calibration;
use super::gauges::{Crest, HarmonicFit};
use super::geometry::Region;
use crate::simulation::{Departure, StageTimes};
use crate::stats::Spread;

/// Overtopping: B, d and Q.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Overtopping {
    /// Distinct fluid particles that entered the reservoir by the end time.
    #[serde(rename = "B")]
    pub b: usize,
    /// Waves that hit the structure: crests counted by the toe gauge (see `gauges::crests`).
    pub d: usize,
    /// Q = (B/d)(V/n_w), m² per wave (m³ per metre of width per wave); 0 when B or d is 0.
    #[serde(rename = "Q")]
    pub q: f64,
    /// Q/(H L); 0 when B or d is 0.
    #[serde(rename = "Q_over_HL")]
    pub q_over_hl: f64,
    /// V/n_w (m²).
    pub area_per_particle: f64,
    /// The smallest non-zero Q/HL at this resolution: l0²/(H L).
    #[serde(rename = "quantum_Q_over_HL")]
    pub quantum_q_over_hl: f64,
    /// False when nothing overtopped (B = 0).
    pub overtopped: bool,
    /// False when no wave reached the toe gauge (d = 0): Q is then reported as 0, not B/0.
    pub waves_hit: bool,
    /// B(t): (time s, B) at every sample where B changed.
    #[serde(rename = "B_series")]
    pub b_series: Vec<[f64; 2]>,
    /// Arrival times (s) of the counted crests at the toe gauge.
    pub crest_times: Vec<f64>,
    /// Wave by wave, when the spec's `measurement` asks for it; B, d, Q and Q/HL above are then
    /// the measured waves' (B their particles, d their number, Q the mean volume per wave).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub per_wave: Option<PerWave>,
    /// The study's single window (B over the whole run, d the crests at the toe gauge) beside the
    /// measured waves' figures, for comparison; only when waves are measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub single_window: Option<SingleWindow>,
}

/// The overtopping of each measured wave period and its statistics.
///
/// The windows are wave periods T at the structure. Nominally the k-th starts at
/// t_a − T/4 + (s + k) T, with t_a the first counted crest's arrival at the toe gauge (or its
/// linear-theory estimate when none arrived) and s the skipped waves. When water overtops, the
/// windows are then moved by less than T/2 so that the mean phase of the particles' entries
/// (their circular mean modulo T) lies mid-window: each wave's spill (0.8–1.3 s after its crest
/// passed the toe in case 8, T = 3 s; 1 s at T = 1.5 s on a 0.4 m slope) stays in one window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct PerWave {
    /// Waves the spec asked to measure.
    pub waves_requested: u32,
    /// Waves left out before them.
    pub skip_waves: u32,
    /// Waves measured: the windows that ended by the end time (fewer than requested only when
    /// the run stopped early or its first crest came later than the estimate).
    pub waves: usize,
    /// The window length T (s).
    pub period: f64,
    /// Start of the first measured window (s).
    pub first_window_start: f64,
    /// What the windows are anchored on: `overtopping phase`, or without overtopping `toe crest`
    /// or `linear theory`.
    pub anchor: String,
    /// Particles that entered the reservoir in each measured window.
    #[serde(rename = "B")]
    pub b: Vec<usize>,
    /// Overtopped volume of each measured window, B_k V/n_w (m² per wave).
    pub volumes: Vec<f64>,
    /// Q over the measured waves: mean (the study's (B/d)(V/n_w)), spread and 95 % interval.
    /// The interval treats the waves as independent (see [`crate::stats`]).
    #[serde(rename = "Q")]
    pub q: Option<Spread>,
    /// Q/HL the same way, with the run's H and L.
    #[serde(rename = "Q_over_HL")]
    pub q_over_hl: Option<Spread>,
}

/// The single-window figures of a run that measures wave by wave.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct SingleWindow {
    /// Distinct particles that entered the reservoir over the whole run.
    #[serde(rename = "B")]
    pub b: usize,
    /// Crests counted at the toe gauge over the whole run.
    pub d: usize,
    /// (B/d)(V/n_w) (m²); 0 when B or d is 0.
    #[serde(rename = "Q")]
    pub q: f64,
    /// Q/(H L).
    #[serde(rename = "Q_over_HL")]
    pub q_over_hl: f64,
}

/// One surface gauge and the crests it saw in its window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct GaugeReport {
    /// Name: `g1`, `g2` (wave gauges) or `toe` (the d gauge).
    pub name: String,
    /// Position (m).
    pub x: f64,
    /// The measuring window [0, t_end] (s): until a reflection from the structure can arrive.
    pub window_end: f64,
    /// Crests in the window.
    pub crests: Vec<Crest>,
    /// Crests that arrived before any wave of the paddle can (`gauges::CrestRule::crests`): start-up
    /// disturbances, reported and never counted. Empty in results stored before it was reported.
    #[serde(default)]
    pub early_crests: Vec<Crest>,
    /// The least-squares fit at the forcing frequency over the gauge's window after the ramped
    /// wave has arrived (wave gauges only; `None` when that window is shorter than a period).
    #[serde(default)]
    pub harmonic: Option<HarmonicFit>,
}

/// The measured wave, and the theories beside it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Waves {
    /// Wave height H (m): mean crest-to-trough height at the wave gauges (see `measured_height`).
    #[serde(rename = "H")]
    pub h: f64,
    /// Wavelength L = C T (m).
    #[serde(rename = "L")]
    pub l: f64,
    /// Celerity C (m/s): gauge distance over the crest travel time between g1 and g2.
    #[serde(rename = "C")]
    pub c: f64,
    /// Period T (s).
    #[serde(rename = "T")]
    pub t: f64,
    /// Paddle amplitude A (m).
    pub amplitude: f64,
    /// Linear-theory wavelength (m).
    #[serde(rename = "L_linear")]
    pub l_linear: f64,
    /// Linear piston wave-maker height (Biesel) (m).
    #[serde(rename = "H_piston_theory")]
    pub h_piston_theory: f64,
    /// H/L.
    pub steepness: f64,
    /// True when H was measured; false when no full crest-to-trough wave fell in the windows and H
    /// is the piston theory's.
    pub h_measured: bool,
    /// True when C was measured; false when no crest pair travelled from g1 to g2 at a plausible
    /// speed, and L and C are linear theory's.
    pub c_measured: bool,
    /// Crest-to-trough heights that make up H (m).
    pub heights: Vec<f64>,
    /// H from the harmonic fits of the wave gauges (m): the mean of their first-harmonic
    /// heights; `None` when neither window holds a period of the ramped wave. Less moved by the
    /// gauges' noise than the crest-to-trough H (which reads noise peaks as crests).
    #[serde(rename = "H_harmonic", default)]
    pub h_harmonic: Option<f64>,
    /// The RMS residual of those fits (m), averaged: the gauges' noise floor in this run.
    #[serde(default)]
    pub harmonic_residual_rms: Option<f64>,
    /// Half-width w of the strip gauges' hat weight (m); the box of `numerics.4` had this width.
    pub strip_width: f64,
    /// Threshold θ of the crest counter (m).
    pub crest_threshold: f64,
    /// The gauges.
    pub gauges: Vec<GaugeReport>,
    /// The paddle's absorption, when on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub absorption: Option<AbsorptionReport>,
}

/// What the absorbing paddle did ([`crate::flume::absorption`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct AbsorptionReport {
    /// Biesel's gain G = ω / F(kh) (1/s); the paddle steered with G / α.
    pub gain: f64,
    /// The fit of the paddle's own wave; `None` when the run ended before it was made.
    pub calibration: Option<Calibration>,
    /// The largest displacement of the correction from the prescribed motion (m).
    pub largest_correction: f64,
}

/// The structure as built.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Structure {
    /// `none`, `reflective` or `transmissive`.
    pub kind: String,
    /// tanθ = (hc + h')/l.
    pub tan_theta: f64,
    /// l (m).
    pub slope_length: f64,
    /// h' (m).
    pub toe_depth: f64,
    /// hc (m).
    pub crest_height: f64,
    /// x of the toe (m).
    pub toe_x: f64,
    /// The reservoir region whose entries are B.
    pub reservoir: Option<Region>,
}

/// Particle counts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ParticleReport {
    /// Fluid particles at the start (n_w).
    pub fluid: usize,
    /// Wall particles.
    pub wall: usize,
    /// Dummy particles.
    pub dummy: usize,
    /// Fluid particles that left the domain by the end.
    pub left_domain: usize,
    /// Where and when they left (the first 100). Empty in results stored before it was reported.
    #[serde(default)]
    pub departures: Vec<Departure>,
    /// All particles.
    pub total: usize,
}

/// How the run went.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct RunReport {
    /// Simulated time (s).
    pub end_time: f64,
    /// Steps.
    pub steps: u64,
    /// Smallest Δt (s).
    pub dt_min: f64,
    /// Largest Δt (s).
    pub dt_max: f64,
    /// Largest Courant number |u| Δt / l0 of any fluid particle after any step
    /// ([`crate::RunStats::max_courant`]; the Courant-limited Δt aims at `courant` from the
    /// velocities before each step). 0 in results stored before it was reported.
    #[serde(default)]
    pub max_courant: f64,
    /// Step attempts taken again with half their Δt under `solver.courant_limit` (0 without it,
    /// and in results stored before it was reported).
    #[serde(default)]
    pub redone_steps: u64,
    /// Wall time of the simulation (s).
    pub wall_seconds: f64,
    /// Particles × steps / wall seconds.
    pub particle_steps_per_second: f64,
    /// Conjugate-gradient iterations per step, on average.
    pub ppe_iterations_per_step: f64,
    /// Wall time per stage (s).
    pub stage_seconds: StageTimes,
    /// Threads of the run's pool.
    pub threads: usize,
    /// Solver version (part of the spec hash).
    pub solver_version: String,
}

/// Everything one experiment measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct FlumeResult {
    /// B, d, Q, Q/HL.
    pub overtopping: Overtopping,
    /// H, L, C and the gauges.
    pub waves: Waves,
    /// The structure.
    pub structure: Structure,
    /// Particle counts.
    pub particles: ParticleReport,
    /// Run statistics.
    pub run: RunReport,
}
