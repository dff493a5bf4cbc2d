//! Typed errors of the solver, one variant per pipeline stage.

use thiserror::Error;

/// Everything that can go wrong in the solver. Parameter errors name the parameter and its bound, so
/// the runner and the API can hand them to users unchanged.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MpsError {
    /// A setting is outside the range that keeps a run meaningful and feasible.
    #[error("invalid parameter `{name}`: {message}")]
    InvalidParameter {
        /// Dotted name of the setting, e.g. `particle_spacing`.
        name: String,
        /// What is wrong and which bound applies.
        message: String,
    },
    /// The scenario produced a particle set the solver cannot run (no fluid, too many particles).
    #[error("invalid scenario: {0}")]
    InvalidScenario(String),
    /// The sampled geometry failed its audit (a wetted surface without full wall and dummy
    /// support): the message names the first holes and what needs them.
    #[error("invalid geometry: {0}")]
    Geometry(String),
    /// The pressure Poisson solve failed (non-convergence within the iteration cap, or a factorisation error).
    #[error("pressure solve failed at step {step}: {message}")]
    PressureSolve {
        /// Step index at which the failure happened.
        step: u64,
        /// Diagnosis.
        message: String,
    },
    /// The state became non-finite (NaN or infinite velocity or pressure).
    #[error("simulation diverged at t = {time:.5} s (step {step}): {message}")]
    Diverged {
        /// Simulated time in seconds.
        time: f64,
        /// Step index.
        step: u64,
        /// What went non-finite.
        message: String,
    },
    /// The run was stopped from outside (cancelled job, lost lease).
    #[error("run cancelled at t = {time:.5} s")]
    Cancelled {
        /// Simulated time in seconds when the run stopped.
        time: f64,
    },
}

impl MpsError {
    /// Shorthand for [`MpsError::InvalidParameter`].
    pub fn parameter(name: impl Into<String>, message: impl Into<String>) -> Self {
        Self::InvalidParameter {
            name: name.into(),
            message: message.into(),
        }
    }
}

/// Result alias of the solver crate.
pub type Result<T, E = MpsError> = std::result::Result<T, E>;
