//! What a simulation reports about its run: the time per stage, the step statistics, and the
//! fluid particles that left the domain.

/// Wall-clock seconds spent in each stage since the simulation started.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
pub struct StageTimes {
    /// Cell grid and neighbour lists.
    pub neighbours: f64,
    /// Viscosity, gravity, advection, moving walls, collisions, number density, surface detection.
    pub explicit: f64,
    /// Assembly of the pressure Poisson system (matrix, source, connectivity check).
    pub ppe_assembly: f64,
    /// Linear solve of the pressure Poisson system.
    pub ppe_solve: f64,
    /// Pressure gradient and the velocity and position correction.
    pub correction: f64,
}

impl StageTimes {
    /// Sum of the stages.
    pub fn total(&self) -> f64 {
        self.neighbours + self.explicit + self.ppe_assembly + self.ppe_solve + self.correction
    }
}

/// Counters accumulated over a run.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
pub struct RunStats {
    /// Time steps taken.
    pub steps: u64,
    /// Smallest Δt used (s).
    pub dt_min: f64,
    /// Largest Δt used (s).
    pub dt_max: f64,
    /// Conjugate-gradient iterations, summed over steps.
    pub ppe_iterations: u64,
    /// Largest Courant number |u| Δt / l0 of any fluid particle after any step (its velocity at
    /// the end of the step, with that step's Δt). The Courant-limited Δt aims at
    /// [`crate::SolverParams::courant`] (0.2) from the velocities before the step; with a fixed Δt
    /// (`dt_fixed`) this is the check of how far the run went beyond that.
    #[serde(default)]
    pub max_courant: f64,
    /// Simulated time (s) at the end of the step that reached `max_courant`.
    #[serde(default)]
    pub max_courant_time: f64,
    /// Attempts taken again with half their Δt under [`crate::SolverParams::courant_limit`].
    #[serde(default)]
    pub redone_steps: u64,
    /// Wall time per stage.
    pub stage_seconds: StageTimes,
}

/// A fluid particle that left the domain: who, when, where and how fast (after the explicit
/// stage of the step that took it out, before it was stopped).
#[derive(
    Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
pub struct Departure {
    /// Stable particle id.
    pub id: u32,
    /// Simulated time (s) at the end of the step.
    pub time: f64,
    /// Position (m).
    pub x: f64,
    /// Position (m).
    pub y: f64,
    /// Velocity (m/s).
    pub vx: f64,
    /// Velocity (m/s).
    pub vy: f64,
}
