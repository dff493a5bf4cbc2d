//! Solver settings: typed, documented (SI unit and default) and validated once.

use crate::error::{MpsError, Result};
use serde::{Deserialize, Serialize};

/// Largest particle count a run may have (all kinds). It keeps one run within a worker's memory and a
/// few hours of compute; the flume at l0 = 0.005 m has about 70 000.
pub const MAX_PARTICLES: usize = 2_000_000;

/// Lattice points a scenario may sample ([`check_lattice_points`]): a box's air and solid may
/// outnumber its particles, but not without bound.
pub const MAX_LATTICE_POINTS: u128 = 4 * MAX_PARTICLES as u128;

/// The particle cap, one guard for every way a count is known (issue 19, item 1): the estimate
/// a flume spec is checked with before anything is built ([`crate::flume::FlumeCase::validate`])
/// and the particles a simulation is given ([`crate::Simulation::new`]). The error names
/// `particle_spacing`, the setting that decides the count (`solver.particle_spacing` in a flume
/// spec, whose errors name the RunSpec's dotted paths).
pub fn check_particle_count(count: f64, l0: f64) -> Result<()> {
    if count > MAX_PARTICLES as f64 {
        return Err(MpsError::parameter(
            "particle_spacing",
            format!(
                "l0 = {l0} m means {count:.0} particles here, more than the cap of {MAX_PARTICLES}"
            ),
        ));
    }
    Ok(())
}

/// The bound on a lattice box before it is sampled ([`MAX_LATTICE_POINTS`]), so that a spacing
/// too fine for the cap is refused before memory is taken for it.
pub fn check_lattice_points(points: u128, l0: f64) -> Result<()> {
    if points > MAX_LATTICE_POINTS {
        return Err(MpsError::parameter(
            "particle_spacing",
            format!(
                "l0 = {l0} m would sample {points} lattice points here, more than \
                 {MAX_LATTICE_POINTS} (four times the cap of {MAX_PARTICLES} particles)"
            ),
        ));
    }
    Ok(())
}

/// Source term of the pressure Poisson equation.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum SourceTerm {
    /// Koshizuka & Oka (1996), textbook form: S = γ (n* − n0) / (n0 Δt²).
    Pnd,
    /// Tanaka & Masunaga (2010): S = −(1 − γ) ∇·u* / Δt + γ (n* − n0) / (n0 Δt²), γ small.
    #[default]
    Mixed,
}

impl SourceTerm {
    /// Default relaxation γ of each source: 0.2 for `pnd` (textbook), 0.01 for `mixed`.
    pub fn default_gamma(self) -> f64 {
        match self {
            Self::Pnd => 0.2,
            Self::Mixed => 0.01,
        }
    }
}

/// Linear solver of the pressure Poisson equation.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum PressureSolver {
    /// Every [`AUTO_RECHECK_STEPS`] steps, the envelope Cholesky when its estimated cost
    /// ([`crate::linear::envelope_cost`], from Σ b_i² over the x-ordered unknowns) is below that of
    /// the conjugate gradient with the chosen preconditioner
    /// ([`crate::linear::conjugate_gradient_cost`]), else the conjugate gradient: the envelope wins
    /// in long, shallow flumes, the conjugate gradient in square tanks.
    #[default]
    Auto,
    /// Preconditioned conjugate gradient, warm-started from the last pressure.
    ConjugateGradient,
    /// Envelope (skyline) Cholesky over the unknowns ordered by x, cut into two slabs that two
    /// threads factor at once (with a dense factor of their border's Schur complement): exact.
    Envelope,
    /// Sparse Cholesky factorisation (faer, AMD ordering), refactorised every step.
    Cholesky,
}

/// Pressure gradient of the correction step.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum PressureGradient {
    /// Koshizuka, Nobe & Oka (1998): (d/n0) Σ (p_j − p̂_i) r_ij / r² w, p̂_i the neighbourhood's
    /// smallest pressure: always repulsive, not momentum-conserving. The default until
    /// `numerics.6`, whose results it gives.
    Minimum,
    /// Khayyer & Gotoh (2008), CMPS: (d/n0) Σ ((p_i + p_j) − (p̂_i + p̂_j)) r_ij / r² w, antisymmetric
    /// in i and j, so the pressure forces of a pair are equal and opposite (momentum is conserved).
    Corrected,
    /// The minimum-pressure gradient of `minimum` with the corrective matrix of Khayyer & Gotoh
    /// (2011): C_i (d/n0 replaced by the inverse of the neighbourhood's moment matrix
    /// Σ w r_ij ⊗ r_ij / r²), first-order consistent on truncated neighbourhoods such as the free
    /// surface, where the plain gradient underestimates the pressure force by about half. The
    /// default from `numerics.7` (measured against `minimum` in [`crate::validation::wave`]).
    #[default]
    CorrectiveMatrix,
}

/// Particle shifting after each step.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Shifting {
    /// No shifting (`numerics.5` and before).
    #[default]
    None,
    /// Fickian shifting (Lind, Xu, Stansby & Rogers 2012) with the diffusion coefficient of
    /// Skillen et al. (2013): δr_i = −D_i ∇n_i / n0, D_i = A l0 |u_i| Δt, ∇n_i the gradient of the
    /// number density (which points at the crowded side); on the free surface and next to it (a
    /// particle with the surface flag or a fluid neighbour that has it) only the component along
    /// the surface is kept (Lind et al.'s free-surface treatment), the normal taken from the
    /// neighbours' centroid. |δr| is capped at
    /// 0.1 l0, and the velocity is carried to the new position to first order (u += δr·∇u).
    Fickian,
}

/// The Laplacian of the pressure Poisson equation.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Laplacian {
    /// Koshizuka & Oka (1996): (2d / (λ n0)) Σ (p_j − p_i) w. The default.
    #[default]
    Standard,
    /// The higher-order Laplacian (HL) of Khayyer & Gotoh (2010, Appl. Ocean Res. 32, 124), the
    /// divergence of the kernel's gradient: Σ (p_j − p_i) (w'' + w'/r) = Σ (p_j − p_i) re / r³
    /// in 2D for w = re/r − 1, scaled by 4 / Σ_lattice (re/r) so that it is exact for a quadratic
    /// field on the lattice, as λ makes the standard one (Khayyer & Gotoh's 1/n0 gives 0.71 of
    /// ∇²(x²) there at re = 2.1 l0).
    HigherOrder,
}

/// The velocity divergence of the mixed source term (the `pnd` source has none).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Divergence {
    /// Koshizuka & Oka (1996): (d/n0) Σ (u_j − u_i)·r_ij / r² w. The default.
    #[default]
    Standard,
    /// The same sum with the corrective matrix of Khayyer & Gotoh (2011) in place of d/n0:
    /// Σ (u_j − u_i)·C_i r_ij / r² w, C_i = (Σ w r_ij ⊗ r_ij / r²)⁻¹ over the same neighbours,
    /// exact for a linear velocity field on any neighbourhood. Next to the free surface the
    /// standard sum weighs the strain along the surface's normal by less than that along it, so
    /// it reads the wave's divergence-free strain as a divergence.
    CorrectiveMatrix,
}

/// The discretisation scheme: which pressure gradient, which shifting. Default: `numerics.7`'s
/// (the corrective-matrix gradient, no shifting); `{"pressure_gradient": "minimum"}` is the scheme
/// of `numerics.6` and before.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct Numerics {
    /// Pressure gradient. Default `corrective_matrix`.
    pub pressure_gradient: PressureGradient,
    /// Particle shifting. Default `none`.
    pub shifting: Shifting,
    /// Coefficient A of the shifting's D = A l0 |u| Δt. Default 2 (Skillen et al. 2013).
    pub shifting_coefficient: f64,
    /// The PPE's Laplacian. Default `standard` (and then left out of the serialised scheme, so
    /// that the schemes stored before it keep their canonical JSON).
    #[serde(skip_serializing_if = "Laplacian::is_standard")]
    pub laplacian: Laplacian,
    /// Weight θ of the neighbourhood's minimum pressure p̂_i in the reference of the `minimum` and
    /// `corrective_matrix` gradients, Σ (p_j − p_ref) r_ij / r² w with p_ref = p_i − θ (p_i − p̂_i),
    /// in [0, 1] (not used by `corrected`, whose pair term has its own reference). At 1 (the only
    /// choice until `numerics.9`) the reference is p̂_i (Koshizuka, Nobe & Oka 1998), whose term
    /// (p_i − p̂_i) Σ r_ij / r² w pushes every particle away from its crowded side, more the more
    /// the pressure varies around it; that push is where the wave loses its height. At 0 the
    /// reference is p_i, the gradient consistent but without that push. Default
    /// [`DEFAULT_MINIMUM_WEIGHT`] (0.3, from `numerics.9`; left out of the serialised scheme then),
    /// with `full_minimum_at_walls` and a `collision_distance` of 0.8. Measured in
    /// [`crate::validation::wave`].
    #[serde(skip_serializing_if = "is_default_weight")]
    pub minimum_weight: f64,
    /// With a `minimum_weight` below 1: keep the full minimum (θ = 1) for a fluid particle with
    /// a wall or dummy particle within the gradient's radius, where the minimum's push is what
    /// keeps the fluid off the wall. Default true from `numerics.9` (left out of the serialised
    /// scheme then); false is θ everywhere, as `minimum_weight` was measured first. Measured in
    /// [`crate::validation::wave`] (session 23): with θ = 0.3 everywhere the bottom row slips
    /// under the paddle at l0 = 0.005 m and the study's B at 0.02 m falls by a fifth. A no-op at
    /// θ = 1.
    #[serde(skip_serializing_if = "is_true")]
    pub full_minimum_at_walls: bool,
    /// The mixed source's velocity divergence. Default `standard` (left out of the serialised
    /// scheme then, as `laplacian`).
    #[serde(skip_serializing_if = "Divergence::is_standard")]
    pub divergence: Divergence,
}

/// The default `numerics.minimum_weight` θ (from `numerics.9`; 1 before).
pub const DEFAULT_MINIMUM_WEIGHT: f64 = 0.3;

/// The default `collision_distance` (from `numerics.9`; 0.5 before), as a multiple of l0, and
/// the least one allowed with a `numerics.minimum_weight` below [`WEAK_MINIMUM_WEIGHT`].
pub const DEFAULT_COLLISION_DISTANCE: f64 = 0.8;

/// The least `numerics.minimum_weight` measured to keep the flume whole with the collision
/// guard at 0.5 l0 (θ = 0.5: the study's case 8 at 0.02 and 0.01 m, session 23). Below it the
/// guard must be at least [`DEFAULT_COLLISION_DISTANCE`]: θ = 0.3 with the guard at 0.5 l0 loses
/// 23 075 particles of the gentle wave's flume (θ everywhere) and 1 023 of the study's case 8 at
/// l0 = 0.02 m (the full minimum next to walls) — what a canonical spec stored by `numerics.8`,
/// which names its guard but not its θ, would get.
pub const WEAK_MINIMUM_WEIGHT: f64 = 0.5;

fn is_default_weight(value: &f64) -> bool {
    *value == DEFAULT_MINIMUM_WEIGHT
}

fn is_true(value: &bool) -> bool {
    *value
}

impl Divergence {
    fn is_standard(&self) -> bool {
        *self == Self::Standard
    }
}

impl Laplacian {
    fn is_standard(&self) -> bool {
        *self == Self::Standard
    }
}

impl Numerics {
    /// Whether this is the default scheme.
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

impl Default for Numerics {
    fn default() -> Self {
        Self {
            pressure_gradient: PressureGradient::default(),
            shifting: Shifting::default(),
            shifting_coefficient: 2.0,
            laplacian: Laplacian::Standard,
            minimum_weight: DEFAULT_MINIMUM_WEIGHT,
            full_minimum_at_walls: true,
            divergence: Divergence::Standard,
        }
    }
}

/// Steps between two cost comparisons of [`PressureSolver::Auto`].
pub const AUTO_RECHECK_STEPS: u64 = 50;

/// Every setting of the solver. Lengths in m, times in s, SI throughout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SolverParams {
    /// Initial particle spacing l0 (m). Default 0.02 m, the study's resolution.
    pub particle_spacing: f64,
    /// Fluid density ρ (kg/m³). Default 1000.
    pub density: f64,
    /// Kinematic viscosity ν (m²/s). Default 1.0e-6 (water at 20 °C).
    pub kinematic_viscosity: f64,
    /// Gravitational acceleration g (m/s²), acting in −y. Default 9.81.
    pub gravity: f64,
    /// Effective radius of the number density, as a multiple of l0. Default 2.1.
    pub radius_number_density: f64,
    /// Effective radius of the gradient, as a multiple of l0. Default 2.1.
    pub radius_gradient: f64,
    /// Effective radius of the Laplacian, as a multiple of l0. Default 2.1 (textbook: 3.1).
    pub radius_laplacian: f64,
    /// PPE source term. Default `mixed` (measured: less pressure noise at rest; see the crate docs).
    pub source: SourceTerm,
    /// Relaxation γ of the source term; `None` takes the source's default (0.2 `pnd`, 0.01 `mixed`).
    pub source_gamma: Option<f64>,
    /// Compressibility α (1/Pa) in the PPE's diagonal term α p / Δt². Default 0.45e-9 (water).
    pub compressibility: f64,
    /// Free surface where n* < β n0. Default β = 0.97.
    pub surface_beta: f64,
    /// Optional second criterion: also surface where the neighbour count is below this fraction of the
    /// lattice count. Default none.
    pub surface_neighbour_ratio: Option<f64>,
    /// Collision guard distance as a multiple of l0. Default [`DEFAULT_COLLISION_DISTANCE`] (0.8
    /// from `numerics.9`, where the weaker minimum of `numerics.minimum_weight` no longer keeps
    /// the particles apart on its own; 0.5 before).
    pub collision_distance: f64,
    /// Coefficient of restitution e of the collision guard. Default 0.2.
    pub restitution: f64,
    /// Courant number C: Δt ≤ C l0 / |u|max. Default 0.2.
    pub courant: f64,
    /// Largest Courant number |u| Δt / l0 a step may end with, in [courant, 2]: a step whose
    /// velocities after the pressure correction exceed it is taken again from its start with
    /// half the Δt (at most [`crate::simulation::MAX_REDOS`] times); not with `dt_fixed`. Default
    /// 0.5: no particle moves more than half a spacing in a step. `None`: never redone, as in
    /// `numerics.4`. Measured on case 8, transmissive, h' = 0.15 m, l0 = 0.02 m, 8 s: without
    /// it one step at t = 6.89 s ended at Courant 0.605 and a particle was thrown out of the
    /// flume at 7.7 m/s; with it that step was taken again at Δt = 1 ms, the run's largest
    /// Courant number was 0.213, no particle left, B = 17 either way, one step in 4001 redone.
    pub courant_limit: Option<f64>,
    /// Upper bound of Δt (s). Default 2.0e-3.
    pub dt_max: f64,
    /// A fixed Δt (s) instead of the Courant rule (benchmarks). Default none.
    pub dt_fixed: Option<f64>,
    /// Linear solver of the PPE. Default `auto` (envelope Cholesky or conjugate gradient by cost).
    pub pressure_solver: PressureSolver,
    /// Preconditioner of the conjugate gradient. Default `multigrid` (aggregation multigrid W-cycle).
    pub pressure_preconditioner: crate::linear::Preconditioner,
    /// Relative residual ‖b − Ax‖ / ‖b‖ at which the conjugate gradient stops. Default
    /// [`PRESSURE_TOLERANCE`] (1.0e-6; 1.0e-8 until `numerics.5`, whose results it reproduces bit for bit).
    pub pressure_tolerance: f64,
    /// Iteration cap of the conjugate gradient. Default 5000.
    pub pressure_max_iterations: usize,
    /// Steps between two pairings of the multigrid's aggregates, in [1, 1000]. At 1 (the default,
    /// and the only choice before it) every conjugate-gradient step builds its hierarchy. Above
    /// 1, the steps between keep the last step's aggregates (carried by particle; a new unknown
    /// joins its strongest neighbour's) and redo only the Galerkin products and the coarsest
    /// factor ([`crate::linear::CgWorkspace::carry_multigrid`]). Left out of the serialised
    /// settings at 1.
    #[serde(skip_serializing_if = "is_one")]
    pub multigrid_pairing_steps: u32,
    /// The order in which the multigrid pairs the unknowns: `index` (the default, and the only
    /// one before it) or `fewest_options` (by Notay's 2010 priority: the unknowns that the fewest
    /// others count among their strong couplings pair first, so that almost none is left without
    /// a partner; [`crate::linear::MultigridPairing`], measured in `docs/performance.md`). Left
    /// out of the serialised settings at `index`.
    #[serde(skip_serializing_if = "crate::linear::MultigridPairing::is_index")]
    pub multigrid_pairing: crate::linear::MultigridPairing,
    /// Steps between two sortings of the particle storage by place, the first before the first
    /// step (column by column of cells of side re_max, bottom to top within a column), so that
    /// neighbours are near in memory and the multigrid pairs the unknowns in an order that
    /// follows the water. 0 (the default, and the only choice before it) keeps the order in which the
    /// scenario built the particles. It changes the order of every sum, so the results at
    /// round-off level. Measured (`docs/performance.md`): the multigrid takes 17–22 % fewer
    /// iterations early in a run, but a step costs the same over case 8's 8 s at 46 k particles
    /// and 3–6 % less at 172 k. Each sort allocates copies of the particles and the neighbour
    /// list; its time counts in the neighbours stage. Left out of the serialised settings at 0.
    #[serde(skip_serializing_if = "is_zero")]
    pub reorder_steps: u32,
    /// The discretisation scheme (pressure gradient, shifting). Left out of the serialised
    /// settings while it is the default, so that a spec that leaves it out keeps its canonical
    /// JSON (its hash changes with the solver version, which it includes).
    #[serde(skip_serializing_if = "Numerics::is_default")]
    pub numerics: Numerics,
    /// Replicate number: 0 runs the particles as sampled; k ≥ 1 moves every fluid particle's
    /// initial position by a deterministic offset of at most [`REPLICATE_PERTURBATION`] l0 in x
    /// and y (a function of k and the particle's id), which is what round-off would do. Runs
    /// that differ only in it measure how far chaos alone spreads a result. Default 0 (left out
    /// of the serialised settings).
    #[serde(skip_serializing_if = "is_zero")]
    pub replicate: u32,
}

/// Default relative residual of the PPE solve ([`SolverParams::pressure_tolerance`]): as loose
/// as the results allow, not at round-off. Measured with `numerics.5`'s scheme, 1e-8 against
/// looser tolerances (`examples/ppe_flume.rs`; replicates, mean ± standard deviation, in
/// `docs/numerics/pressure-tolerance.md`):
/// * case 8's matrix at l0 = 0.005 m (40 419 unknowns), warm started as in a run: 22
///   multigrid-CG iterations at 1e-8, 16 at 1e-6, 14 at 1e-5; the pressure differs from the 1e-8
///   solution by at most 1.5e-7 (1e-6) or 8.6e-7 (1e-5) of the largest pressure;
/// * the dam break, case 8 at l0 = 0.02 m (with the conjugate gradient forced) and the still
///   water do not move beyond the spread of replicates at 1e-6, 1e-5 or 1e-4;
/// * the gentle wave at l0 = 0.02 m does: at 1e-5 it decays by 0.48 ± 0.10 per metre against
///   0.38 ± 0.07 at 1e-8 (8 replicates each, 2.4 standard errors), while at 1e-6 it decays by
///   0.35 ± 0.08 (likely because a relative residual leaves its error in the smoothest pressure
///   modes, which are the wave's, and a run carries it from step to step through the warm start).
///
/// So 1e-6: 27 % fewer iterations at 40 k unknowns (22 % in the dam break, 24 % on case 8 at
/// 0.02 m), no measured change. Where `auto` picks the envelope solver (the flume up to
/// l0 = 0.01 m) nothing changes at all.
pub const PRESSURE_TOLERANCE: f64 = 1.0e-6;

/// Largest initial displacement of a replicate (as a multiple of l0): see
/// [`SolverParams::replicate`].
pub const REPLICATE_PERTURBATION: f64 = 1.0e-6;

fn is_zero(k: &u32) -> bool {
    *k == 0
}

fn is_one(k: &u32) -> bool {
    *k == 1
}

impl Default for SolverParams {
    fn default() -> Self {
        Self {
            particle_spacing: 0.02,
            density: 1000.0,
            kinematic_viscosity: 1.0e-6,
            gravity: 9.81,
            radius_number_density: 2.1,
            radius_gradient: 2.1,
            radius_laplacian: 2.1,
            source: SourceTerm::default(),
            source_gamma: None,
            compressibility: 0.45e-9,
            surface_beta: 0.97,
            surface_neighbour_ratio: None,
            collision_distance: DEFAULT_COLLISION_DISTANCE,
            restitution: 0.2,
            courant: 0.2,
            courant_limit: Some(0.5),
            dt_max: 2.0e-3,
            dt_fixed: None,
            pressure_solver: PressureSolver::default(),
            pressure_preconditioner: crate::linear::Preconditioner::default(),
            pressure_tolerance: PRESSURE_TOLERANCE,
            pressure_max_iterations: 5000,
            multigrid_pairing_steps: 1,
            multigrid_pairing: crate::linear::MultigridPairing::Index,
            reorder_steps: 0,
            numerics: Numerics::default(),
            replicate: 0,
        }
    }
}

/// Checks that `value` is finite and within `[lo, hi]` (or `(lo, hi]` when `open_low`).
pub(crate) fn check_range(name: &str, value: f64, lo: f64, hi: f64, open_low: bool) -> Result<()> {
    let low_ok = if open_low { value > lo } else { value >= lo };
    if !value.is_finite() || !low_ok || value > hi {
        let bracket = if open_low { "(" } else { "[" };
        return Err(MpsError::parameter(
            name,
            format!("must be a finite number in {bracket}{lo}, {hi}], got {value}"),
        ));
    }
    Ok(())
}

/// [`SolverParams`] that passed [`SolverParams::validate`] (issue 19, item 1): made only by
/// [`SolverParams::check`] (or by a checked [`crate::flume::CheckedCase`], whose check covers its
/// solver section), so that [`crate::Simulation::new`] trusts them without checking again.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedParams(SolverParams);

impl CheckedParams {
    /// Settings that a checked whole has validated already.
    pub(crate) fn trusted(params: SolverParams) -> Self {
        debug_assert!(params.validate().is_ok(), "{:?}", params.validate());
        Self(params)
    }

    /// The settings, to change them (and check them again).
    pub fn into_params(self) -> SolverParams {
        self.0
    }
}

impl std::ops::Deref for CheckedParams {
    type Target = SolverParams;

    fn deref(&self) -> &SolverParams {
        &self.0
    }
}

impl SolverParams {
    /// The defaults of `numerics.8`, whose results they give bit for bit: the minimum pressure
    /// at full weight everywhere (`numerics.minimum_weight` 1, `full_minimum_at_walls` false)
    /// and the collision guard at 0.5 l0. In a spec:
    /// `{"collision_distance": 0.5, "numerics": {"minimum_weight": 1, "full_minimum_at_walls": false}}`.
    pub fn numerics_8() -> Self {
        Self::default().with_numerics_8()
    }

    /// These settings with the three that `numerics.9` changed set back to `numerics.8`'s
    /// ([`Self::numerics_8`]), every other kept.
    pub fn with_numerics_8(self) -> Self {
        Self {
            collision_distance: 0.5,
            numerics: Numerics {
                minimum_weight: 1.0,
                full_minimum_at_walls: false,
                ..self.numerics
            },
            ..self
        }
    }

    /// γ in effect.
    pub fn gamma(&self) -> f64 {
        self.source_gamma
            .unwrap_or_else(|| self.source.default_gamma())
    }

    /// The largest effective radius in m.
    pub fn re_max(&self) -> f64 {
        self.particle_spacing
            * self
                .radius_number_density
                .max(self.radius_gradient)
                .max(self.radius_laplacian)
    }

    /// These settings, checked ([`SolverParams::validate`]): what [`crate::Simulation::new`] takes.
    pub fn check(self) -> Result<CheckedParams> {
        self.validate()?;
        Ok(CheckedParams(self))
    }

    /// Validates every field; the error names the first offending field and its bound.
    pub fn validate(&self) -> Result<()> {
        check_range("particle_spacing", self.particle_spacing, 1.0e-4, 1.0, true)?;
        check_range("density", self.density, 1.0, 1.0e5, true)?;
        check_range(
            "kinematic_viscosity",
            self.kinematic_viscosity,
            0.0,
            1.0,
            false,
        )?;
        check_range("gravity", self.gravity, 0.0, 100.0, false)?;
        for (name, value) in [
            ("radius_number_density", self.radius_number_density),
            ("radius_gradient", self.radius_gradient),
            ("radius_laplacian", self.radius_laplacian),
        ] {
            check_range(name, value, 1.0, 5.0, true)?;
        }
        check_range("source_gamma", self.gamma(), 0.0, 1.0, false)?;
        check_range("compressibility", self.compressibility, 0.0, 1.0e-3, false)?;
        check_range("surface_beta", self.surface_beta, 0.5, 1.0, true)?;
        if let Some(ratio) = self.surface_neighbour_ratio {
            check_range("surface_neighbour_ratio", ratio, 0.0, 1.0, true)?;
        }
        check_range(
            "collision_distance",
            self.collision_distance,
            0.0,
            1.0,
            false,
        )?;
        check_range("restitution", self.restitution, 0.0, 1.0, false)?;
        check_range("courant", self.courant, 0.0, 1.0, true)?;
        if let Some(limit) = self.courant_limit {
            check_range("courant_limit", limit, self.courant, 2.0, false)?;
        }
        check_range("dt_max", self.dt_max, 1.0e-7, 0.1, true)?;
        if let Some(dt) = self.dt_fixed {
            check_range("dt_fixed", dt, 1.0e-7, 0.1, true)?;
        }
        check_range(
            "pressure_tolerance",
            self.pressure_tolerance,
            1.0e-15,
            0.1,
            true,
        )?;
        check_range(
            "numerics.shifting_coefficient",
            self.numerics.shifting_coefficient,
            0.0,
            100.0,
            false,
        )?;
        if !(1..=1_000_000).contains(&self.pressure_max_iterations) {
            return Err(MpsError::parameter(
                "pressure_max_iterations",
                format!(
                    "must be in [1, 1000000], got {}",
                    self.pressure_max_iterations
                ),
            ));
        }
        if self.reorder_steps > 1_000_000 {
            return Err(MpsError::parameter(
                "reorder_steps",
                format!("must be in [0, 1000000], got {}", self.reorder_steps),
            ));
        }
        if !(1..=1000).contains(&self.multigrid_pairing_steps) {
            return Err(MpsError::parameter(
                "multigrid_pairing_steps",
                format!("must be in [1, 1000], got {}", self.multigrid_pairing_steps),
            ));
        }
        check_range(
            "numerics.minimum_weight",
            self.numerics.minimum_weight,
            0.0,
            1.0,
            false,
        )?;
        if self.numerics.minimum_weight < WEAK_MINIMUM_WEIGHT
            && self.numerics.pressure_gradient != PressureGradient::Corrected
            && self.collision_distance < DEFAULT_COLLISION_DISTANCE
        {
            return Err(MpsError::parameter(
                "collision_distance",
                format!(
                    "must be at least {DEFAULT_COLLISION_DISTANCE} with a \
                     `numerics.minimum_weight` below {WEAK_MINIMUM_WEIGHT} (got {} with {}): \
                     the weak minimum no longer keeps the particles apart, and with the guard \
                     at 0.5 l0 the study's case 8 loses 1023 particles at l0 = 0.02 m. \
                     `numerics.8`'s scheme is `{{\"collision_distance\": 0.5, \"numerics\": \
                     {{\"minimum_weight\": 1, \"full_minimum_at_walls\": false}}}}`",
                    self.collision_distance, self.numerics.minimum_weight
                ),
            ));
        }
        if self.numerics.divergence != Divergence::Standard && self.source != SourceTerm::Mixed {
            return Err(MpsError::parameter(
                "numerics.divergence",
                "must be `standard` unless `source` is `mixed` (the `pnd` source has no divergence)"
                    .to_string(),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        SolverParams::default().validate().unwrap();
    }

    #[test]
    fn errors_name_the_parameter_and_bound() {
        let bad = SolverParams {
            particle_spacing: -0.01,
            ..Default::default()
        };
        let err = bad.validate().unwrap_err().to_string();
        assert!(
            err.contains("particle_spacing") && err.contains("(0.0001, 1]"),
            "{err}"
        );
        let nan = SolverParams {
            radius_gradient: f64::NAN,
            ..Default::default()
        };
        assert!(
            nan.validate()
                .unwrap_err()
                .to_string()
                .contains("radius_gradient")
        );
        let small = SolverParams {
            radius_laplacian: 0.9,
            ..Default::default()
        };
        assert!(
            small
                .validate()
                .unwrap_err()
                .to_string()
                .contains("radius_laplacian")
        );
    }
}
