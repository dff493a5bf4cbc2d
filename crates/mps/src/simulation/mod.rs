//! The semi-implicit MPS time step (Koshizuka & Oka 1996; DESIGN §2.3).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use rayon::prelude::*;

use crate::error::{MpsError, Result};
use crate::kernel::{LatticeConstants, weight};
use crate::linear::{self, CgWorkspace, SparseSystem};
use crate::neighbours::NeighbourList;
use crate::operators::{
    DIM, Positions, Weights, add_strain_pair, corrected_divergence, corrected_gradient_with,
    gradient_with, laplacian_vector, matrix_gradient_with, neighbourhood_minimum,
    neighbourhood_minimum_and_any, number_density_and_weights,
};
use crate::parallel;
use crate::params::{
    AUTO_RECHECK_STEPS, CheckedParams, Divergence, Laplacian, PressureGradient, PressureSolver,
    REPLICATE_PERTURBATION, Shifting, SolverParams, SourceTerm,
};
use crate::particles::{ParticleKind, Particles, STATIC};
use crate::scenario::{BoundaryMotion, Domain, Scenario};

mod correction;
mod explicit;
mod laplacian;
mod order;
mod outcome;
mod pressure;
mod source;

pub use outcome::{Departure, RunStats, StageTimes};

/// Particles per parallel task in the per-particle loops (results never depend on it).
const MIN_TASK: usize = 256;

/// Most times one step is taken again with half its Δt under a [`SolverParams::courant_limit`].
pub const MAX_REDOS: u32 = 8;

/// What a step changes, kept while it is taken (buffers reused from step to step).
#[derive(Debug, Default)]
struct SavedState {
    x: Vec<f64>,
    y: Vec<f64>,
    vx: Vec<f64>,
    vy: Vec<f64>,
    pressure: Vec<f64>,
    kind: Vec<ParticleKind>,
    departures: usize,
    /// The neighbour list of the step's start, while the step's own is in the simulation.
    neighbours: NeighbourList,
    holds_neighbours: bool,
}

/// Largest shift of one particle in one step, as a multiple of l0 ([`Shifting::Fickian`]).
const SHIFT_CAP: f64 = 0.1;

/// Most departures a simulation keeps (the count of [`ParticleKind::Outside`] has them all).
pub const MAX_DEPARTURES: usize = 100;

/// The three operator constants, one per effective radius.
#[derive(Debug, Clone, Copy)]
struct Radii {
    number_density: LatticeConstants,
    gradient: LatticeConstants,
    laplacian: LatticeConstants,
}

/// A running MPS simulation. Owns the particles; only it reorders or changes them.
#[derive(Debug)]
pub struct Simulation {
    particles: Particles,
    params: SolverParams,
    domain: Domain,
    motions: Vec<Box<dyn BoundaryMotion>>,
    radii: Radii,
    time: f64,
    stats: RunStats,
    departures: Vec<Departure>,
    neighbours: NeighbourList,
    work: Workspace,
}

/// Per-step scratch arrays, kept to avoid allocation in the loop. Measured with valgrind's dhat
/// over 50 dam-break steps: on one thread a step allocates nothing once the buffers have grown
/// (9 blocks in 50 steps, each a buffer growing with the unknowns); on two, about 7 small blocks
/// per step, rayon's boxes for the jobs that the team and [`parallel::serial`] spawn.
#[derive(Debug, Default)]
struct Workspace {
    /// The state at the start of the step, under a Courant limit.
    saved: SavedState,
    /// Particles in the neighbour search (all but those outside).
    active: Vec<bool>,
    /// Particles whose own neighbours are listed: the active ones but dummies, which only ever
    /// appear as the neighbours of others (a quarter of the dam break's particles).
    listed: Vec<bool>,
    surface: Vec<bool>,
    new_vx: Vec<f64>,
    new_vy: Vec<f64>,
    /// Unknown index of each particle in the PPE, `u32::MAX` where p is not an unknown.
    unknown: Vec<u32>,
    /// Particle of each unknown.
    particle_of: Vec<u32>,
    system: SparseSystem,
    solution: Vec<f64>,
    cg: CgWorkspace,
    envelope: linear::SplitEnvelopeWorkspace,
    /// The choice of [`PressureSolver::Auto`] and the step it was made at.
    auto_choice: Option<(PressureSolver, u64)>,
    /// What carrying the multigrid hierarchy needs ([`SolverParams::multigrid_pairing_steps`]).
    hierarchy: HierarchyAge,
    key_x: Vec<f64>,
    key_y: Vec<f64>,
    /// Pressure clipped at 0, for the gradient.
    clipped: Vec<f64>,
    /// Each particle's neighbourhood minimum of the clipped pressure (corrected gradient).
    minimum: Vec<f64>,
    /// Each fluid particle's shift (m) and the velocity change that carries u with it.
    shift: Vec<[f64; 4]>,
    /// Each assembly task's rows, kept so that their buffers are reused from step to step.
    row_blocks: Vec<RowBlock>,
    /// Rows connected to a free-surface particle (see [`regularise_floating_clusters`]).
    reached: Vec<AtomicBool>,
    /// Entries of the pressure system before each assembly task's rows.
    entry_start: Vec<u32>,
    /// w(r_ij) for the number-density radius of each entry of the neighbour list, at the positions
    /// of the pressure stages (number density, PPE, correction), which reuse them. (Storing w/r²
    /// beside it, to save the divergence's and the gradient's divisions, was measured: the
    /// assembly took 6–7 % less and the number density as much more, from the second store.)
    pair_weight: Vec<f64>,
    /// Each moving group's displacement and velocity over the step.
    moves: Vec<([f64; 2], [f64; 2])>,
}

/// The multigrid hierarchy of the last pressure solve, for [`SolverParams::multigrid_pairing_steps`].
#[derive(Debug, Default)]
struct HierarchyAge {
    /// The last solve was a conjugate gradient whose hierarchy the next one can carry.
    can_carry: bool,
    /// The step whose solve last paired the aggregates.
    paired_at: Option<u64>,
    /// Unknown of each particle in the last solve (`u32::MAX` where none).
    unknown: Vec<u32>,
}

/// The rows of the pressure system that one assembly task builds.
#[derive(Debug, Clone, Default)]
struct RowBlock {
    /// Off-diagonal entries of each row.
    counts: Vec<u32>,
    columns: Vec<u32>,
    values: Vec<f64>,
    diagonal: Vec<f64>,
    rhs: Vec<f64>,
    /// The row has a free-surface neighbour.
    grounded: Vec<bool>,
    /// The floating-cluster flood's stack for this block's rows.
    stack: Vec<u32>,
}

impl RowBlock {
    fn clear(&mut self) {
        self.counts.clear();
        self.columns.clear();
        self.values.clear();
        self.diagonal.clear();
        self.rhs.clear();
        self.grounded.clear();
    }
}

impl Simulation {
    /// Validates the scenario against the checked settings and prepares the first step.
    pub fn new(scenario: Scenario, params: CheckedParams) -> Result<Self> {
        let params = params.into_params();
        let Scenario {
            particles,
            domain,
            motions,
        } = scenario;
        let n = particles.len();
        crate::params::check_particle_count(n as f64, params.particle_spacing)?;
        if particles.count(ParticleKind::Fluid) == 0 {
            return Err(MpsError::InvalidScenario(
                "the domain holds no fluid particle".into(),
            ));
        }
        if let Some(&g) = particles
            .group
            .iter()
            .find(|&&g| g as usize > motions.len())
        {
            return Err(MpsError::InvalidScenario(format!(
                "motion group {g} has no motion"
            )));
        }
        let mut particles = particles;
        if params.replicate > 0 {
            perturb(&mut particles, params.replicate, params.particle_spacing);
        }
        let l0 = params.particle_spacing;
        let radii = Radii {
            number_density: LatticeConstants::square_lattice(l0, params.radius_number_density * l0),
            gradient: LatticeConstants::square_lattice(l0, params.radius_gradient * l0),
            laplacian: LatticeConstants::square_lattice(l0, params.radius_laplacian * l0),
        };
        let mut sim = Self {
            particles,
            params,
            domain,
            motions,
            radii,
            time: 0.0,
            stats: RunStats {
                dt_min: f64::INFINITY,
                ..Default::default()
            },
            departures: Vec::new(),
            neighbours: NeighbourList::default(),
            work: Workspace::default(),
        };
        // The settings do not change during a run: the multigrid's pairing order is set once.
        sim.work.cg.set_pairing(sim.params.multigrid_pairing);
        sim.mark_outside(0.0);
        sim.rebuild_neighbours();
        Ok(sim)
    }

    /// The particles (read-only: gauges and outputs look, only the simulation changes them).
    pub fn particles(&self) -> &Particles {
        &self.particles
    }

    /// Settings in effect.
    pub fn params(&self) -> &SolverParams {
        &self.params
    }

    /// Domain.
    pub fn domain(&self) -> &Domain {
        &self.domain
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The prescribed motion of group `group` ≥ 1.
    ///
    /// # Panics
    /// When the scenario has no such group.
    pub fn motion(&self, group: usize) -> &dyn BoundaryMotion {
        self.motions[group - 1].as_ref()
    }

    /// The motion of group `group` ≥ 1, to steer it between steps ([`BoundaryMotion::steer`]).
    ///
    /// # Panics
    /// When the scenario has no such group.
    pub fn motion_mut(&mut self, group: usize) -> &mut dyn BoundaryMotion {
        self.motions[group - 1].as_mut()
    }

    /// Fluid particles that left the domain so far (the first [`MAX_DEPARTURES`]).
    pub fn departures(&self) -> &[Departure] {
        &self.departures
    }

    /// Counters of the run so far.
    pub fn stats(&self) -> RunStats {
        self.stats
    }

    /// Free-surface flags of the last step (fluid and wall particles).
    pub fn surface(&self) -> &[bool] {
        &self.work.surface
    }

    /// Reference number density n0 of the number-density radius.
    pub fn n0(&self) -> f64 {
        self.radii.number_density.n0
    }

    /// The pressure Poisson system of the last step, over its unknowns (solver tests and benchmarks).
    pub fn pressure_system(&self) -> &SparseSystem {
        &self.work.system
    }

    /// The particle of each unknown of [`Simulation::pressure_system`].
    pub fn pressure_unknowns(&self) -> &[u32] {
        &self.work.particle_of
    }

    /// Neighbour lists of the last step (radius = the largest effective radius).
    pub fn neighbours(&self) -> &NeighbourList {
        &self.neighbours
    }

    /// The Δt the next step will take (s).
    pub fn next_dt(&self) -> f64 {
        if let Some(dt) = self.params.dt_fixed {
            return dt;
        }
        let p = &self.particles;
        let v2 = (0..p.len())
            .into_par_iter()
            .with_min_len(MIN_TASK)
            .filter(|&i| p.kind[i] == ParticleKind::Fluid)
            .map(|i| p.vx[i] * p.vx[i] + p.vy[i] * p.vy[i])
            .reduce(|| 0.0, f64::max);
        let courant = self.params.courant * self.params.particle_spacing / v2.sqrt().max(1e-12);
        courant.min(self.params.dt_max)
    }

    /// Advances to `end_time` (s), calling `observe` after every step; `observe` returning `false`
    /// stops the run with [`MpsError::Cancelled`].
    pub fn run_until(
        &mut self,
        end_time: f64,
        mut observe: impl FnMut(&Simulation) -> bool,
    ) -> Result<()> {
        while self.time < end_time - 1e-12 {
            self.step_toward(end_time)?;
            if !observe(self) {
                return Err(MpsError::Cancelled { time: self.time });
            }
        }
        Ok(())
    }

    /// One step of [`Simulation::next_dt`], shortened so as not to pass `end_time` (s).
    pub fn step_toward(&mut self, end_time: f64) -> Result<()> {
        let dt = self.next_dt().min(end_time - self.time).max(1e-9);
        self.step_with(dt)
    }

    /// One step with the Δt of [`Simulation::next_dt`].
    pub fn step(&mut self) -> Result<()> {
        let dt = self.next_dt();
        self.step_with(dt)
    }

    fn rebuild_neighbours(&mut self) {
        let started = Instant::now();
        if self.courant_limit().is_some() && !self.work.saved.holds_neighbours {
            // The list the explicit stage read stays in the saved state (its buffers swapped,
            // not copied) in case the step is taken again.
            std::mem::swap(&mut self.neighbours, &mut self.work.saved.neighbours);
            self.work.saved.holds_neighbours = true;
        }
        let p = &self.particles;
        let work = &mut self.work;
        work.active.clear();
        work.active.extend(p.kind.iter().map(|k| k.is_active()));
        work.listed.clear();
        work.listed
            .extend(p.kind.iter().map(|&k| k.has_neighbour_list()));
        self.neighbours
            .rebuild_for(&p.x, &p.y, &work.active, &work.listed, self.params.re_max());
        self.stats.stage_seconds.neighbours += started.elapsed().as_secs_f64();
    }

    /// Fluid outside the domain becomes [`ParticleKind::Outside`], at rest, without pressure;
    /// the first [`MAX_DEPARTURES`] are recorded ([`Simulation::departures`]).
    fn mark_outside(&mut self, time: f64) {
        let (p, domain, departures) = (&mut self.particles, &self.domain, &mut self.departures);
        parallel::serial(|| {
            for i in 0..p.len() {
                if p.kind[i] == ParticleKind::Fluid && !domain.contains(p.x[i], p.y[i]) {
                    if departures.len() < MAX_DEPARTURES {
                        departures.push(Departure {
                            id: p.id[i],
                            time,
                            x: p.x[i],
                            y: p.y[i],
                            vx: p.vx[i],
                            vy: p.vy[i],
                        });
                    }
                    p.kind[i] = ParticleKind::Outside;
                    p.vx[i] = 0.0;
                    p.vy[i] = 0.0;
                    p.pressure[i] = 0.0;
                }
            }
        });
    }

    /// One semi-implicit step of length `dt` (s), or shorter: with a
    /// [`SolverParams::courant_limit`], a step that ends above it is taken again from its start
    /// with half the Δt, up to [`MAX_REDOS`] times (counted in [`RunStats::redone_steps`]).
    pub fn step_with(&mut self, dt: f64) -> Result<()> {
        let sort_steps = u64::from(self.params.reorder_steps);
        if sort_steps > 0 && self.stats.steps.is_multiple_of(sort_steps) {
            self.sort_by_place();
        }
        let mut dt = dt;
        let mut redos = 0;
        let courant = loop {
            let guarded = self.courant_limit().filter(|_| redos < MAX_REDOS);
            if guarded.is_some() {
                self.save_state();
            }
            let courant = self.attempt(dt)?;
            match guarded {
                Some(limit) if courant > limit => {
                    self.restore_state();
                    self.stats.redone_steps += 1;
                    redos += 1;
                    dt *= 0.5;
                }
                _ => break courant,
            }
        };
        let t1 = self.time + dt;
        self.time = t1;
        if courant > self.stats.max_courant {
            self.stats.max_courant = courant;
            self.stats.max_courant_time = t1;
        }
        self.stats.steps += 1;
        self.stats.dt_min = self.stats.dt_min.min(dt);
        self.stats.dt_max = self.stats.dt_max.max(dt);
        self.check_finite()
    }

    /// The stages of one step of length `dt` (s) from the current time, which it leaves
    /// unchanged; returns the step's Courant number.
    fn attempt(&mut self, dt: f64) -> Result<f64> {
        let t0 = self.time;
        let t1 = t0 + dt;
        let started = Instant::now();
        self.explicit_stage(t0, t1, dt);
        self.mark_outside(t1);
        self.stats.stage_seconds.explicit += started.elapsed().as_secs_f64();

        self.rebuild_neighbours();

        let started = Instant::now();
        self.collisions(dt);
        self.number_density_and_surface();
        self.stats.stage_seconds.explicit += started.elapsed().as_secs_f64();

        let started = Instant::now();
        self.assemble_pressure_system(dt);
        self.stats.stage_seconds.ppe_assembly += started.elapsed().as_secs_f64();

        let started = Instant::now();
        self.solve_pressure()?;
        self.stats.stage_seconds.ppe_solve += started.elapsed().as_secs_f64();

        let started = Instant::now();
        let mut courant = self.correct(dt);
        if self.params.numerics.shifting != Shifting::None {
            courant = courant.max(self.shift(dt));
        }
        self.stats.stage_seconds.correction += started.elapsed().as_secs_f64();
        Ok(courant)
    }

    /// The Courant limit in force: [`SolverParams::courant_limit`], unless Δt is fixed.
    fn courant_limit(&self) -> Option<f64> {
        self.params
            .courant_limit
            .filter(|_| self.params.dt_fixed.is_none())
    }

    /// Keeps what a step changes (the particles' state, the departures so far, the neighbour
    /// list the explicit stage reads) so that [`Simulation::restore_state`] can take it back.
    /// The number density is not kept: every step computes it anew before it is read.
    fn save_state(&mut self) {
        let (p, saved) = (&self.particles, &mut self.work.saved);
        parallel::serial(|| {
            for (to, from) in [
                (&mut saved.x, &p.x),
                (&mut saved.y, &p.y),
                (&mut saved.vx, &p.vx),
                (&mut saved.vy, &p.vy),
                (&mut saved.pressure, &p.pressure),
            ] {
                to.clear();
                to.extend_from_slice(from);
            }
            saved.kind.clear();
            saved.kind.extend_from_slice(&p.kind);
        });
        saved.departures = self.departures.len();
        saved.holds_neighbours = false;
    }

    /// Takes the state back to the last [`Simulation::save_state`].
    fn restore_state(&mut self) {
        let (p, saved) = (&mut self.particles, &mut self.work.saved);
        parallel::serial(|| {
            for (to, from) in [
                (&mut p.x, &saved.x),
                (&mut p.y, &saved.y),
                (&mut p.vx, &saved.vx),
                (&mut p.vy, &saved.vy),
                (&mut p.pressure, &saved.pressure),
            ] {
                to.copy_from_slice(from);
            }
            p.kind.copy_from_slice(&saved.kind);
        });
        self.departures.truncate(saved.departures);
        if saved.holds_neighbours {
            std::mem::swap(&mut self.neighbours, &mut saved.neighbours);
            saved.holds_neighbours = false;
        }
    }

    fn check_finite(&self) -> Result<()> {
        let p = &self.particles;
        let bad = (0..p.len())
            .into_par_iter()
            .with_min_len(MIN_TASK)
            .find_first(|&i| {
                p.kind[i] == ParticleKind::Fluid
                    && !(p.x[i].is_finite() && p.y[i].is_finite() && p.pressure[i].is_finite())
            });
        match bad {
            None => Ok(()),
            Some(i) => Err(MpsError::Diverged {
                time: self.time,
                step: self.stats.steps,
                message: format!("particle {} has a non-finite position or pressure", p.id[i]),
            }),
        }
    }
}

/// Moves every fluid particle by at most [`REPLICATE_PERTURBATION`] l0 in x and y, by offsets
/// that depend only on the replicate number and the particle's id (SplitMix64).
fn perturb(particles: &mut Particles, replicate: u32, l0: f64) {
    let unit = |key: u64| {
        let mut z = key.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        // In [−1, 1).
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    };
    let amplitude = REPLICATE_PERTURBATION * l0;
    for i in 0..particles.len() {
        if particles.kind[i] == ParticleKind::Fluid {
            let key = (u64::from(replicate) << 33) | (u64::from(particles.id[i]) << 1);
            particles.x[i] += amplitude * unit(key);
            particles.y[i] += amplitude * unit(key | 1);
        }
    }
}
