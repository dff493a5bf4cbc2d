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
//!
//! ## Measured choices
//!
//! **Source term.** Both PPE sources were run on the two validation cases (l0 = 0.02 m still water,
//! 0.8 m × 0.2 m, 3 s, Δt ≤ 1 ms; dam break a = 0.146 m, l0 = a/45, Courant 0.2; CG tolerance 1e-8):
//!
//! | source | bottom p mean vs ρgh | gauge p std | one-particle p std | surface (strip) | dam-break deviation |
//! |---|---|---|---|---|---|
//! | `pnd` (γ = 0.2) | +5.40 % | 278.6 Pa | 406.9 Pa | 1.20 l0 | 5.83 % |
//! | `mixed` (γ = 0.01) | +3.63 % | 271.2 Pa | 307.9 Pa | 1.00 l0 | 5.01 % |
//!
//! `mixed` is better on every figure, so it is the default. Both show the MPS "thermal" particle
//! jitter at rest (RMS velocity ≈ 0.08 m/s after 2 s at l0 = 0.02 m, whatever Δt between 0.2 and 4 ms).
//!
//! **Pressure solver.** On the dam-break benchmark (6219 particles, Δt = 2e-4 s) the Jacobi-PCG takes
//! ≈ 180 iterations per step (9 ms on one thread); the block incomplete Cholesky halves the
//! iterations (≈ 98) but each costs over twice as much (15 ms per solve); faer's sparse Cholesky,
//! symbolic and numeric factorisation every step because the pattern changes, takes ≈ 9 ms. Jacobi-PCG
//! is the default; the solve is ≈ 75 % of the step.

pub mod bench;
pub mod error;
pub mod flume;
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
