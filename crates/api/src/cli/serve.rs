//! `overtop serve`: the API with local worker slots, from the config, the environment and flags.

use super::*;

#[derive(Debug, Args)]
pub(super) struct ServeArgs {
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

pub(super) fn serve(args: ServeArgs) -> Result<()> {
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
