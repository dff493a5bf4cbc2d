//! Server configuration: `config/default.toml` keys, environment overrides, validation at start.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::Deserialize;
use sha2::{Digest, Sha256};

/// A role of a bearer token.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Submit and cancel jobs and sweeps.
    Submit,
    /// Lease and run jobs (workers).
    Work,
    /// Everything.
    Admin,
}

/// A configured token.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TokenConfig {
    /// Who it is for.
    pub name: String,
    /// SHA-256 hex of the secret.
    pub sha256: String,
    /// Roles.
    pub roles: Vec<Role>,
}

/// `[server]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServerConfig {
    /// Listen address.
    pub bind: String,
    /// Database file.
    pub database: PathBuf,
    /// Local worker slots (None: one per core).
    pub local_slots: Option<usize>,
    /// Solver threads per local slot.
    pub threads_per_slot: usize,
    /// Lease length (s).
    pub lease_seconds: f64,
    /// Attempts per job.
    pub max_attempts: i64,
    /// Reaper period (s).
    pub reaper_interval_seconds: f64,
    /// GET without a token.
    pub read_without_token: bool,
    /// Longest a claim is held when nothing is queued (s): the shorter of this and the claim's
    /// own `wait_seconds`.
    pub max_claim_wait_seconds: f64,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            bind: "127.0.0.1:8080".into(),
            database: "overtop.db".into(),
            local_slots: None,
            threads_per_slot: 1,
            lease_seconds: 30.0,
            max_attempts: 3,
            reaper_interval_seconds: 2.0,
            read_without_token: true,
            max_claim_wait_seconds: 60.0,
        }
    }
}

/// `[limits]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// Largest body (bytes).
    pub body_bytes: usize,
    /// Most jobs per sweep.
    pub sweep_jobs: usize,
    /// Request timeout (s).
    pub request_timeout_seconds: f64,
    /// Most particle-steps one job may take, by `CheckedSpec::estimated_work`
    /// (`overtop_runner::spec::RunSpec`): 1e11 is about a day of a slot at 1 M particle-steps/s,
    /// twice the study's case 8 at l0 = 0.0025 m (200 k particles) for 120 s.
    pub job_particle_steps: f64,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        Self {
            body_bytes: 4 * 1024 * 1024,
            sweep_jobs: 2000,
            request_timeout_seconds: 30.0,
            job_particle_steps: 1.0e11,
        }
    }
}

/// `[retention]`: what the server prunes of finished jobs (off by default; results always stay).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RetentionConfig {
    /// Event rows older than this many days, of jobs finished before then, are removed (None:
    /// kept).
    pub events_days: Option<f64>,
    /// Artifacts of the jobs finished more than this many days ago are removed (None: kept).
    pub artifacts_days: Option<f64>,
    /// Seconds between two prunes (the first one runs at start).
    pub interval_seconds: f64,
}

impl Default for RetentionConfig {
    fn default() -> Self {
        Self {
            events_days: None,
            artifacts_days: None,
            interval_seconds: 3600.0,
        }
    }
}

impl RetentionConfig {
    /// True when anything is pruned.
    pub fn is_on(&self) -> bool {
        self.events_days.is_some() || self.artifacts_days.is_some()
    }

    /// The cutoffs (Unix ms) for [`overtop_runner::store::Store::prune`] at `now_ms`.
    pub fn cutoffs(&self, now_ms: i64) -> (Option<i64>, Option<i64>) {
        let before = |days: Option<f64>| days.map(|d| now_ms - (d * 86_400_000.0) as i64);
        (before(self.events_days), before(self.artifacts_days))
    }
}

/// The whole configuration.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// `[server]`.
    pub server: ServerConfig,
    /// `[limits]`.
    pub limits: LimitsConfig,
    /// `[retention]`.
    pub retention: RetentionConfig,
    /// `[[tokens]]`.
    pub tokens: Vec<TokenConfig>,
}

/// SHA-256 hex of a token secret.
pub fn hash_secret(secret: &str) -> String {
    Sha256::digest(secret.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

impl Config {
    /// Reads `path` (or the defaults), then the environment overrides; validates.
    pub fn load(path: Option<&Path>) -> Result<Self> {
        let mut config: Config = match path {
            Some(p) => {
                let text = std::fs::read_to_string(p)
                    .with_context(|| format!("reading the config file {}", p.display()))?;
                toml::from_str(&text)
                    .with_context(|| format!("invalid config file {}", p.display()))?
            }
            None => Config::default(),
        };
        config.apply_env(|k| std::env::var(k).ok())?;
        config.validate()?;
        Ok(config)
    }

    fn apply_env(&mut self, get: impl Fn(&str) -> Option<String>) -> Result<()> {
        fn parse<T: std::str::FromStr>(key: &str, v: String) -> Result<T> {
            v.parse()
                .map_err(|_| anyhow::anyhow!("environment variable {key} = `{v}` is not valid"))
        }
        let s = &mut self.server;
        if let Some(v) = get("OVERTOP_BIND") {
            s.bind = v;
        }
        if let Some(v) = get("OVERTOP_DATABASE") {
            s.database = v.into();
        }
        if let Some(v) = get("OVERTOP_SLOTS") {
            s.local_slots = Some(parse("OVERTOP_SLOTS", v)?);
        }
        if let Some(v) = get("OVERTOP_THREADS_PER_SLOT") {
            s.threads_per_slot = parse("OVERTOP_THREADS_PER_SLOT", v)?;
        }
        if let Some(v) = get("OVERTOP_LEASE_SECONDS") {
            s.lease_seconds = parse("OVERTOP_LEASE_SECONDS", v)?;
        }
        if let Some(v) = get("OVERTOP_MAX_ATTEMPTS") {
            s.max_attempts = parse("OVERTOP_MAX_ATTEMPTS", v)?;
        }
        if let Some(v) = get("OVERTOP_READ_WITHOUT_TOKEN") {
            s.read_without_token = parse("OVERTOP_READ_WITHOUT_TOKEN", v)?;
        }
        if let Some(v) = get("OVERTOP_TOKENS") {
            for entry in v.split(',').filter(|e| !e.trim().is_empty()) {
                let parts: Vec<&str> = entry.trim().splitn(3, ':').collect();
                let [name, role, secret] = parts[..] else {
                    bail!("OVERTOP_TOKENS entry `{entry}` is not name:role:secret");
                };
                if secret.trim().is_empty() {
                    bail!("OVERTOP_TOKENS entry `{name}` has an empty secret");
                }
                let role: Role = serde_json::from_value(serde_json::Value::String(role.into()))
                    .map_err(|_| {
                        anyhow::anyhow!(
                            "OVERTOP_TOKENS: unknown role `{role}` (submit, work, admin)"
                        )
                    })?;
                self.tokens.push(TokenConfig {
                    name: name.into(),
                    sha256: hash_secret(secret),
                    roles: vec![role],
                });
            }
        }
        Ok(())
    }

    /// `server.bind` as an address.
    pub fn bind_address(&self) -> Result<SocketAddr> {
        self.server.bind.parse().with_context(|| {
            format!(
                "server.bind = `{}` is not an address like 127.0.0.1:8080",
                self.server.bind
            )
        })
    }

    /// The loopback rule: without any token (configured, or `stored_tokens` live ones made with
    /// `overtop admin tokens create`) authentication is off, and the server may only listen on a
    /// loopback address.
    pub fn check_exposure(&self, stored_tokens: i64) -> Result<()> {
        let addr = self.bind_address()?;
        if self.tokens.is_empty() && stored_tokens == 0 && !addr.ip().is_loopback() {
            bail!(
                "server.bind = {} is not a loopback address but no tokens are configured: \
                 configure [[tokens]] (or OVERTOP_TOKENS), or make one with `overtop admin \
                 tokens create`, to serve beyond this machine",
                self.server.bind
            );
        }
        Ok(())
    }

    /// Checks ranges.
    pub fn validate(&self) -> Result<()> {
        let s = &self.server;
        self.bind_address()?;
        for t in &self.tokens {
            if t.sha256.len() != 64 || !t.sha256.bytes().all(|b| b.is_ascii_hexdigit()) {
                bail!(
                    "tokens `{}`: sha256 must be 64 hexadecimal digits (the SHA-256 of the secret)",
                    t.name
                );
            }
            if t.sha256.eq_ignore_ascii_case(&hash_secret("")) {
                bail!(
                    "tokens `{}`: its secret is empty; an empty bearer would pass as this token",
                    t.name
                );
            }
        }
        let r = &self.retention;
        for (key, days) in [
            ("retention.events_days", r.events_days),
            ("retention.artifacts_days", r.artifacts_days),
        ] {
            if let Some(d) = days.filter(|d| !(*d > 0.0 && *d <= 36_500.0)) {
                bail!("{key} must be in (0, 36500] days, got {d}");
            }
        }
        if !(r.interval_seconds >= 1.0 && r.interval_seconds <= 86_400.0) {
            bail!(
                "retention.interval_seconds must be in [1, 86400], got {}",
                r.interval_seconds
            );
        }
        if !(s.lease_seconds >= 0.3 && s.lease_seconds <= 3600.0) {
            bail!(
                "server.lease_seconds must be in [0.3, 3600], got {}",
                s.lease_seconds
            );
        }
        if !(1..=100).contains(&s.max_attempts) {
            bail!(
                "server.max_attempts must be in [1, 100], got {}",
                s.max_attempts
            );
        }
        if !(1..=256).contains(&s.threads_per_slot) {
            bail!(
                "server.threads_per_slot must be in [1, 256], got {}",
                s.threads_per_slot
            );
        }
        if !(s.max_claim_wait_seconds > 0.0 && s.max_claim_wait_seconds <= 60.0) {
            bail!(
                "server.max_claim_wait_seconds must be in (0, 60], got {}",
                s.max_claim_wait_seconds
            );
        }
        if !(s.reaper_interval_seconds > 0.0 && s.reaper_interval_seconds <= 600.0) {
            bail!(
                "server.reaper_interval_seconds must be in (0, 600], got {}",
                s.reaper_interval_seconds
            );
        }
        let l = &self.limits;
        if !(1024..=1 << 30).contains(&l.body_bytes) {
            bail!(
                "limits.body_bytes must be in [1024, 2^30], got {}",
                l.body_bytes
            );
        }
        if !(l.job_particle_steps >= 1.0e6 && l.job_particle_steps <= 1.0e14) {
            bail!(
                "limits.job_particle_steps must be in [1e6, 1e14], got {}",
                l.job_particle_steps
            );
        }
        if !(1..=100_000).contains(&l.sweep_jobs) {
            bail!(
                "limits.sweep_jobs must be in [1, 100000], got {}",
                l.sweep_jobs
            );
        }
        if !(l.request_timeout_seconds > 0.0 && l.request_timeout_seconds <= 3600.0) {
            bail!(
                "limits.request_timeout_seconds must be in (0, 3600], got {}",
                l.request_timeout_seconds
            );
        }
        for t in &self.tokens {
            if t.sha256.len() != 64 || !t.sha256.chars().all(|c| c.is_ascii_hexdigit()) {
                bail!("token `{}`: sha256 must be 64 hex digits", t.name);
            }
            if t.roles.is_empty() {
                bail!("token `{}` has no role", t.name);
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_default_file_is_the_default() {
        let text = include_str!("../../../config/default.toml");
        let c: Config = toml::from_str(text).unwrap();
        c.validate().unwrap();
        let d = Config::default();
        assert_eq!(c.server.bind, d.server.bind);
        assert_eq!(c.server.lease_seconds, d.server.lease_seconds);
        assert_eq!(c.limits.body_bytes, d.limits.body_bytes);
        assert!(c.tokens.is_empty());
    }

    #[test]
    fn bad_configs_fail_with_the_key() {
        let err = toml::from_str::<Config>("[server]\nlease_second = 3\n")
            .unwrap_err()
            .to_string();
        assert!(err.contains("lease_second"), "{err}");
        let mut c = Config::default();
        c.server.bind = "0.0.0.0:8080".into();
        c.validate().unwrap();
        assert!(
            c.check_exposure(0)
                .unwrap_err()
                .to_string()
                .contains("loopback")
        );
        // A token made with `overtop admin tokens create` counts as one configured.
        c.check_exposure(1).unwrap();
        c.apply_env(|k| (k == "OVERTOP_TOKENS").then(|| "ci:work:s3cret".to_string()))
            .unwrap();
        c.validate().unwrap();
        c.check_exposure(0).unwrap();
        assert_eq!(c.tokens[0].sha256, hash_secret("s3cret"));
        let mut c = Config::default();
        c.server.lease_seconds = 0.0;
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("server.lease_seconds")
        );
        let mut c = Config::default();
        assert!(
            c.apply_env(|k| (k == "OVERTOP_SLOTS").then(|| "many".to_string()))
                .is_err()
        );
        let c: Config = toml::from_str("[retention]\nevents_days = 0\n").unwrap();
        let err = c.validate().unwrap_err().to_string();
        assert!(
            err.contains("retention.events_days must be in (0, 36500]"),
            "{err}"
        );
    }

    #[test]
    fn retention_is_off_by_default_and_cuts_by_days() {
        let c = Config::default();
        assert!(!c.retention.is_on());
        assert_eq!(c.retention.cutoffs(1_000), (None, None));
        let c: Config = toml::from_str("[retention]\nartifacts_days = 2\n").unwrap();
        c.validate().unwrap();
        assert!(c.retention.is_on());
        let now = 10 * 86_400_000;
        assert_eq!(c.retention.cutoffs(now), (None, Some(8 * 86_400_000)));
    }

    /// Issue 18, item 5: an empty secret would let an empty bearer in, and with a token
    /// configured the server binds beyond loopback.
    #[test]
    fn an_empty_token_secret_is_refused() {
        let mut c = Config::default();
        c.server.bind = "0.0.0.0:8080".into();
        let err = c
            .apply_env(|k| (k == "OVERTOP_TOKENS").then(|| "ci:work:".to_string()))
            .unwrap_err()
            .to_string();
        assert!(err.contains("`ci` has an empty secret"), "{err}");
        for (sha256, needle) in [
            (hash_secret(""), "its secret is empty"),
            ("abc".to_string(), "64 hexadecimal digits"),
        ] {
            let mut c = Config::default();
            c.tokens.push(TokenConfig {
                name: "lab".into(),
                sha256,
                roles: vec![Role::Submit],
            });
            let err = c.validate().unwrap_err().to_string();
            assert!(err.contains(needle), "{err}");
        }
    }
}
