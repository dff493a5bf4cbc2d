//! Runs one RunSpec: the flume in its own rayon pool, progress reports, frames, snapshots and the
//! result files. The CLI's `overtop run` and every worker slot go through [`execute`].

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::artifacts;
use crate::spec::CheckedSpec;
use overtop_mps::MpsError;
use overtop_mps::flume::{FlumeResult, FlumeRun};

/// Progress of a run, as heartbeats carry it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Progress {
    /// Simulated time reached (s).
    pub time: f64,
    /// End time (s).
    pub end_time: f64,
    /// time / end_time.
    pub fraction: f64,
    /// Steps so far.
    pub steps: u64,
    /// Wall time so far (s).
    pub wall_seconds: f64,
    /// Estimated wall time left (s), once there is something to extrapolate from.
    pub eta_seconds: Option<f64>,
}

/// Why a run did not produce a result.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The spec is invalid: final, a retry fails the same way.
    #[error("{0}")]
    Invalid(#[from] crate::spec::SpecError),
    /// The solver failed (diverged, pressure solve). Deterministic, so also final.
    #[error("solver error: {0}")]
    Solver(MpsError),
    /// Stopped by the progress callback (cancel, lost lease, shutdown).
    #[error("run stopped at t = {time:.3} s")]
    Stopped {
        /// Simulated time reached (s).
        time: f64,
    },
    /// Writing an output failed.
    #[error("writing outputs: {0}")]
    Io(#[from] std::io::Error),
    /// The thread pool could not be built.
    #[error("thread pool: {0}")]
    Pool(String),
}

impl RunError {
    /// True when running the same spec again cannot succeed (bad input or a deterministic solver
    /// failure); false for interruptions and environment failures, which are worth a retry.
    pub fn is_final(&self) -> bool {
        matches!(self, Self::Invalid(_) | Self::Solver(_))
    }
}

impl From<MpsError> for RunError {
    fn from(e: MpsError) -> Self {
        match e {
            MpsError::InvalidParameter { .. }
            | MpsError::InvalidScenario(_)
            | MpsError::Geometry(_) => Self::Invalid(e.into()),
            MpsError::Cancelled { time } => Self::Stopped { time },
            other => Self::Solver(other),
        }
    }
}

/// What a finished run hands back.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// The measurements.
    pub result: FlumeResult,
    /// `series.csv` as text.
    pub series_csv: String,
    /// Files written under the output folder (relative paths), when there was one.
    pub files: Vec<PathBuf>,
}

/// Seconds of wall time between two progress reports.
const PROGRESS_EVERY: f64 = 0.25;

/// Runs `spec` on `threads` threads. With `output_dir`, writes `result.json`, `series.csv`, the
/// frames and snapshots there. `progress` is called about every quarter second (and at the end);
/// returning false stops the run with [`RunError::Stopped`].
pub fn execute(
    spec: &CheckedSpec,
    threads: usize,
    output_dir: Option<&Path>,
    progress: &mut (dyn FnMut(&Progress) -> bool + Send),
) -> Result<RunOutcome, RunError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| RunError::Pool(e.to_string()))?;
    pool.install(|| execute_in_pool(spec, output_dir, progress))
}

fn execute_in_pool(
    spec: &CheckedSpec,
    output_dir: Option<&Path>,
    progress: &mut (dyn FnMut(&Progress) -> bool + Send),
) -> Result<RunOutcome, RunError> {
    let case = spec.case();
    let mut run = FlumeRun::new(case)?;
    let end = case.solver.end_time;
    let l0 = case.solver.params.particle_spacing;
    let started = Instant::now();
    let mut last_report = -1.0;
    let mut frames: Vec<(f64, String)> = Vec::new();
    let mut files: Vec<PathBuf> = Vec::new();
    let mut next_frame = 0.0;
    let mut snapshots: Vec<f64> = spec.outputs().snapshot_times.clone();
    snapshots.sort_by(f64::total_cmp);
    snapshots.reverse();
    let mut io_error: Option<std::io::Error> = None;
    if let Some(dir) = output_dir {
        std::fs::create_dir_all(dir)?;
    }
    let p_max = case.solver.params.density * case.solver.params.gravity * case.flume.depth * 1.5;
    let [full, close] = artifacts::flume_views(case);
    let mut write_outputs = |run: &FlumeRun, force_frame: bool| -> std::io::Result<()> {
        let Some(dir) = output_dir else {
            return Ok(());
        };
        let sim = run.simulation();
        let t = sim.time();
        let interval = spec.outputs().frame_interval;
        if interval > 0.0 && (t >= next_frame - 1e-9 || force_frame) {
            std::fs::create_dir_all(dir.join("frames"))?;
            let name = format!("frames/frame_{:05}.vtu", frames.len());
            std::fs::write(dir.join(&name), artifacts::vtu(sim.particles()))?;
            files.push(PathBuf::from(&name));
            frames.push((t, name));
            next_frame = ((t / interval).floor() + 1.0) * interval;
        }
        while snapshots.last().is_some_and(|&s| t >= s - 1e-9) {
            let s = snapshots.pop().unwrap_or(t);
            std::fs::create_dir_all(dir.join("snapshots"))?;
            for (suffix, view) in [("flume", full), ("structure", close)] {
                let name = format!("snapshots/t{s:07.3}_{suffix}.png");
                let png = artifacts::snapshot(sim.particles(), view, l0, p_max, t).png();
                std::fs::write(dir.join(&name), png)?;
                files.push(PathBuf::from(name));
            }
        }
        Ok(())
    };
    write_outputs(&run, false)?;
    let outcome = run.run(|run| {
        if let Err(e) = write_outputs(run, false) {
            io_error = Some(e);
            return false;
        }
        let wall = started.elapsed().as_secs_f64();
        if wall - last_report < PROGRESS_EVERY {
            return true;
        }
        last_report = wall;
        progress(&progress_of(run, end, wall))
    });
    if let Some(e) = io_error {
        return Err(e.into());
    }
    outcome?;
    let wall = started.elapsed().as_secs_f64();
    progress(&progress_of(&run, end, wall));
    let result = run.result();
    let series_csv = artifacts::series_csv(&run, &result);
    if let Some(dir) = output_dir {
        if !frames.is_empty() {
            std::fs::write(dir.join("frames.pvd"), artifacts::pvd(&frames))?;
            files.push(PathBuf::from("frames.pvd"));
        }
        artifacts::write_result(dir, &run, &result)?;
        files.push(PathBuf::from("result.json"));
        files.push(PathBuf::from("series.csv"));
    }
    Ok(RunOutcome {
        result,
        series_csv,
        files,
    })
}

fn progress_of(run: &FlumeRun, end: f64, wall: f64) -> Progress {
    let sim = run.simulation();
    let fraction = (sim.time() / end).clamp(0.0, 1.0);
    Progress {
        time: sim.time(),
        end_time: end,
        fraction,
        steps: sim.stats().steps,
        wall_seconds: wall,
        eta_seconds: (fraction > 0.01).then(|| wall * (1.0 - fraction) / fraction),
    }
}
