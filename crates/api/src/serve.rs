//! `overtop serve` (the API with local worker slots) and `overtop worker` (a remote worker).

use std::net::SocketAddr;
use std::time::Duration;

use anyhow::{Context, Result};
use tokio::sync::watch;

use crate::config::{Config, Role};
use crate::server::wire::JsonErrorsListener;
use crate::server::{AppState, app};
use overtop_runner::store::{Store, now_ms, random_token};
use overtop_runner::worker::{self, WorkerConfig};

/// A watch that turns true on SIGINT or SIGTERM.
pub fn shutdown_signal() -> watch::Receiver<bool> {
    let (tx, rx) = watch::channel(false);
    tokio::spawn(async move {
        let ctrl_c = tokio::signal::ctrl_c();
        #[cfg(unix)]
        {
            let mut term =
                tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
                    .expect("SIGTERM handler");
            tokio::select! {
                _ = ctrl_c => {}
                _ = term.recv() => {}
            }
        }
        #[cfg(not(unix))]
        let _ = ctrl_c.await;
        tracing::info!("shutdown requested: stopping claims and handing running jobs back");
        let _ = tx.send(true);
    });
    rx
}

/// Runs the API (and its local worker slots) until `shutdown`. `on_listening` gets the bound address.
pub async fn serve(
    config: Config,
    shutdown: watch::Receiver<bool>,
    on_listening: impl FnOnce(SocketAddr),
) -> Result<()> {
    let store = Store::open(&config.server.database)
        .await
        .with_context(|| format!("opening the database {}", config.server.database.display()))?;
    let stored_tokens = store.live_tokens().await?;
    config.check_exposure(stored_tokens)?;
    let secret = random_token().context("making the local workers' token")?;
    let state = AppState::open(
        store.clone(),
        config.clone(),
        &[("local-workers".into(), secret.clone(), Role::Work)],
    )
    .await?;
    let auth = state.auth;
    if !auth {
        tracing::warn!(
            "no tokens configured: authentication is OFF and the server listens on loopback only"
        );
    }
    let listener = tokio::net::TcpListener::bind(&config.server.bind)
        .await
        .with_context(|| format!("binding {}", config.server.bind))?;
    let addr = listener.local_addr()?;
    on_listening(addr);
    tracing::info!(%addr, database = %config.server.database.display(), "serving");
    let reaper = {
        let (store, queued) = (store.clone(), state.queued.clone());
        let every = Duration::from_secs_f64(config.server.reaper_interval_seconds);
        let retention = config.retention.clone();
        let prune_every = Duration::from_secs_f64(retention.interval_seconds);
        tokio::spawn(async move {
            // The first prune runs at start.
            let mut next_prune = tokio::time::Instant::now();
            loop {
                if retention.is_on() && tokio::time::Instant::now() >= next_prune {
                    next_prune += prune_every;
                    let (events, artifacts) = retention.cutoffs(now_ms());
                    match store.prune(events, artifacts).await {
                        Ok(c) if c.events + c.artifacts + c.workers > 0 => tracing::info!(
                            events = c.events,
                            artifacts = c.artifacts,
                            workers = c.workers,
                            "retention: pruned finished jobs' old events and artifacts, and workers gone since"
                        ),
                        Ok(_) => {}
                        Err(e) => tracing::error!(error = %e, "retention prune failed"),
                    }
                }
                tokio::time::sleep(every).await;
                // While writes fail (a full disk), try one each round: the store is ready again
                // as soon as the space is back, whether or not anyone writes.
                if store.write_failure().is_some() && store.probe_write().await {
                    tracing::warn!("writes work again");
                }
                match store.reap().await {
                    Ok(0) => {}
                    Ok(n) => {
                        tracing::warn!(jobs = n, "expired leases reaped");
                        queued.notify_waiters();
                    }
                    Err(e) => tracing::error!(error = %e, "reaper failed"),
                }
            }
        })
    };
    let slots = config
        .server
        .local_slots
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    // Shutdown order: first the local slots hand their jobs back (over HTTP, so the server must
    // still listen), then the server stops.
    let (slots_stop, slots_rx) = watch::channel(false);
    let (server_stop, mut server_rx) = watch::channel(false);
    let local = (slots > 0).then(|| {
        let host = if addr.ip().is_unspecified() {
            SocketAddr::from(([127, 0, 0, 1], addr.port()))
        } else {
            addr
        };
        let mut wc = WorkerConfig::new(&format!("http://{host}"));
        wc.token = auth.then(|| secret.clone());
        wc.slots = slots;
        wc.threads_per_slot = config.server.threads_per_slot;
        wc.wait_seconds = 10.0;
        tracing::info!(slots, "local worker slots");
        tokio::spawn(worker::run(wc, slots_rx))
    });
    let mut shutdown = shutdown;
    tokio::spawn(async move {
        while !*shutdown.borrow() {
            if shutdown.changed().await.is_err() {
                break;
            }
        }
        let _ = slots_stop.send(true);
        if let Some(handle) = local {
            let _ = tokio::time::timeout(Duration::from_secs(10), handle).await;
        }
        let _ = server_stop.send(true);
    });
    axum::serve(JsonErrorsListener(listener), app(state))
        .with_graceful_shutdown(async move {
            while !*server_rx.borrow() {
                if server_rx.changed().await.is_err() {
                    break;
                }
            }
        })
        .await?;
    reaper.abort();
    // Everything in the database file itself: a copy of that file alone is then whole.
    if let Err(e) = store.checkpoint().await {
        tracing::warn!(error = %e, "the WAL checkpoint at shutdown did not finish");
    }
    store.close().await;
    tracing::info!("stopped");
    Ok(())
}

/// Runs a worker against a remote server until `shutdown` (or its idle limit).
pub async fn run_worker(config: WorkerConfig, shutdown: watch::Receiver<bool>) -> Result<()> {
    let summary = worker::run(config, shutdown).await?;
    tracing::info!(?summary, "worker done");
    Ok(())
}
