//! `overtop admin`: what a lab's operator does to the store (issue 21) — an online backup and its
//! restore, tokens made and revoked without a restart, and retention's prune on demand.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand, ValueEnum};

use overtop_api::config::{Config, hash_secret};
use overtop_runner::store::{self, Store, now_ms, random_token};

/// `overtop admin`.
#[derive(Debug, Args)]
pub struct AdminArgs {
    #[command(subcommand)]
    command: AdminCommand,
}

#[derive(Debug, Subcommand)]
enum AdminCommand {
    /// Write a consistent copy of the database to OUT, also while a server runs on it (SQLite's
    /// VACUUM INTO: writers go on meanwhile). OUT must not exist.
    Backup {
        #[command(flatten)]
        database: DatabaseArgs,
        /// The copy to write.
        out: PathBuf,
    },
    /// Replace the database by BACKUP (checked first: SQLite's integrity check and known
    /// migrations). Refused while a server or command has the database open: stop it first.
    Restore {
        #[command(flatten)]
        database: DatabaseArgs,
        /// The backup to restore.
        backup: PathBuf,
        /// Replace an existing database.
        #[arg(long)]
        force: bool,
    },
    /// Bearer tokens kept in the database (only their SHA-256): a running server accepts a new
    /// one at once and refuses a revoked one from its next request on.
    Tokens {
        #[command(subcommand)]
        command: TokenCommand,
    },
    /// Prune now what `[retention]` prunes: the events and artifacts of jobs finished more than
    /// the given days ago (results and job states stay).
    Prune {
        #[command(flatten)]
        database: DatabaseArgs,
        /// Remove event rows older than this many days (of jobs finished before then).
        #[arg(long)]
        events_days: Option<f64>,
        /// Remove the artifacts of jobs finished more than this many days ago.
        #[arg(long)]
        artifacts_days: Option<f64>,
    },
}

#[derive(Debug, Subcommand)]
enum TokenCommand {
    /// Make a token: prints its secret once on stdout (nothing else is printed there); the
    /// database keeps only its SHA-256.
    Create {
        #[command(flatten)]
        database: DatabaseArgs,
        /// Who it is for: 1–64 of A–Z a–z 0–9 . _ @ -, unique among the live tokens.
        name: String,
        /// What it may do.
        #[arg(long, value_enum)]
        role: TokenRole,
    },
    /// List the tokens, live and revoked (never their secrets).
    List {
        #[command(flatten)]
        database: DatabaseArgs,
        /// As JSON.
        #[arg(long)]
        json: bool,
    },
    /// Revoke the live token NAME.
    Revoke {
        #[command(flatten)]
        database: DatabaseArgs,
        /// Its name.
        name: String,
    },
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum TokenRole {
    /// Submit and cancel jobs and sweeps.
    Submit,
    /// Lease and run jobs (workers).
    Work,
    /// Everything, backups included.
    Admin,
}

impl TokenRole {
    fn name(self) -> &'static str {
        match self {
            Self::Submit => "submit",
            Self::Work => "work",
            Self::Admin => "admin",
        }
    }
}

/// Which database: `--database`, else the `server.database` of `--config` (with the
/// environment's `OVERTOP_DATABASE`), else the default `overtop.db`.
#[derive(Debug, Args)]
struct DatabaseArgs {
    /// SQLite database file of the server (overrides --config).
    #[arg(long)]
    database: Option<PathBuf>,
    /// The server's config file, for its server.database.
    #[arg(long)]
    config: Option<PathBuf>,
}

impl DatabaseArgs {
    fn path(&self) -> Result<PathBuf> {
        match &self.database {
            Some(d) => Ok(d.clone()),
            None => Ok(Config::load(self.config.as_deref())?.server.database),
        }
    }

    async fn open(&self) -> Result<Store> {
        let path = self.path()?;
        Store::open(&path)
            .await
            .with_context(|| format!("opening the database {}", path.display()))
    }
}

fn check_token_name(name: &str) -> Result<()> {
    let ok = (1..=64).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b".-_@".contains(&b));
    if !ok {
        bail!(
            "token name `{}`: must be 1–64 characters of A–Z a–z 0–9 . _ @ -",
            name.escape_debug()
        );
    }
    Ok(())
}

fn check_days(flag: &str, days: Option<f64>) -> Result<()> {
    if let Some(d) = days.filter(|d| !(*d >= 0.0 && *d <= 36_500.0)) {
        bail!("{flag} must be a number of days in [0, 36500], got {d}");
    }
    Ok(())
}

/// Runs `overtop admin`.
pub fn admin(args: AdminArgs) -> Result<()> {
    super::runtime()?.block_on(async move {
        match args.command {
            AdminCommand::Backup { database, out } => {
                let store = database.open().await?;
                let contents = store
                    .backup(&out)
                    .await
                    .with_context(|| format!("backing up to {}", out.display()))?;
                store.close().await;
                println!(
                    "wrote {} ({} jobs, {} results, {} artifacts, {} events, {} tokens)",
                    out.display(),
                    contents.jobs,
                    contents.results,
                    contents.artifacts,
                    contents.events,
                    contents.tokens
                );
            }
            AdminCommand::Restore {
                database,
                backup,
                force,
            } => {
                let path = database.path()?;
                let contents = store::restore(&backup, &path, force)
                    .await
                    .with_context(|| {
                        format!("restoring {} into {}", backup.display(), path.display())
                    })?;
                // Opening applies the migrations newer than the backup and proves it opens.
                Store::open(&path)
                    .await
                    .with_context(|| format!("opening the restored {}", path.display()))?
                    .close()
                    .await;
                println!(
                    "restored {} into {} ({} jobs, {} results, {} artifacts, {} events, {} \
                     tokens); jobs that were running when the backup was taken go back to the \
                     queue when their leases expire",
                    backup.display(),
                    path.display(),
                    contents.jobs,
                    contents.results,
                    contents.artifacts,
                    contents.events,
                    contents.tokens
                );
            }
            AdminCommand::Tokens { command } => tokens(command).await?,
            AdminCommand::Prune {
                database,
                events_days,
                artifacts_days,
            } => {
                check_days("--events-days", events_days)?;
                check_days("--artifacts-days", artifacts_days)?;
                if events_days.is_none() && artifacts_days.is_none() {
                    bail!("say what to prune: --events-days and/or --artifacts-days");
                }
                let retention = overtop_api::config::RetentionConfig {
                    events_days,
                    artifacts_days,
                    ..Default::default()
                };
                let (events, artifacts) = retention.cutoffs(now_ms());
                let store = database.open().await?;
                let counts = store.prune(events, artifacts).await?;
                store.close().await;
                println!(
                    "pruned {} events, {} artifacts and {} workers",
                    counts.events, counts.artifacts, counts.workers
                );
            }
        }
        Ok(())
    })
}

async fn tokens(command: TokenCommand) -> Result<()> {
    match command {
        TokenCommand::Create {
            database,
            name,
            role,
        } => {
            check_token_name(&name)?;
            let secret = random_token()?;
            let store = database.open().await?;
            store
                .create_token(&name, &hash_secret(&secret), role.name())
                .await?;
            store.close().await;
            eprintln!(
                "token `{name}` ({}) created; its secret, shown only now, is on stdout",
                role.name()
            );
            println!("{secret}");
        }
        TokenCommand::List { database, json } => {
            let store = database.open().await?;
            let all = store.tokens().await?;
            store.close().await;
            if json {
                println!("{}", serde_json::to_string_pretty(&all)?);
            } else {
                println!("{:<24} {:<7} {:<24} revoked", "name", "role", "created");
                for t in all {
                    println!(
                        "{:<24} {:<7} {:<24} {}",
                        t.name,
                        t.role,
                        utc(t.created_at),
                        t.revoked_at.map_or("-".into(), utc)
                    );
                }
            }
        }
        TokenCommand::Revoke { database, name } => {
            let store = database.open().await?;
            store.revoke_token(&name).await?;
            store.close().await;
            println!("revoked token `{name}`");
        }
    }
    Ok(())
}

/// Unix ms as `YYYY-MM-DD hh:mm:ss UTC`.
fn utc(ms: i64) -> String {
    let secs = ms.div_euclid(1000);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02}:{:02} UTC",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_are_civil_utc() {
        assert_eq!(utc(0), "1970-01-01 00:00:00 UTC");
        assert_eq!(utc(951_782_400_000), "2000-02-29 00:00:00 UTC");
        assert_eq!(
            utc(1_797_465_600_000 + 3_723_000),
            "2026-12-17 01:02:03 UTC"
        );
    }

    #[test]
    fn token_names_are_plain() {
        check_token_name("lab-scripts_2@ws.1").unwrap();
        for bad in ["", "a b", "tab\t", "é", &"x".repeat(65)] {
            assert!(check_token_name(bad).is_err(), "{bad:?}");
        }
    }
}
