//! The solver flags shared by `overtop validate` and `overtop bench`.

use super::*;

#[derive(Debug, Clone, Copy, ValueEnum)]
pub(super) enum Source {
    Pnd,
    Mixed,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub(super) enum Solver {
    /// Envelope Cholesky or conjugate gradient, by estimated cost (re-decided every 50 steps).
    Auto,
    /// Preconditioned conjugate gradient (see --preconditioner; default multigrid).
    Cg,
    /// Envelope (skyline) Cholesky over the x-ordered unknowns, in two slabs factored side by side.
    Envelope,
    /// faer's sparse Cholesky.
    Cholesky,
}

impl From<Solver> for PressureSolver {
    fn from(s: Solver) -> Self {
        match s {
            Solver::Auto => PressureSolver::Auto,
            Solver::Cg => PressureSolver::ConjugateGradient,
            Solver::Envelope => PressureSolver::Envelope,
            Solver::Cholesky => PressureSolver::Cholesky,
        }
    }
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub(super) enum Precond {
    /// Diagonal (Jacobi).
    Jacobi,
    /// Block incomplete Cholesky.
    BlockIc,
    /// Aggregation multigrid W-cycle (the default).
    Multigrid,
}

impl From<Precond> for Preconditioner {
    fn from(p: Precond) -> Self {
        match p {
            Precond::Jacobi => Preconditioner::Jacobi,
            Precond::BlockIc => Preconditioner::BlockIncompleteCholesky,
            Precond::Multigrid => Preconditioner::Multigrid,
        }
    }
}

/// Solver settings shared by the subcommands.
#[derive(Debug, Args)]
pub(super) struct SolverArgs {
    /// Particle spacing l0 (m); default depends on the case.
    #[arg(long, allow_negative_numbers = true)]
    pub(super) spacing: Option<f64>,
    /// PPE source term.
    #[arg(long, value_enum)]
    pub(super) source: Option<Source>,
    /// PPE linear solver.
    #[arg(long, value_enum)]
    pub(super) pressure_solver: Option<Solver>,
    /// Preconditioner of the conjugate gradient.
    #[arg(long, value_enum)]
    pub(super) preconditioner: Option<Precond>,
    /// Any other solver settings, as a JSON object of the RunSpec's `solver` fields (e.g.
    /// '{"pressure_gradient": "corrected", "restitution": 1.0}'); the flags above override it.
    #[arg(long, value_name = "JSON")]
    pub(super) solver_json: Option<String>,
    /// rayon threads (default: all cores).
    #[arg(long)]
    pub(super) threads: Option<usize>,
    /// Print a machine-readable summary as JSON on stdout.
    #[arg(long)]
    pub(super) json: bool,
}

impl SolverArgs {
    pub(super) fn params(&self, default_spacing: f64) -> Result<SolverParams> {
        let mut params = SolverParams {
            particle_spacing: default_spacing,
            ..Default::default()
        };
        if let Some(json) = &self.solver_json {
            let serde_json::Value::Object(fields) =
                serde_json::from_str(json).context("--solver-json is not valid JSON")?
            else {
                anyhow::bail!("--solver-json must be a JSON object of solver fields");
            };
            let serde_json::Value::Object(mut merged) = serde_json::to_value(&params)? else {
                unreachable!("solver settings serialise as an object")
            };
            merged.extend(fields);
            params = serde_json::from_value(serde_json::Value::Object(merged))
                .context("--solver-json")?;
        }
        if let Some(spacing) = self.spacing {
            params.particle_spacing = spacing;
        }
        if let Some(source) = self.source {
            params.source = match source {
                Source::Pnd => SourceTerm::Pnd,
                Source::Mixed => SourceTerm::Mixed,
            };
        }
        if let Some(solver) = self.pressure_solver {
            params.pressure_solver = solver.into();
        }
        if let Some(p) = self.preconditioner {
            params.pressure_preconditioner = p.into();
        }
        Ok(params)
    }

    pub(super) fn pool(&self) -> Result<rayon::ThreadPool> {
        let mut builder = rayon::ThreadPoolBuilder::new();
        if let Some(n) = self.threads {
            anyhow::ensure!(n >= 1, "--threads must be at least 1");
            builder = builder.num_threads(n);
        }
        builder.build().context("starting the thread pool")
    }
}
