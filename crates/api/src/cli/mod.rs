//! Command-line interface. Subcommands map onto library calls; no logic of their own. One module
//! per subcommand (`run`, `geometry`, `validate`, `serve`, `worker`, `reproduce`, `bench`,
//! `admin`, `probe`), the solver flags they share (`solver_args`) and the progress line
//! (`progress`); this file parses and dispatches.

use std::io::{IsTerminal, Write};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};
use overtop_mps::linear::Preconditioner;
use overtop_mps::validation::dam_break::DamBreakCase;
use overtop_mps::validation::still_water::StillWaterCase;
use overtop_mps::{PressureSolver, SolverParams, SourceTerm};

mod admin;
mod bench;
mod geometry;
mod probe;
mod progress;
mod reproduce;
mod run;
mod serve;
mod solver_args;
mod validate;
mod worker;

use bench::{BenchArgs, bench};
use probe::probe;
pub(crate) use progress::Progress;
use reproduce::{ReproduceArgs, reproduce};
use serve::{ServeArgs, serve};
use solver_args::{Precond, Solver, SolverArgs};
use validate::{ValidateCase, dam_break, still_water, wave};
use worker::{WorkerArgs, worker};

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
    Run(run::RunArgs),
    /// Sample a spec's flume without running it: particle counts, the geometry audit, a PNG.
    Geometry(geometry::GeometryArgs),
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
    Admin(admin::AdminArgs),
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
        Command::Run(args) => run::run(args),
        Command::Geometry(args) => geometry::geometry(args),
        Command::Serve(args) => serve(args),
        Command::Worker(args) => worker(args),
        Command::Reproduce(args) => reproduce(args),
        Command::TokenHash { secret } => {
            println!("{}", overtop_api::config::hash_secret(&secret));
            Ok(())
        }
        Command::Bench(args) => bench(args),
        Command::Admin(args) => admin::admin(args),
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

pub(crate) fn runtime() -> Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?)
}
