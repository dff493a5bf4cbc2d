//! # overtop-mps
//!
//! A 2D MPS (Moving Particle Semi-implicit; Koshizuka & Oka 1996) solver for free-surface flows, built
//! for numerical wave flumes. Pure, synchronous and deterministic: the same input gives bit-identical
//! output for any number of rayon threads (every sum runs in a fixed order).
//!
//! Layout: [`particles`] (structure of arrays), [`neighbours`] (cell grid + the O(N²) oracle),
//! [`kernel`] (weight, n0, λ), [`operators`] (number density, gradient, divergence, Laplacian),
//! [`linear`] (the pressure solvers), [`simulation`] (the semi-implicit step), [`scenario`] (initial
//! states and moving boundaries) and [`validation`] (still water, dam break).

pub mod bench;
pub mod error;
pub mod kernel;
pub mod linear;
pub mod neighbours;
pub mod operators;
pub mod params;
pub mod particles;
pub mod scenario;
pub mod simulation;
pub mod validation;

pub use error::{MpsError, Result};
pub use params::{PressureSolver, SolverParams, SourceTerm};
pub use particles::{ParticleCounts, ParticleKind, Particles};
pub use scenario::{BoundaryMotion, Domain, Scenario};
pub use simulation::{RunStats, Simulation, StageTimes};

/// Version of the solver's numerics. Part of every result and of the spec hash: bump it whenever a
/// change can alter results.
pub const SOLVER_VERSION: &str = concat!("overtop-mps ", env!("CARGO_PKG_VERSION"), "+numerics.1");
