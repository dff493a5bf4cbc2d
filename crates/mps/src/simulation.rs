//! The semi-implicit MPS time step (Koshizuka & Oka 1996; DESIGN §2.3).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use rayon::prelude::*;

use crate::error::{MpsError, Result};
use crate::kernel::{LatticeConstants, weight};
use crate::linear::{self, CgWorkspace, SparseSystem};
use crate::neighbours::NeighbourList;
use crate::operators::{
    DIM, Positions, Weights, corrected_gradient_with, gradient_with, laplacian_vector,
    neighbourhood_minimum, number_density_and_weights,
};
use crate::parallel;
use crate::params::{
    AUTO_RECHECK_STEPS, MAX_PARTICLES, PressureGradient, PressureSolver, REPLICATE_PERTURBATION,
    Shifting, SolverParams, SourceTerm,
};
use crate::particles::{ParticleKind, Particles, STATIC};
use crate::scenario::{BoundaryMotion, Domain, Scenario};

/// Particles per parallel task in the per-particle loops (results never depend on it).
const MIN_TASK: usize = 256;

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
    /// [`SolverParams::courant`] (0.2) from the velocities before the step; with a fixed Δt
    /// (`dt_fixed`) this is the check of how far the run went beyond that.
    #[serde(default)]
    pub max_courant: f64,
    /// Simulated time (s) at the end of the step that reached `max_courant`.
    #[serde(default)]
    pub max_courant_time: f64,
    /// Attempts taken again with half their Δt under [`SolverParams::courant_limit`].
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
    /// Validates the settings and the scenario and prepares the first step.
    pub fn new(scenario: Scenario, params: SolverParams) -> Result<Self> {
        params.validate()?;
        let Scenario {
            particles,
            domain,
            motions,
        } = scenario;
        let n = particles.len();
        if n > MAX_PARTICLES {
            return Err(MpsError::parameter(
                "particle_spacing",
                format!("gives {n} particles, more than the cap of {MAX_PARTICLES}"),
            ));
        }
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

    /// u* = u + Δt (ν ∇²u + g) and r* = r + Δt u* for fluid; walls follow their motion.
    ///
    /// The viscous Laplacian uses the neighbour list of the previous step's predicted positions with the
    /// current distances (pairs that came within reach since then have w ≈ 0 and are left out).
    fn explicit_stage(&mut self, t0: f64, t1: f64, dt: f64) {
        let lap = self.radii.laplacian;
        let nu = self.params.kinematic_viscosity;
        let g = self.params.gravity;
        let p = &self.particles;
        let list = &self.neighbours;
        let (new_vx, new_vy) = (&mut self.work.new_vx, &mut self.work.new_vy);
        new_vx.resize(p.len(), 0.0);
        new_vy.resize(p.len(), 0.0);
        new_vx
            .par_iter_mut()
            .zip(new_vy.par_iter_mut())
            .enumerate()
            .with_min_len(MIN_TASK)
            .for_each(|(i, (ux, uy))| {
                if p.kind[i] != ParticleKind::Fluid {
                    return;
                }
                let [lx, ly] = if nu > 0.0 {
                    let at = Positions { x: &p.x, y: &p.y };
                    laplacian_vector(at, i, list.of(i), &lap, (&p.vx, &p.vy), |_| true)
                } else {
                    [0.0, 0.0]
                };
                *ux = p.vx[i] + dt * nu * lx;
                *uy = p.vy[i] + dt * (nu * ly - g);
            });
        let p = &mut self.particles;
        let moves = &mut self.work.moves;
        moves.clear();
        moves.extend(self.motions.iter().map(|m| {
            let (d0, d1) = (m.displacement(t0), m.displacement(t1));
            ([d1[0] - d0[0], d1[1] - d0[1]], m.velocity(t1))
        }));
        let moves = &*moves;
        let (xs, ys, vxs, vys) = (&mut p.x, &mut p.y, &mut p.vx, &mut p.vy);
        xs.par_iter_mut()
            .zip(ys.par_iter_mut())
            .zip(vxs.par_iter_mut().zip(vys.par_iter_mut()))
            .enumerate()
            .with_min_len(MIN_TASK)
            .for_each(|(i, ((x, y), (vx, vy)))| match p.kind[i] {
                ParticleKind::Fluid => {
                    *vx = new_vx[i];
                    *vy = new_vy[i];
                    *x += dt * *vx;
                    *y += dt * *vy;
                }
                ParticleKind::Wall | ParticleKind::Dummy if p.group[i] != STATIC => {
                    let (delta, velocity) = moves[p.group[i] as usize - 1];
                    *x += delta[0];
                    *y += delta[1];
                    *vx = velocity[0];
                    *vy = velocity[1];
                }
                _ => {}
            });
    }

    /// Collision guard: fluid pairs closer than α_c l0 and approaching exchange momentum with
    /// restitution e (equal masses), and the position moves with the velocity change.
    fn collisions(&mut self, dt: f64) {
        let limit = self.params.collision_distance * self.params.particle_spacing;
        if limit <= 0.0 {
            return;
        }
        let limit2 = limit * limit;
        let factor = 0.5 * (1.0 + self.params.restitution);
        let p = &self.particles;
        let list = &self.neighbours;
        let (new_vx, new_vy) = (&mut self.work.new_vx, &mut self.work.new_vy);
        new_vx
            .par_iter_mut()
            .zip(new_vy.par_iter_mut())
            .enumerate()
            .with_min_len(MIN_TASK)
            .for_each(|(i, (ux, uy))| {
                let (mut vx, mut vy) = (p.vx[i], p.vy[i]);
                if p.kind[i] == ParticleKind::Fluid {
                    for &j in list.of(i) {
                        let j = j as usize;
                        let (dx, dy) = (p.x[j] - p.x[i], p.y[j] - p.y[i]);
                        let d2 = dx * dx + dy * dy;
                        if d2 < limit2 && d2 > 0.0 {
                            let d = d2.sqrt();
                            let approach =
                                ((p.vx[i] - p.vx[j]) * dx + (p.vy[i] - p.vy[j]) * dy) / d;
                            if approach > 0.0 {
                                let change = factor * approach / d;
                                vx -= change * dx;
                                vy -= change * dy;
                            }
                        }
                    }
                }
                *ux = vx;
                *uy = vy;
            });
        let p = &mut self.particles;
        let (xs, ys, vxs, vys) = (&mut p.x, &mut p.y, &mut p.vx, &mut p.vy);
        let kind = &p.kind;
        xs.par_iter_mut()
            .zip(ys.par_iter_mut())
            .zip(vxs.par_iter_mut().zip(vys.par_iter_mut()))
            .enumerate()
            .with_min_len(MIN_TASK)
            .for_each(|(i, ((x, y), (vx, vy)))| {
                if kind[i] == ParticleKind::Fluid {
                    *x += dt * (new_vx[i] - *vx);
                    *y += dt * (new_vy[i] - *vy);
                    *vx = new_vx[i];
                    *vy = new_vy[i];
                }
            });
    }

    /// n* at the predicted positions and the free-surface flags (n* < β n0, and optionally too few
    /// neighbours).
    fn number_density_and_surface(&mut self) {
        let nd = self.radii.number_density;
        let beta_n0 = self.params.surface_beta * self.radii.number_density.n0;
        let min_neighbours = self
            .params
            .surface_neighbour_ratio
            .map(|r| r * self.radii.number_density.neighbours as f64);
        let p = &mut self.particles;
        let list = &self.neighbours;
        let n = p.len();
        let surface = &mut self.work.surface;
        surface.resize(n, false);
        // Every entry is written below (inactive particles have empty lists): no zeroing.
        let weights = &mut self.work.pair_weight;
        weights.resize(list.indices.len(), 0.0);
        // Task k takes particles k·MIN_TASK.. and their densities, flags and weights, which are
        // one contiguous piece of the list.
        let (x, y, kind) = (&p.x, &p.y, &p.kind);
        let particle = |task: usize| (task * MIN_TASK).min(n);
        let entry = |task: usize| list.offsets[particle(task)] as usize;
        type Parts<'a> = (&'a mut [f64], &'a mut [bool], &'a mut [f64]);
        parallel::for_each_block(
            0..n.div_ceil(MIN_TASK),
            (
                &mut p.number_density[..],
                &mut surface[..],
                &mut weights[..],
            ),
            &|(densities, flags, weights): Parts<'_>, start, middle| {
                let (d0, d1) = densities.split_at_mut(particle(middle) - particle(start));
                let (f0, f1) = flags.split_at_mut(particle(middle) - particle(start));
                let (w0, w1) = weights.split_at_mut(entry(middle) - entry(start));
                ((d0, f0, w0), (d1, f1, w1))
            },
            &|task, (densities, flags, piece): Parts<'_>| {
                let first = particle(task);
                let base = entry(task);
                for (i, (n, s)) in (first..).zip(densities.iter_mut().zip(flags)) {
                    let own = list.offsets[i] as usize - base..list.offsets[i + 1] as usize - base;
                    let (sum, count) = if kind[i].has_neighbour_list() {
                        let at = Positions { x, y };
                        number_density_and_weights(at, i, list.of(i), &nd, &mut piece[own])
                    } else {
                        (0.0, 0)
                    };
                    *n = sum;
                    *s = kind[i].has_pressure()
                        && (sum < beta_n0 || min_neighbours.is_some_and(|m| (count as f64) < m));
                }
            },
        );
    }

    /// Builds −(1/ρ)⟨∇²p⟩ + (α/Δt²) p = S over the fluid and wall particles that are not on the free
    /// surface (p = 0 there, Dirichlet).
    fn assemble_pressure_system(&mut self, dt: f64) {
        let p = &self.particles;
        let work = &mut self.work;
        let n = p.len();
        parallel::serial(|| {
            work.unknown.clear();
            work.unknown.resize(n, u32::MAX);
            work.particle_of.clear();
            for i in 0..n {
                if p.kind[i].has_pressure() && !work.surface[i] {
                    work.unknown[i] = work.particle_of.len() as u32;
                    work.particle_of.push(i as u32);
                }
            }
        });
        let lap = self.radii.laplacian;
        let grad = self.radii.gradient;
        let nd = self.radii.number_density;
        let coefficient = 2.0 * DIM / (lap.lambda * lap.n0 * self.params.density);
        let shift = self.params.compressibility / (dt * dt);
        let gamma = self.params.gamma();
        let source = self.params.source;
        let list = &self.neighbours;
        let unknown = &work.unknown;
        let cached = &work.pair_weight;
        let tasks = work.particle_of.len().div_ceil(MIN_TASK);
        if work.row_blocks.len() < tasks {
            work.row_blocks.resize_with(tasks, RowBlock::default);
        }
        work.row_blocks[..tasks]
            .par_iter_mut()
            .zip(work.particle_of.par_chunks(MIN_TASK))
            .for_each(|(shared, chunk)| {
                // Filled as a local and put back: the lengths that every push updates then live on
                // this thread's stack, not in a cache line shared with the neighbouring blocks.
                let mut block = std::mem::take(shared);
                block.clear();
                let RowBlock {
                    counts,
                    columns,
                    values,
                    diagonal,
                    rhs,
                    grounded,
                    ..
                } = &mut block;
                for &i in chunk {
                    let mut touches_surface = false;
                    let i = i as usize;
                    let (xi, yi) = (p.x[i], p.y[i]);
                    let mut diag = shift;
                    let before = columns.len();
                    let mut divergence = 0.0;
                    let own = &cached[list.offsets[i] as usize..list.offsets[i + 1] as usize];
                    let lap_weights = Weights::cached_or_computed(lap.re, nd.re, own);
                    let grad_weights = Weights::cached_or_computed(grad.re, nd.re, own);
                    for (k, &j) in list.of(i).iter().enumerate() {
                        let j = j as usize;
                        let (dx, dy) = (p.x[j] - xi, p.y[j] - yi);
                        let r2 = dx * dx + dy * dy;
                        if p.kind[j].has_pressure() {
                            let w = lap_weights.at(k, r2);
                            if w > 0.0 {
                                let a = coefficient * w;
                                diag += a;
                                if unknown[j] != u32::MAX {
                                    columns.push(unknown[j]);
                                    values.push(-a);
                                } else {
                                    touches_surface = true;
                                }
                            }
                        }
                        if source == SourceTerm::Mixed {
                            let w = grad_weights.at(k, r2);
                            divergence +=
                                ((p.vx[j] - p.vx[i]) * dx + (p.vy[j] - p.vy[i]) * dy) / r2 * w;
                        }
                    }
                    counts.push((columns.len() - before) as u32);
                    grounded.push(touches_surface);
                    diagonal.push(diag);
                    let compression = (p.number_density[i] - nd.n0) / nd.n0;
                    rhs.push(match source {
                        SourceTerm::Pnd => gamma * compression / (dt * dt),
                        SourceTerm::Mixed => {
                            -(1.0 - gamma) * DIM / grad.n0 * divergence / dt
                                + gamma * compression / (dt * dt)
                        }
                    });
                }
                *shared = block;
            });
        join_row_blocks(
            &work.row_blocks[..tasks],
            &mut work.entry_start,
            &mut work.system,
        );
        regularise_floating_clusters(
            &mut work.system,
            &mut work.row_blocks[..tasks],
            &mut work.reached,
        );
    }

    /// Gathers the warm start and picks this step's solver.
    fn prepare_pressure_solve(&mut self) -> PressureSolver {
        let work = &mut self.work;
        let p = &self.particles;
        let step = self.stats.steps;
        parallel::serial(|| {
            work.solution.clear();
            work.solution
                .extend(work.particle_of.iter().map(|&i| p.pressure[i as usize]));
        });
        // `auto` weighs the two solvers every AUTO_RECHECK_STEPS steps (the flow changes slowly)
        // and keeps its choice in between, so a conjugate-gradient step never pays for the
        // envelope's ordering.
        let solver = match (self.params.pressure_solver, work.auto_choice) {
            (PressureSolver::Auto, Some((choice, since))) if step < since + AUTO_RECHECK_STEPS => {
                choice
            }
            (PressureSolver::Auto, _) => PressureSolver::Auto,
            (other, _) => other,
        };
        if !matches!(solver, PressureSolver::Auto | PressureSolver::Envelope) {
            return solver;
        }
        parallel::serial(|| {
            work.key_x.clear();
            work.key_x
                .extend(work.particle_of.iter().map(|&i| p.x[i as usize]));
            work.key_y.clear();
            work.key_y
                .extend(work.particle_of.iter().map(|&i| p.y[i as usize]));
        });
        let envelope_work = work
            .envelope
            .analyse(&work.system, &work.key_x, &work.key_y);
        let envelope_cost = linear::envelope_cost(envelope_work, work.particle_of.len());
        let cg_cost =
            linear::conjugate_gradient_cost(self.params.pressure_preconditioner, &work.system);
        let chosen = if solver == PressureSolver::Envelope || envelope_cost < cg_cost {
            PressureSolver::Envelope
        } else {
            PressureSolver::ConjugateGradient
        };
        if solver == PressureSolver::Auto {
            work.auto_choice = Some((chosen, step));
        }
        chosen
    }

    fn solve_pressure(&mut self) -> Result<()> {
        // The serial parts (gathering the warm start and the envelope's keys, scattering the
        // pressure) keep rayon's other threads awake for the loops that follow.
        let solver = self.prepare_pressure_solve();
        let work = &mut self.work;
        let p = &mut self.particles;
        let m = work.particle_of.len();
        let params = &self.params;
        let outcome = match solver {
            PressureSolver::Envelope => work.envelope.factor(&work.system).map(|()| {
                work.envelope.solve(&work.system, &mut work.solution);
                linear::SolveStats {
                    iterations: 0,
                    relative_residual: 0.0,
                }
            }),
            PressureSolver::Auto | PressureSolver::ConjugateGradient => linear::conjugate_gradient(
                &work.system,
                &mut work.solution,
                params.pressure_tolerance,
                params.pressure_max_iterations,
                params.pressure_preconditioner,
                &mut work.cg,
            ),
            PressureSolver::Cholesky => linear::cholesky(&work.system, &mut work.solution),
        };
        let stats = outcome.map_err(|message| MpsError::PressureSolve {
            step: self.stats.steps,
            message,
        })?;
        self.stats.ppe_iterations += stats.iterations as u64;
        parallel::serial(|| {
            p.pressure.fill(0.0);
            for k in 0..m {
                p.pressure[work.particle_of[k] as usize] = work.solution[k];
            }
        });
        Ok(())
    }

    /// u = u* − (Δt/ρ)⟨∇p⟩ with the minimum-pressure gradient (Koshizuka, Nobe & Oka 1998) of the
    /// pressure clipped at 0; r = r* + Δt (u − u*).
    ///
    /// Returns the step's Courant number (see [`RunStats::max_courant`]).
    fn correct(&mut self, dt: f64) -> f64 {
        let grad = self.radii.gradient;
        let nd_re = self.radii.number_density.re;
        let cached = &self.work.pair_weight;
        let factor = dt / self.params.density;
        let p = &self.particles;
        let clipped = &mut self.work.clipped;
        clipped.clear();
        clipped.extend(p.pressure.iter().map(|&q| q.max(0.0)));
        let list = &self.neighbours;
        let (new_vx, new_vy) = (&mut self.work.new_vx, &mut self.work.new_vy);
        let clipped = &*clipped;
        let corrected = self.params.numerics.pressure_gradient == PressureGradient::Corrected;
        let minima = &mut self.work.minimum;
        if corrected {
            // Every pressure carrier's minimum first: the pair term reads both ends'.
            minima.resize(p.len(), 0.0);
            minima
                .par_iter_mut()
                .enumerate()
                .with_min_len(MIN_TASK)
                .for_each(|(i, m)| {
                    *m = if p.kind[i].has_pressure() {
                        let at = Positions { x: &p.x, y: &p.y };
                        let carries = |j: usize| p.kind[j].has_pressure();
                        neighbourhood_minimum(at, i, list.of(i), &grad, clipped, carries)
                    } else {
                        0.0
                    };
                });
        }
        let minima = &*minima;
        new_vx
            .par_iter_mut()
            .zip(new_vy.par_iter_mut())
            .enumerate()
            .with_min_len(MIN_TASK)
            .for_each(|(i, (ux, uy))| {
                if p.kind[i] != ParticleKind::Fluid {
                    return;
                }
                let at = Positions { x: &p.x, y: &p.y };
                let carries_pressure = |j: usize| p.kind[j].has_pressure();
                let own = &cached[list.offsets[i] as usize..list.offsets[i + 1] as usize];
                let weights = Weights::cached_or_computed(grad.re, nd_re, own);
                let [gx, gy] = if corrected {
                    corrected_gradient_with(
                        at,
                        i,
                        list.of(i),
                        weights,
                        &grad,
                        clipped,
                        minima,
                        carries_pressure,
                    )
                } else {
                    let minimum =
                        neighbourhood_minimum(at, i, list.of(i), &grad, clipped, carries_pressure);
                    gradient_with(
                        at,
                        i,
                        list.of(i),
                        weights,
                        &grad,
                        clipped,
                        minimum,
                        carries_pressure,
                    )
                };
                *ux = -factor * gx;
                *uy = -factor * gy;
            });
        let fastest = move_fluid(&mut self.particles, |i| {
            [dt * new_vx[i], dt * new_vy[i], new_vx[i], new_vy[i]]
        });
        fastest.sqrt() * dt / self.params.particle_spacing
    }

    /// Fickian particle shifting ([`Shifting::Fickian`]) at the corrected positions; returns the
    /// Courant number of the shifted velocities.
    fn shift(&mut self, dt: f64) -> f64 {
        let l0 = self.params.particle_spacing;
        let coefficient = self.params.numerics.shifting_coefficient * l0 * dt;
        let nd = self.radii.number_density;
        let (re, re2, cap) = (nd.re, nd.re * nd.re, SHIFT_CAP * l0);
        let p = &self.particles;
        let list = &self.neighbours;
        let surface = &self.work.surface;
        let shift = &mut self.work.shift;
        shift.resize(p.len(), [0.0; 4]);
        shift
            .par_iter_mut()
            .enumerate()
            .with_min_len(MIN_TASK)
            .for_each(|(i, out)| {
                *out = [0.0; 4];
                if p.kind[i] != ParticleKind::Fluid {
                    return;
                }
                let d = coefficient * p.vx[i].hypot(p.vy[i]);
                if d == 0.0 {
                    return;
                }
                let (mut gx, mut gy, mut cx, mut cy) = (0.0, 0.0, 0.0, 0.0);
                let mut near_surface = surface[i];
                let (mut ux, mut uy) = ([0.0; 2], [0.0; 2]);
                let at = Positions { x: &p.x, y: &p.y };
                for &j in list.of(i) {
                    let j = j as usize;
                    let (dx, dy, r2) = at.offset(i, j);
                    if r2 >= re2 || r2 == 0.0 {
                        continue;
                    }
                    let r = r2.sqrt();
                    let f = re / (r2 * r);
                    gx += f * dx;
                    gy += f * dy;
                    cx += dx;
                    cy += dy;
                    if p.kind[j] == ParticleKind::Fluid {
                        near_surface |= surface[j];
                        let w = weight(r, re) / r2;
                        let (dux, duy) = (p.vx[j] - p.vx[i], p.vy[j] - p.vy[i]);
                        ux[0] += dux * dx * w;
                        ux[1] += dux * dy * w;
                        uy[0] += duy * dx * w;
                        uy[1] += duy * dy * w;
                    }
                }
                let (mut sx, mut sy) = (-d * gx / nd.n0, -d * gy / nd.n0);
                if near_surface {
                    // Only along the surface: the normal points away from the neighbours' centroid.
                    let c = cx.hypot(cy);
                    if c > 0.0 {
                        let (nx, ny) = (-cx / c, -cy / c);
                        let along = sx * nx + sy * ny;
                        sx -= along * nx;
                        sy -= along * ny;
                    }
                }
                let length = sx.hypot(sy);
                if length > cap {
                    sx *= cap / length;
                    sy *= cap / length;
                }
                // ∇u with the number density's radius and constants, whose weights these are.
                let k = DIM / nd.n0;
                *out = [
                    sx,
                    sy,
                    k * (ux[0] * sx + ux[1] * sy),
                    k * (uy[0] * sx + uy[1] * sy),
                ];
            });
        let shift = &*shift;
        move_fluid(&mut self.particles, |i| shift[i]).sqrt() * dt / l0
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

/// Adds `change(i)` = [Δx, Δy, Δu_x, Δu_y] to every fluid particle (the pressure correction,
/// the shifting) and returns the largest |u|² of the fluid after it, in the same pass (a maximum
/// is exact in any order).
fn move_fluid(p: &mut Particles, change: impl Fn(usize) -> [f64; 4] + Sync) -> f64 {
    let (xs, ys, vxs, vys) = (&mut p.x, &mut p.y, &mut p.vx, &mut p.vy);
    let kind = &p.kind;
    xs.par_iter_mut()
        .zip(ys.par_iter_mut())
        .zip(vxs.par_iter_mut().zip(vys.par_iter_mut()))
        .enumerate()
        .with_min_len(MIN_TASK)
        .map(|(i, ((x, y), (vx, vy)))| {
            if kind[i] != ParticleKind::Fluid {
                return 0.0;
            }
            let [dx, dy, dvx, dvy] = change(i);
            *vx += dvx;
            *vy += dvy;
            *x += dx;
            *y += dy;
            *vx * *vx + *vy * *vy
        })
        .reduce(|| 0.0, f64::max)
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

/// Joins the assembly tasks' rows into `system` (in parallel: each task's rows and entries go to
/// their own part of the arrays). `entry_start` receives the entries before each task.
fn join_row_blocks(blocks: &[RowBlock], entry_start: &mut Vec<u32>, system: &mut SparseSystem) {
    parallel::join_offsets(&mut system.row_offsets, entry_start, blocks, &|b| {
        (&b.counts, b.columns.len())
    });
    parallel::join_parts(&mut system.columns, blocks, &|b| &b.columns);
    parallel::join_parts(&mut system.values, blocks, &|b| &b.values);
    parallel::join_parts(&mut system.diagonal, blocks, &|b| &b.diagonal);
    parallel::join_parts(&mut system.rhs, blocks, &|b| &b.rhs);
}

/// Rows of a connected cluster of unknowns with no Dirichlet (free-surface) neighbour would make the
/// matrix singular when α = 0 and nearly so otherwise; as in the Koshizuka textbook code, such a
/// cluster's diagonal is doubled, which makes it strictly diagonally dominant. `blocks` are the
/// assembly's row blocks of `MIN_TASK` rows (`grounded`: the row has a free-surface neighbour);
/// `reached` receives the rows connected to a grounded one.
///
/// Each block floods the matrix graph from its own grounded rows, in parallel. A row is marked
/// before it is pushed; two blocks may both see it unmarked and push it, which only repeats work.
/// The marked rows end as exactly those connected to a grounded row, whatever the order, so the
/// result does not depend on the thread count.
fn regularise_floating_clusters(
    system: &mut SparseSystem,
    blocks: &mut [RowBlock],
    reached: &mut Vec<AtomicBool>,
) {
    let m = system.len();
    debug_assert!(
        blocks
            .iter()
            .rev()
            .skip(1)
            .all(|b| b.counts.len() == MIN_TASK)
    );
    reached.resize_with(m, || AtomicBool::new(false));
    let rows_of = |b: &RowBlock| b.counts.len();
    parallel::fill_pieces(&mut reached[..m], blocks, &rows_of, &|_, b, piece| {
        for (r, &g) in piece.iter_mut().zip(&b.grounded) {
            *r.get_mut() = g;
        }
    });
    let reached = &reached[..m];
    let (offsets, columns) = (&system.row_offsets, &system.columns);
    blocks.par_iter_mut().enumerate().for_each(|(k, block)| {
        let first = k * MIN_TASK;
        let RowBlock {
            grounded, stack, ..
        } = block;
        stack.clear();
        stack.extend(
            grounded
                .iter()
                .enumerate()
                .filter(|&(_, &g)| g)
                .map(|(r, _)| (first + r) as u32),
        );
        while let Some(row) = stack.pop() {
            let row = row as usize;
            for &c in &columns[offsets[row] as usize..offsets[row + 1] as usize] {
                if !reached[c as usize].load(Ordering::Relaxed) {
                    reached[c as usize].store(true, Ordering::Relaxed);
                    stack.push(c);
                }
            }
        }
    });
    system
        .diagonal
        .par_chunks_mut(MIN_TASK)
        .zip(reached.par_chunks(MIN_TASK))
        .for_each(|(diagonal, reached)| {
            for (d, r) in diagonal.iter_mut().zip(reached) {
                if !r.load(Ordering::Relaxed) {
                    *d *= 2.0;
                }
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows 0, 2, 4, … form one chain and rows 1, 3, 5, … another (row i is coupled to i ± 2), across
    /// three row blocks; only row 598 has a free-surface neighbour. The even chain is reached, the
    /// odd one is a floating cluster and gets its diagonal doubled, on any number of threads.
    #[test]
    fn a_cluster_without_a_free_surface_neighbour_is_doubled_and_only_it() {
        let m = 600;
        let mut blocks: Vec<RowBlock> = Vec::new();
        for first in (0..m).step_by(MIN_TASK) {
            let mut block = RowBlock::default();
            for i in first..(first + MIN_TASK).min(m) {
                let neighbours: Vec<u32> = [i.wrapping_sub(2), i + 2]
                    .into_iter()
                    .filter(|&j| j < m)
                    .map(|j| j as u32)
                    .collect();
                block.counts.push(neighbours.len() as u32);
                block.values.extend(neighbours.iter().map(|_| -1.0));
                block.columns.extend(neighbours);
                block.diagonal.push(4.0);
                block.rhs.push(0.0);
                block.grounded.push(i == 598);
            }
            blocks.push(block);
        }
        for threads in [1, 2, 3] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool");
            let (mut system, mut starts, mut reached) = Default::default();
            pool.install(|| {
                join_row_blocks(&blocks, &mut starts, &mut system);
                regularise_floating_clusters(&mut system, &mut blocks, &mut reached);
            });
            let system: SparseSystem = system;
            for (i, &d) in system.diagonal.iter().enumerate() {
                let expected = if i % 2 == 0 { 4.0 } else { 8.0 };
                assert_eq!(d, expected, "row {i}, {threads} threads");
            }
            assert_eq!(system.len(), m);
            assert_eq!(system.columns.len(), 2 * (m - 2));
        }
    }
}
