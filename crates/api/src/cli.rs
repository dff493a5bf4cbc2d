//! Command-line interface. Subcommands map onto library calls; no logic of their own.

use std::io::{IsTerminal, Write};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};
use overtop_mps::linear::Preconditioner;
use overtop_mps::validation::dam_break::DamBreakCase;
use overtop_mps::validation::still_water::StillWaterCase;
use overtop_mps::{PressureSolver, SolverParams, SourceTerm};

/// overtop: numerical wave-flume experiments on overtopping breakwaters (2D MPS).
#[derive(Debug, Parser)]
#[command(
    name = "overtop",
    version,
    about = "Numerical wave-flume experiments on overtopping breakwaters (2D MPS), as a shared job service"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Log lines as text, or as one JSON object per line whose `span` holds the fields of the
    /// request (`id`, `client`, `job`, `worker`) or of the worker's job (`job`, `attempt`, `worker`).
    #[arg(long, global = true, value_enum, default_value_t = LogFormat::Text)]
    log_format: LogFormat,
}

/// How log lines are written (on stderr).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object per line.
    Json,
}

/// The `--log-format` of this process, for [`init_tracing`].
static LOG_FORMAT: std::sync::OnceLock<LogFormat> = std::sync::OnceLock::new();

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a validation case of the solver and compare it with its reference.
    Validate {
        #[command(subcommand)]
        case: ValidateCase,
    },
    /// Run one flume experiment (a RunSpec file and/or flags) and write its output folder.
    Run(crate::run::RunArgs),
    /// Sample a spec's flume without running it: particle counts, the geometry audit, a PNG.
    Geometry(crate::geometry::GeometryArgs),
    /// Serve the API over the SQLite queue, with local worker slots.
    Serve(ServeArgs),
    /// Join a server as a worker: lease jobs over HTTP and run them.
    Worker(WorkerArgs),
    /// Reproduce the reference study's figures through the service and write REPORT.md.
    Reproduce(ReproduceArgs),
    /// Print the SHA-256 of a token secret, for the `[[tokens]]` of the config.
    TokenHash {
        /// The secret.
        secret: String,
    },
    /// Benchmark the solver (dam break, the study's case 8) and the job queue.
    Bench(BenchArgs),
    /// Operate on a server's database: backup, restore, tokens, retention's prune.
    Admin(crate::admin::AdminArgs),
    /// Exit 0 when URL answers 200 in time, 1 otherwise: the containers' health check, with no
    /// curl in the image (e.g. `overtop probe http://127.0.0.1:8080/readyz`).
    Probe {
        /// `http://host:port/path`.
        url: String,
        /// Seconds to wait for the answer.
        #[arg(long, default_value_t = 5.0)]
        timeout: f64,
    },
}

#[derive(Debug, Args)]
struct ServeArgs {
    /// Listen address (server.bind), e.g. 127.0.0.1:8080; port 0 picks a free one.
    #[arg(long)]
    bind: Option<String>,
    /// SQLite database file (server.database).
    #[arg(long)]
    database: Option<std::path::PathBuf>,
    /// Local worker slots (server.local_slots); default one per core, 0 for none.
    #[arg(long)]
    slots: Option<usize>,
    /// Solver threads per local slot (server.threads_per_slot).
    #[arg(long)]
    threads_per_slot: Option<usize>,
    /// Lease length in seconds (server.lease_seconds).
    #[arg(long, allow_negative_numbers = true)]
    lease_seconds: Option<f64>,
    /// Configuration file (see config/default.toml).
    #[arg(long)]
    config: Option<std::path::PathBuf>,
}

#[derive(Debug, Args)]
struct ReproduceArgs {
    /// A running server to submit to; default: an embedded server with local workers.
    #[arg(long)]
    server: Option<String>,
    /// Bearer token with the submit role (or OVERTOP_TOKEN).
    #[arg(long, env = "OVERTOP_TOKEN")]
    token: Option<String>,
    /// Output folder.
    #[arg(long, short, default_value = "reproduction")]
    out: std::path::PathBuf,
    /// SQLite file of the embedded server (default: <out>/reproduce.db, so a rerun resumes).
    #[arg(long)]
    database: Option<std::path::PathBuf>,
    /// Particle spacing l0 in m (the study's 0.02; the quick set uses 0.04). A list
    /// (`0.02,0.01,0.005`) runs every level and writes the convergence table over them (observed
    /// order and Richardson extrapolation from three levels); the report's figures are the finest.
    #[arg(
        long,
        default_value = "0.02",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    spacing: Vec<f64>,
    /// Simulated time per run in s.
    #[arg(long, default_value_t = 8.0, allow_negative_numbers = true)]
    end_time: f64,
    /// The reduced set for CI: 13 runs at l0 = 0.04 m.
    #[arg(long)]
    quick: bool,
    /// Local worker slots of the embedded server (default: one per core).
    #[arg(long)]
    slots: Option<usize>,
    /// Measure N wave periods one by one at every point (measurement.waves; the paddle absorbs
    /// and the end time follows), with each Q/HL's 95 % interval over its waves; 0: the study's
    /// single window of --end-time.
    #[arg(long, default_value_t = 0)]
    waves: u32,
    /// Runs of every point (solver.replicate = 0 … N − 1, the fluid moved by ≤ 10⁻⁶ l0): each
    /// finding is decided on every replicate set, and "undecided" where they disagree.
    #[arg(long, default_value_t = 1)]
    replicates: u32,
    /// Only these figures, comma separated (fig3, fig5, fig7, fig9, fig10, fig12).
    #[arg(long, value_delimiter = ',')]
    figures: Vec<String>,
}

#[derive(Debug, Args)]
struct WorkerArgs {
    /// API base URL, e.g. http://lab-server:8080.
    #[arg(long)]
    server: String,
    /// Bearer token with the `work` role (or OVERTOP_WORKER_TOKEN).
    #[arg(long, env = "OVERTOP_WORKER_TOKEN")]
    token: Option<String>,
    /// Jobs at once (default: one per core).
    #[arg(long)]
    slots: Option<usize>,
    /// Solver threads per slot.
    #[arg(long, default_value_t = 1)]
    threads_per_slot: usize,
    /// Exit after this many seconds without a job.
    #[arg(long, allow_negative_numbers = true)]
    max_idle: Option<f64>,
    /// Long-poll of one claim in seconds.
    #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
    wait: f64,
    /// On SIGTERM/SIGINT, let running jobs finish for up to this many seconds before handing
    /// them back (default 0: hand them back at once).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    drain: f64,
}

#[derive(Debug, Subcommand)]
enum ValidateCase {
    /// Still water in a tank: bottom pressure against ρgh, surface flatness, particles lost.
    StillWater(StillWaterArgs),
    /// Dam break against Martin & Moyce (1952), n² = 2.
    DamBreak(DamBreakArgs),
    /// Wave propagation in an empty flume: H(x), its decay and the celerity against theory.
    Wave(WaveArgs),
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Source {
    Pnd,
    Mixed,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum BenchKind {
    DamBreak,
    Flume,
    /// The job queue: claims + completions per second, on the store and over HTTP.
    Queue,
    /// Case 8 for --scaling-end-time at each of --spacings, on 1 and all cores: the cost per
    /// particle-step and per stage as the particle count grows (not part of `all`).
    Scaling,
    /// Dam break, flume and queue.
    All,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Solver {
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
enum Precond {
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
struct SolverArgs {
    /// Particle spacing l0 (m); default depends on the case.
    #[arg(long, allow_negative_numbers = true)]
    spacing: Option<f64>,
    /// PPE source term.
    #[arg(long, value_enum)]
    source: Option<Source>,
    /// PPE linear solver.
    #[arg(long, value_enum)]
    pressure_solver: Option<Solver>,
    /// Preconditioner of the conjugate gradient.
    #[arg(long, value_enum)]
    preconditioner: Option<Precond>,
    /// Any other solver settings, as a JSON object of the RunSpec's `solver` fields (e.g.
    /// '{"pressure_gradient": "corrected", "restitution": 1.0}'); the flags above override it.
    #[arg(long, value_name = "JSON")]
    solver_json: Option<String>,
    /// rayon threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Print a machine-readable summary as JSON on stdout.
    #[arg(long)]
    json: bool,
}

impl SolverArgs {
    fn params(&self, default_spacing: f64) -> Result<SolverParams> {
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

    fn pool(&self) -> Result<rayon::ThreadPool> {
        let mut builder = rayon::ThreadPoolBuilder::new();
        if let Some(n) = self.threads {
            anyhow::ensure!(n >= 1, "--threads must be at least 1");
            builder = builder.num_threads(n);
        }
        builder.build().context("starting the thread pool")
    }
}

#[derive(Debug, Args)]
struct WaveArgs {
    /// Paddle amplitude A (m).
    #[arg(long, default_value_t = 0.02, allow_negative_numbers = true)]
    amplitude: f64,
    /// Wave period T (s).
    #[arg(long, default_value_t = 1.5, allow_negative_numbers = true)]
    period: f64,
    /// Still-water depth h (m).
    #[arg(long, default_value_t = 0.2, allow_negative_numbers = true)]
    depth: f64,
    /// Flume length from the paddle to the end wall (m).
    #[arg(long, default_value_t = 12.0, allow_negative_numbers = true)]
    flume_length: f64,
    /// Simulated time (s); default: until the 4.5 m gauge has seen two full periods.
    #[arg(long, allow_negative_numbers = true)]
    end_time: Option<f64>,
    #[command(flatten)]
    solver: SolverArgs,
}

#[derive(Debug, Args)]
struct StillWaterArgs {
    /// Water depth h (m).
    #[arg(long, default_value_t = 0.2, allow_negative_numbers = true)]
    depth: f64,
    /// Tank width (m).
    #[arg(long, default_value_t = 0.8, allow_negative_numbers = true)]
    width: f64,
    /// Simulated time (s).
    #[arg(long, default_value_t = 3.0, allow_negative_numbers = true)]
    end_time: f64,
    #[command(flatten)]
    solver: SolverArgs,
}

#[derive(Debug, Args)]
struct DamBreakArgs {
    /// Column width a (m).
    #[arg(long, default_value_t = 0.146, allow_negative_numbers = true)]
    column_width: f64,
    /// Column height (m); default 2a.
    #[arg(long, allow_negative_numbers = true)]
    column_height: Option<f64>,
    /// Tank width (m); default 4a.
    #[arg(long, allow_negative_numbers = true)]
    width: Option<f64>,
    /// Simulated time (s). The comparison over 1 ≤ T ≤ 3 needs the front up to T = 2.98 less the
    /// shift of 0.175: 0.242 s at a = 0.146 m (it scales with √a).
    #[arg(long, default_value_t = 0.3, allow_negative_numbers = true)]
    end_time: f64,
    /// Particle spacing as a fraction of a: l0 = a / divisions (ignored when --spacing is given).
    #[arg(long, default_value_t = 45.0, allow_negative_numbers = true)]
    divisions: f64,
    #[command(flatten)]
    solver: SolverArgs,
}

#[derive(Debug, Args)]
struct BenchArgs {
    /// Which benchmark: the dam break, the flume (study case 8, reflective), or both.
    #[arg(long, value_enum, default_value = "all")]
    case: BenchKind,
    /// Jobs of each store run of the queue benchmark (the HTTP runs take half as many).
    #[arg(long, default_value_t = 2000)]
    queue_jobs: usize,
    /// Threads to measure; default: 1 and all cores.
    #[arg(long)]
    threads: Option<usize>,
    /// Simulated time of the dam break (s).
    #[arg(long, default_value_t = 0.2, allow_negative_numbers = true)]
    end_time: f64,
    /// Simulated time of the flume (s); 8 is the study's whole experiment.
    #[arg(long, default_value_t = 8.0, allow_negative_numbers = true)]
    flume_end_time: f64,
    /// Particle spacings of the scaling benchmark (m); 0.0035 (about 100 k particles) and 0.0025
    /// (about 200 k) when asked.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0.02,0.01,0.005",
        allow_negative_numbers = true
    )]
    spacings: Vec<f64>,
    /// Simulated time of each scaling run (s).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    scaling_end_time: f64,
    /// PPE linear solver.
    #[arg(long, value_enum)]
    pressure_solver: Option<Solver>,
    /// Preconditioner of the conjugate gradient.
    #[arg(long, value_enum)]
    preconditioner: Option<Precond>,
    /// Print the reports as JSON.
    #[arg(long)]
    json: bool,
}

/// Progress on stderr when it is a terminal: simulated time and an ETA.
pub(crate) struct Progress {
    end_time: f64,
    started: std::time::Instant,
    last: std::time::Instant,
    enabled: bool,
}

impl Progress {
    pub(crate) fn new(end_time: f64, quiet: bool) -> Self {
        let now = std::time::Instant::now();
        Self {
            end_time,
            started: now,
            last: now,
            enabled: !quiet && std::io::stderr().is_terminal(),
        }
    }

    pub(crate) fn update(&mut self, t: f64) {
        if !self.enabled || self.last.elapsed().as_millis() < 200 {
            return;
        }
        self.last = std::time::Instant::now();
        let fraction = (t / self.end_time).clamp(0.0, 1.0);
        let elapsed = self.started.elapsed().as_secs_f64();
        let eta = if fraction > 0.0 {
            elapsed * (1.0 - fraction) / fraction
        } else {
            f64::NAN
        };
        let filled = (fraction * 30.0) as usize;
        eprint!(
            "\r[{}{}] t = {t:.3} / {:.3} s  {:>5.1} %  ETA {eta:.0} s ",
            "#".repeat(filled),
            " ".repeat(30 - filled),
            self.end_time,
            100.0 * fraction
        );
        let _ = std::io::stderr().flush();
    }

    pub(crate) fn finish(&self) {
        if self.enabled {
            eprintln!();
        }
    }
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    let _ = LOG_FORMAT.set(cli.log_format);
    match cli.command {
        Command::Validate {
            case: ValidateCase::StillWater(args),
        } => still_water(args),
        Command::Validate {
            case: ValidateCase::DamBreak(args),
        } => dam_break(args),
        Command::Validate {
            case: ValidateCase::Wave(args),
        } => wave(args),
        Command::Run(args) => crate::run::run(args),
        Command::Geometry(args) => crate::geometry::geometry(args),
        Command::Serve(args) => serve(args),
        Command::Worker(args) => worker(args),
        Command::Reproduce(args) => reproduce(args),
        Command::TokenHash { secret } => {
            println!("{}", overtop_api::config::hash_secret(&secret));
            Ok(())
        }
        Command::Bench(args) => bench(args),
        Command::Admin(args) => crate::admin::admin(args),
        Command::Probe { url, timeout } => probe(&url, timeout),
    }
}

fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_env("OVERTOP_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let _ = match LOG_FORMAT.get().copied().unwrap_or(LogFormat::Text) {
        LogFormat::Text => builder
            .with_ansi(std::io::stderr().is_terminal())
            .try_init(),
        LogFormat::Json => builder
            .json()
            .flatten_event(true)
            .with_current_span(true)
            .with_span_list(false)
            .try_init(),
    };
}

fn probe(url: &str, timeout: f64) -> Result<()> {
    anyhow::ensure!(
        timeout > 0.0 && timeout <= 3600.0,
        "--timeout must be in (0, 3600] s, got {timeout}"
    );
    let rest = url
        .strip_prefix("http://")
        .with_context(|| format!("`{url}` is not an http:// URL"))?;
    let (authority, path) = rest.split_at(rest.find('/').unwrap_or(rest.len()));
    let path = if path.is_empty() { "/" } else { path };
    let client = overtop_runner::http::Client::new(&format!("http://{authority}"), None)?;
    let answer = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?
        .block_on(client.request(
            "GET",
            path,
            None,
            Some(std::time::Duration::from_secs_f64(timeout)),
        ))?;
    anyhow::ensure!(
        answer.status == 200,
        "{url} answered {}: {}",
        answer.status,
        answer.error_message()
    );
    println!("{url}: {}", answer.status);
    Ok(())
}

pub(crate) fn runtime() -> Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?)
}

fn serve(args: ServeArgs) -> Result<()> {
    init_tracing();
    let mut config = overtop_api::config::Config::load(args.config.as_deref())?;
    if let Some(b) = args.bind {
        config.server.bind = b;
    }
    if let Some(d) = args.database {
        config.server.database = d;
    }
    if let Some(n) = args.slots {
        config.server.local_slots = Some(n);
    }
    if let Some(n) = args.threads_per_slot {
        config.server.threads_per_slot = n;
    }
    if let Some(l) = args.lease_seconds {
        config.server.lease_seconds = l;
    }
    config.validate()?;
    runtime()?.block_on(async move {
        let shutdown = overtop_api::serve::shutdown_signal();
        overtop_api::serve::serve(config, shutdown, |addr| {
            println!("overtop serve: listening on http://{addr}");
            let _ = std::io::stdout().flush();
        })
        .await
    })
}

fn reproduce(args: ReproduceArgs) -> Result<()> {
    if std::env::var_os("OVERTOP_LOG").is_some() {
        init_tracing();
    }
    // The report's runs are the finest level; the others are its convergence ladder.
    let finest = args.spacing.iter().copied().fold(f64::INFINITY, f64::min);
    let options = overtop_api::reproduce::ReproduceOptions {
        server: args.server,
        token: args.token,
        out: args.out.clone(),
        database: args.database,
        spacing: finest,
        ladder: args
            .spacing
            .iter()
            .copied()
            .filter(|&s| s != finest)
            .collect(),
        end_time: args.end_time,
        waves: args.waves,
        quick: args.quick,
        slots: args.slots,
        replicates: args.replicates,
        only: args.figures,
        progress: true,
    };
    let report = runtime()?.block_on(overtop_api::reproduce::run(options))?;
    let table: Vec<&str> = report
        .lines()
        .filter(|l| l.starts_with("| ") && l.contains("**"))
        .collect();
    println!("{}", table.join("\n"));
    println!("wrote {}", args.out.join("REPORT.md").display());
    if args.waves == 0 && !args.quick {
        println!(
            "each point rests on one or two waves: for error bars run \
             `overtop reproduce --waves 10` (ten measured waves per point with 95 % intervals, \
             the findings decided from them; about 35 minutes on two cores), or add \
             `--replicates N`"
        );
    }
    Ok(())
}

fn worker(args: WorkerArgs) -> Result<()> {
    init_tracing();
    let mut wc = overtop_runner::worker::WorkerConfig::new(&args.server);
    wc.token = args.token;
    if let Some(n) = args.slots {
        anyhow::ensure!(
            (1..=1024).contains(&n),
            "--slots must be in [1, 1024], got {n}"
        );
        wc.slots = n;
    }
    anyhow::ensure!(
        (1..=256).contains(&args.threads_per_slot),
        "--threads-per-slot must be in [1, 256]"
    );
    wc.threads_per_slot = args.threads_per_slot;
    anyhow::ensure!(
        (0.0..=60.0).contains(&args.wait),
        "--wait must be in [0, 60] s"
    );
    wc.wait_seconds = args.wait;
    anyhow::ensure!(
        args.drain.is_finite() && (0.0..=86_400.0).contains(&args.drain),
        "--drain must be in [0, 86400] s"
    );
    wc.drain = std::time::Duration::from_secs_f64(args.drain);
    if let Some(s) = args.max_idle {
        anyhow::ensure!(
            s.is_finite() && s >= 0.0,
            "--max-idle must be a number of seconds ≥ 0"
        );
        wc.max_idle = Some(std::time::Duration::from_secs_f64(s));
    }
    runtime()?.block_on(async move {
        let shutdown = overtop_api::serve::shutdown_signal();
        overtop_api::serve::run_worker(wc, shutdown).await
    })
}

/// Runs a validation case on the requested thread pool with a progress bar; prints the report as JSON
/// (and returns `None`) under `--json`, else returns it for the human summary.
fn run_case<R: serde::Serialize + Send>(
    solver: &SolverArgs,
    end_time: f64,
    run: impl FnOnce(&mut dyn FnMut(f64)) -> overtop_mps::Result<R> + Send,
) -> Result<Option<R>> {
    let mut progress = Progress::new(end_time, solver.json);
    let report = solver
        .pool()?
        .install(|| run(&mut |t| progress.update(t)))?;
    progress.finish();
    if solver.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(None);
    }
    Ok(Some(report))
}

fn still_water(args: StillWaterArgs) -> Result<()> {
    let params = args.solver.params(0.02)?;
    let case = StillWaterCase {
        depth: args.depth,
        width: args.width,
        end_time: args.end_time,
        ..Default::default()
    };
    let run = |progress: &mut dyn FnMut(f64)| case.run(&params, progress);
    if let Some(report) = run_case(&args.solver, case.end_time, run)? {
        println!(
            "still water: h = {} m, width = {} m, l0 = {} m, source {:?}",
            case.depth, case.width, params.particle_spacing, params.source
        );
        println!(
            "  bottom pressure mean       {:.1} Pa (ρgh = {:.1} Pa, error {:+.2} %)",
            report.bottom_pressure_mean,
            report.hydrostatic_pressure,
            100.0 * report.bottom_pressure_relative_error
        );
        println!(
            "  bottom pressure std        {:.1} Pa (gauge), {:.1} Pa (one particle)",
            report.bottom_pressure_std, report.bottom_pressure_point_std
        );
        println!(
            "  surface max deviation      {:.3} l0 (strip gauge), {:.3} l0 (top particle)",
            report.surface_max_deviation_over_l0,
            report.surface_top_particle_max_deviation / params.particle_spacing
        );
        println!("  particles lost             {}", report.particles_lost);
        println!(
            "  steps {}, wall {:.2} s",
            report.stats.steps, report.wall_seconds
        );
    }
    Ok(())
}

fn wave(args: WaveArgs) -> Result<()> {
    let params = args.solver.params(0.02)?;
    let case = overtop_mps::validation::wave::WaveCase {
        amplitude: args.amplitude,
        period: args.period,
        depth: args.depth,
        flume_length: args.flume_length,
        end_time: args.end_time,
        ..Default::default()
    };
    let end = case.end_time(params.gravity);
    let run = |progress: &mut dyn FnMut(f64)| case.run(&params, progress);
    let Some(r) = run_case(&args.solver, end, run)? else {
        return Ok(());
    };
    println!(
        "wave: A = {} m, T = {} s, h = {} m, flume {} m, l0 = {} m, {end:.2} s",
        case.amplitude, case.period, case.depth, case.flume_length, params.particle_spacing
    );
    println!(
        "  theory: Biesel H = {:.4} m, linear L = {:.3} m, C = {:.3} m/s (group {:.3}), \
         Ursell {:.1}: {} (solitary √(g(h+H)) = {:.3} m/s)",
        r.h_piston_theory, r.l_linear, r.c_linear, r.c_group, r.ursell, r.theory, r.c_solitary
    );
    for g in &r.gauges {
        match &g.fit {
            Some(f) => println!(
                "  x = {:4.1} m: H = {:.4} m ({:.0} % of Biesel), crest to trough {:.4} m, residual {:.4} m, 2nd harmonic {:.2}, window {:.2}–{:.2} s",
                g.x,
                f.height,
                100.0 * f.height / r.h_piston_theory,
                g.crest_to_trough.unwrap_or(f64::NAN),
                f.residual_rms,
                f.second_harmonic_ratio,
                f.from,
                f.to
            ),
            None => println!("  x = {:4.1} m: no window of a whole period", g.x),
        }
    }
    if let (Some((h0, x0)), Some((h1, x1)), Some(change)) = (r.h_first, r.h_last, r.h_change) {
        println!(
            "  H from {x0} m to {x1} m: {h0:.4} → {h1:.4} m ({:+.1} %), decay rate {:.3} 1/m",
            100.0 * change,
            r.decay_per_metre.unwrap_or(f64::NAN)
        );
        if let Some(c) = r.crest_to_trough_change {
            println!(
                "  crest-to-trough height from {x0} m to {x1} m: {:+.1} %",
                100.0 * c
            );
        }
    }
    if let (Some(hm), Some(u)) = (r.h_mean, r.ursell_measured) {
        println!(
            "  measured wave: mean H {hm:.4} m over 1–4.5 m, Ursell {u:.1}: {} theory applies (celerity {:.3} m/s; cnoidal {})",
            r.theory,
            r.c_theory,
            r.c_cnoidal
                .map_or("—".to_string(), |c| format!("{c:.3} m/s"))
        );
    }
    match (r.celerity, r.celerity_vs_linear, r.celerity_vs_theory) {
        (Some(c), Some(d), Some(dt)) => println!(
            "  celerity from the phase: {c:.3} m/s ({:+.1} % against linear theory, {:+.1} % against {})",
            100.0 * d,
            100.0 * dt,
            r.theory
        ),
        _ => println!("  celerity: not measurable (fewer than two gauges with a window)"),
    }
    println!(
        "  particles lost {}, largest Courant number {:.2}, steps {}, wall {:.1} s",
        r.particles_lost, r.stats.max_courant, r.stats.steps, r.wall_seconds
    );
    Ok(())
}

fn dam_break(args: DamBreakArgs) -> Result<()> {
    let a = args.column_width;
    let case = DamBreakCase {
        column_width: a,
        column_height: args.column_height.unwrap_or(2.0 * a),
        width: args.width.unwrap_or(4.0 * a),
        tank_height: 2.0 * args.column_height.unwrap_or(2.0 * a),
        end_time: args.end_time,
        ..Default::default()
    };
    if args.solver.spacing.is_none() {
        anyhow::ensure!(
            args.divisions.is_finite() && args.divisions >= 1.0,
            "--divisions must be a finite number of at least 1 (l0 = a / divisions), got {}",
            args.divisions
        );
    }
    let params = args.solver.params(a / args.divisions)?;
    let run = |progress: &mut dyn FnMut(f64)| case.run(&params, progress);
    if let Some(report) = run_case(&args.solver, case.end_time, run)? {
        println!(
            "dam break: a = {a} m, l0 = {:.5} m, {} fluid particles, source {:?}",
            params.particle_spacing, report.fluid_initial, params.source
        );
        println!("  {:>6} {:>8} {:>8}", "T", "Z exp", "Z sim");
        for c in &report.comparison {
            println!(
                "  {:>6.2} {:>8.2} {:>8.3}",
                c.t_star, c.z_experiment, c.z_simulation
            );
        }
        if report.mean_relative_deviation.is_finite() {
            println!(
                "  mean relative deviation over 1 <= T <= 3: {:.2} % (numerical T shifted by {})",
                100.0 * report.mean_relative_deviation,
                report.time_shift
            );
        } else {
            let (t, t_star) = report.front.last().map_or((0.0, 0.0), |s| (s.t, s.t_star));
            println!(
                "  mean relative deviation over 1 <= T <= 3: not measured: the run ends at T = {t_star:.2} \
                 (t = {t:.3} s); the comparison needs --end-time {:.3} or more",
                case.comparison_end_time(params.gravity)
            );
        }
        if report.fitted_time_shift.is_finite() {
            println!(
                "  best-fitting shift {:.3}: deviation {:.2} % (how much a pure time offset explains)",
                report.fitted_time_shift,
                100.0 * report.deviation_at_fitted_shift
            );
        }
        println!(
            "  particles lost {}, steps {}, wall {:.2} s",
            report.particles_lost, report.stats.steps, report.wall_seconds
        );
    }
    Ok(())
}

/// `copies` one-thread dam breaks at once (how a sweep's local slots use the cores), against the
/// one run on as many threads (`shared`) and the one-thread run.
fn print_independent(
    independent: &overtop_mps::bench::IndependentReport,
    shared: &overtop_mps::bench::BenchReport,
    single_thread_rate: Option<f64>,
) {
    let each: Vec<String> = independent
        .runs
        .iter()
        .map(|r| format!("{:.0}", r.particle_steps_per_second))
        .collect();
    println!(
        "dam break, {} independent 1-thread runs at once: {:.0} particle-steps/s in all ({} each)",
        independent.copies,
        independent.particle_steps_per_second,
        each.join(", ")
    );
    let all = independent.particle_steps_per_second;
    let one_run = shared.particle_steps_per_second;
    if let Some(one) = single_thread_rate {
        println!(
            "  {:.2}× the 1-thread run, where one run on {} threads gave {:.2}× ({:.0} % of the independent runs)",
            all / one,
            shared.threads,
            one_run / one,
            100.0 * one_run / all
        );
    } else {
        println!(
            "  one run on {} threads gave {:.0} % of that",
            shared.threads,
            100.0 * one_run / all
        );
    }
}

/// The process's peak resident memory so far (bytes; Linux `VmHWM`), `None` elsewhere.
fn peak_rss() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024.0)
}

/// `bench --case scaling`: case 8 at each spacing (coarse to fine) and thread count, the cost
/// per particle-step and per stage against the coarsest one-thread run, and the process's peak
/// memory per particle after each run (a high-water mark: the runs go from small to large).
fn scaling(args: &BenchArgs, params: &SolverParams, thread_counts: &[usize]) -> Result<()> {
    let mut spacings = args.spacings.clone();
    anyhow::ensure!(
        spacings.iter().all(|s| s.is_finite() && *s > 0.0),
        "--spacings must be positive, got {spacings:?}"
    );
    spacings.sort_by(|a, b| b.total_cmp(a));
    let mut reports = Vec::new();
    let mut reference: Option<f64> = None;
    for &l0 in &spacings {
        let params = SolverParams {
            particle_spacing: l0,
            ..params.clone()
        };
        for &threads in thread_counts {
            let report = overtop_mps::bench::run_flume(args.scaling_end_time, &params, threads)?;
            let rss = peak_rss();
            let ns = |seconds: f64| 1e9 * seconds / (report.particles as f64 * report.steps as f64);
            let per_particle_step = ns(report.wall_seconds);
            if threads == 1 && reference.is_none() {
                reference = Some(per_particle_step);
            }
            let s = &report.stages;
            if !args.json {
                // Without a one-thread run yet (--threads 2 alone) there is nothing to compare with.
                let relative = reference.map_or(String::new(), |r| {
                    format!(
                        " ({:.2}× the coarsest on one thread)",
                        per_particle_step / r
                    )
                });
                println!(
                    "case 8, l0 = {l0} m, {} particles, {} steps, {threads} thread(s): {:.0} particle-steps/s, \
                     {per_particle_step:.0} ns per particle-step{relative}, \
                     {:.1} CG iterations/step (0: envelope solves), wall {:.1} s",
                    report.particles,
                    report.steps,
                    report.particle_steps_per_second,
                    report.ppe_iterations_per_step,
                    report.wall_seconds
                );
                println!(
                    "  ns per particle-step: neighbours {:.0}, explicit {:.0}, PPE assembly {:.0}, PPE solve {:.0} ({:.0} %), correction {:.0}; peak memory {}",
                    ns(s.neighbours),
                    ns(s.explicit),
                    ns(s.ppe_assembly),
                    ns(s.ppe_solve),
                    100.0 * s.ppe_solve / report.wall_seconds,
                    ns(s.correction),
                    rss.map_or("unknown".into(), |b| format!(
                        "{:.0} MB ({:.0} bytes per particle)",
                        b / 1e6,
                        b / report.particles as f64
                    ))
                );
            }
            reports.push(serde_json::json!({
                "case": "scaling", "spacing": l0, "report": report,
                "ns_per_particle_step": per_particle_step,
                "relative_to_coarsest_one_thread": reference.map(|r| per_particle_step / r),
                "peak_rss_bytes": rss,
            }));
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&reports)?);
    }
    Ok(())
}

fn bench(args: BenchArgs) -> Result<()> {
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let thread_counts = match args.threads {
        Some(0) => anyhow::bail!("--threads must be at least 1"),
        Some(n) => vec![n],
        None if cores > 1 => vec![1, cores],
        None => vec![1],
    };
    let case = overtop_mps::bench::BenchCase {
        end_time: args.end_time,
        ..Default::default()
    };
    let mut params = SolverParams::default();
    if let Some(solver) = args.pressure_solver {
        params.pressure_solver = solver.into();
    }
    if let Some(p) = args.preconditioner {
        params.pressure_preconditioner = p.into();
    }
    let mut reports = Vec::new();
    if matches!(args.case, BenchKind::Queue | BenchKind::All) {
        anyhow::ensure!(
            (2..=1_000_000).contains(&args.queue_jobs),
            "--queue-jobs must be in [2, 1000000], got {}",
            args.queue_jobs
        );
        let queue = runtime()?.block_on(overtop_api::bench_queue::run(args.queue_jobs))?;
        for q in &queue {
            if !args.json {
                println!(
                    "queue via {}, {} concurrent claimer(s): {} jobs in {:.2} s = {:.0} claims+completions/s ({:.2} ms per job and claimer)",
                    q.path, q.workers, q.jobs, q.seconds, q.jobs_per_second, q.ms_per_job
                );
            }
            reports.push(serde_json::json!({"case": "queue", "report": q}));
        }
        if args.case == BenchKind::Queue {
            if args.json {
                println!("{}", serde_json::to_string_pretty(&reports)?);
            }
            return Ok(());
        }
    }
    if args.case == BenchKind::Scaling {
        return scaling(&args, &params, &thread_counts);
    }
    let mut runs: Vec<(&str, usize)> = Vec::new();
    for &threads in &thread_counts {
        if args.case != BenchKind::Flume {
            runs.push(("dam break", threads));
        }
        if args.case != BenchKind::DamBreak {
            runs.push(("flume case 8", threads));
        }
    }
    // The one-thread dam-break rate, to set the many-thread and the independent runs against.
    let mut single_thread_rate = None;
    for (name, threads) in runs {
        let (report, dt) = if name == "dam break" {
            (
                overtop_mps::bench::run(&case, &params, threads)?,
                format!("{} s", case.dt),
            )
        } else {
            (
                overtop_mps::bench::run_flume(args.flume_end_time, &params, threads)?,
                "Courant".to_string(),
            )
        };
        if !args.json {
            let s = &report.stages;
            println!(
                "{name}, {} particles ({} fluid), {} steps (Δt {dt}), {} thread(s): {:.0} particle-steps/s ({:.0} fluid), \
                 {:.1} PPE iterations/step, wall {:.2} s",
                report.particles,
                report.fluid,
                report.steps,
                report.threads,
                report.particle_steps_per_second,
                report.fluid_particle_steps_per_second,
                report.ppe_iterations_per_step,
                report.wall_seconds
            );
            let per_step = |x: f64| 1e3 * x / report.steps as f64;
            println!(
                "  per step (ms): neighbours {:.3}, explicit {:.3}, PPE assembly {:.3}, PPE solve {:.3}, correction {:.3}",
                per_step(s.neighbours),
                per_step(s.explicit),
                per_step(s.ppe_assembly),
                per_step(s.ppe_solve),
                per_step(s.correction)
            );
            // The dam break runs at a fixed Δt; the flume's Δt keeps to the limit by itself.
            let limit = params.courant;
            let remark = if name == "dam break" && report.max_courant > limit {
                format!(", above the {limit} that a Courant-limited Δt would keep")
            } else {
                String::new()
            };
            println!(
                "  largest Courant number {:.2} (at t = {:.3} s){remark}",
                report.max_courant, report.max_courant_time,
            );
        }
        if name == "dam break" && threads == 1 {
            single_thread_rate = Some(report.particle_steps_per_second);
        }
        let many_threads = name == "dam break" && threads > 1;
        reports.push(serde_json::json!({"case": name, "report": report}));
        if many_threads {
            let independent = overtop_mps::bench::run_independent(&case, &params, threads)?;
            if !args.json {
                print_independent(&independent, &report, single_thread_rate);
            }
            reports.push(
                serde_json::json!({"case": "dam break, independent runs", "report": independent}),
            );
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&reports)?);
    }
    Ok(())
}
