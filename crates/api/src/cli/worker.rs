//! `overtop worker`: join a server and run its jobs.

use super::*;

#[derive(Debug, Args)]
pub(super) struct WorkerArgs {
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

pub(super) fn worker(args: WorkerArgs) -> Result<()> {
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
