//! The solver benchmark (DESIGN §7): the dam break with 4050 fluid particles at a fixed Δt, timed per
//! stage, on a chosen number of threads. Timing lives here, never in tests.
//!
//! Its measured figures against the C++ MPS codes and the targets, with what limits one and
//! two threads, are in `docs/performance.md` (section "The dam-break benchmark").

use serde::{Deserialize, Serialize};

use crate::error::{MpsError, Result};
use crate::params::SolverParams;
use crate::particles::ParticleKind;
use crate::simulation::{Simulation, StageTimes};
use crate::validation::dam_break::DamBreakCase;

/// Benchmark settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchCase {
    /// Simulated time (s). Default 0.2.
    pub end_time: f64,
    /// Fixed Δt (s). Default 2e-4.
    pub dt: f64,
    /// Column width over l0. Default 45 (4050 fluid particles).
    pub divisions: f64,
}

impl Default for BenchCase {
    fn default() -> Self {
        Self {
            end_time: 0.2,
            dt: 2.0e-4,
            divisions: 45.0,
        }
    }
}

impl BenchCase {
    /// The dam break this benchmark runs (walls 6a tall, so that nothing leaves), and `params` with
    /// its spacing and fixed Δt.
    pub fn dam_break(&self, params: &SolverParams) -> (DamBreakCase, SolverParams) {
        let dam = DamBreakCase {
            end_time: self.end_time,
            tank_height: 0.876,
            ..Default::default()
        };
        let params = SolverParams {
            particle_spacing: dam.column_width / self.divisions,
            dt_fixed: Some(self.dt),
            ..params.clone()
        };
        (dam, params)
    }
}

/// What one benchmark run measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    /// rayon threads used.
    pub threads: usize,
    /// Particles of all kinds.
    pub particles: usize,
    /// Fluid particles.
    pub fluid: usize,
    /// Steps taken.
    pub steps: u64,
    /// Wall time of the stepping loop (s).
    pub wall_seconds: f64,
    /// Particles (all kinds) × steps per wall second.
    pub particle_steps_per_second: f64,
    /// Fluid particles × steps per wall second.
    pub fluid_particle_steps_per_second: f64,
    /// Mean conjugate-gradient iterations per step.
    pub ppe_iterations_per_step: f64,
    /// Largest Courant number of the run and when it came ([`crate::RunStats::max_courant`]). At
    /// the dam break's fixed Δt it is 0.15 over 0–0.2 s, within the 0.2 that the Courant-limited
    /// Δt keeps; in the 0–1 s run it is 0.33 at t = 0.268 s and reaches 0.45 at t = 0.869 s
    /// (`numerics.5`, one thread; the 0.90 at 0.86 s these docs gave before is not what the
    /// binary measures).
    pub max_courant: f64,
    /// Simulated time of `max_courant` (s).
    pub max_courant_time: f64,
    /// Wall time per stage (s).
    pub stages: StageTimes,
}

/// Runs the benchmark on a fresh rayon pool of `threads` threads.
pub fn run(case: &BenchCase, params: &SolverParams, threads: usize) -> Result<BenchReport> {
    let pool = pool(threads)?;
    let (dam, params) = case.dam_break(params);
    let params = params.check()?;
    let scenario = dam.scenario(&params)?;
    let particles = scenario.particles.len();
    let fluid = scenario.particles.count(ParticleKind::Fluid);
    pool.install(|| {
        let mut sim = Simulation::new(scenario, params)?;
        let started = std::time::Instant::now();
        sim.run_until(case.end_time, |_| true)?;
        let wall_seconds = started.elapsed().as_secs_f64();
        let stats = sim.stats();
        Ok(BenchReport {
            threads,
            particles,
            fluid,
            steps: stats.steps,
            wall_seconds,
            particle_steps_per_second: particles as f64 * stats.steps as f64 / wall_seconds,
            fluid_particle_steps_per_second: fluid as f64 * stats.steps as f64 / wall_seconds,
            ppe_iterations_per_step: stats.ppe_iterations as f64 / stats.steps as f64,
            max_courant: stats.max_courant,
            max_courant_time: stats.max_courant_time,
            stages: stats.stage_seconds,
        })
    })
}

/// What `copies` single-thread runs of the benchmark measured when they ran at the same time, each on
/// its own thread (as a sweep's local slots run their jobs): what that many cores of this machine
/// deliver on this case when the runs share nothing, to set one run on that many threads against.
/// (Like every timing here it scatters: on the 2-core VM the pair made 1.6–2.25× one run alone.)
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IndependentReport {
    /// Runs at the same time.
    pub copies: usize,
    /// Wall time from the start of all the runs to the end of the last, set-up included (s).
    pub wall_seconds: f64,
    /// The sum of the runs' particle-steps per second (each timed over its own stepping loop, as
    /// [`BenchReport::particle_steps_per_second`]; the runs take the same steps, so they end
    /// within a few per cent of each other).
    pub particle_steps_per_second: f64,
    /// Each run's own report.
    pub runs: Vec<BenchReport>,
}

/// Runs `copies` single-thread benchmarks at the same time, each on its own thread and rayon pool.
pub fn run_independent(
    case: &BenchCase,
    params: &SolverParams,
    copies: usize,
) -> Result<IndependentReport> {
    let started = std::time::Instant::now();
    let runs = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..copies.max(1))
            .map(|_| scope.spawn(|| run(case, params, 1)))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect::<Result<Vec<_>>>()
    })?;
    Ok(IndependentReport {
        copies: runs.len(),
        wall_seconds: started.elapsed().as_secs_f64(),
        particle_steps_per_second: runs.iter().map(|r| r.particle_steps_per_second).sum(),
        runs,
    })
}

/// A fresh rayon pool of `threads` threads.
fn pool(threads: usize) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| MpsError::parameter("threads", e.to_string()))
}

/// The flume of the benchmark: the study's case 8 on the reflective breakwater (l = 0.6 m,
/// h' = 0.05 m, hc = 0.04 m), `end_time` seconds of it, with `params`.
pub fn flume_case_8(end_time: f64, params: &SolverParams) -> crate::flume::FlumeCase {
    use crate::flume::{BreakwaterKind, BreakwaterSpec, FlumeCase, SolverSpec, WaveSpec};
    FlumeCase {
        wave: WaveSpec {
            case: Some(8),
            ..Default::default()
        },
        breakwater: BreakwaterSpec {
            kind: BreakwaterKind::Reflective,
            slope_length: 0.6,
            toe_depth: 0.05,
            crest_height: 0.04,
            ..Default::default()
        },
        solver: SolverSpec {
            end_time,
            params: params.clone(),
        },
        ..Default::default()
    }
}

/// The flume benchmark: the study's case 8 on the reflective breakwater (l = 0.6 m, h' = 0.05 m,
/// hc = 0.04 m, l0 = 0.02 m), `end_time` seconds of it (8 s is the whole experiment), on a fresh
/// pool of `threads` threads.
pub fn run_flume(end_time: f64, params: &SolverParams, threads: usize) -> Result<BenchReport> {
    let pool = pool(threads)?;
    let case = flume_case_8(end_time, params).check()?;
    pool.install(|| {
        let mut run = crate::flume::FlumeRun::new(&case)?;
        run.run(|_| true)?;
        let r = run.result();
        let stats = run.simulation().stats();
        let steps = stats.steps.max(1) as f64;
        Ok(BenchReport {
            threads,
            particles: r.particles.total,
            fluid: r.particles.fluid,
            steps: stats.steps,
            wall_seconds: r.run.wall_seconds,
            particle_steps_per_second: r.run.particle_steps_per_second,
            fluid_particle_steps_per_second: r.particles.fluid as f64 * steps / r.run.wall_seconds,
            ppe_iterations_per_step: stats.ppe_iterations as f64 / steps,
            max_courant: stats.max_courant,
            max_courant_time: stats.max_courant_time,
            stages: stats.stage_seconds,
        })
    })
}
