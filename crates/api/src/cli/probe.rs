//! `overtop probe URL`: exit 0 when the URL answers 200 in time (the containers' health check).

use super::*;

pub(super) fn probe(url: &str, timeout: f64) -> Result<()> {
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
