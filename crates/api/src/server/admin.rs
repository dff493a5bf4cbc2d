//! The admin routes (issue 21): an online backup of the whole store, streamed to the caller.

use std::sync::atomic::{AtomicU64, Ordering};

use axum::body::{Body, Bytes};
use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::IntoResponse;

use super::extract::{Allowed, ToAdminister};
use super::{ApiError, ApiResult, AppState};
use overtop_runner::store::now_ms;

/// Bytes read from the backup file per chunk of the response.
const CHUNK: usize = 1 << 20;

static BACKUPS: AtomicU64 = AtomicU64::new(0);

fn io_error(what: &str, e: std::io::Error) -> ApiError {
    tracing::error!(error = %e, "{what}");
    ApiError::new(
        StatusCode::INTERNAL_SERVER_ERROR,
        "internal",
        format!("{what}: {e}"),
    )
}

/// `POST /api/v1/admin/backup` (admin): a consistent copy of the database
/// ([`overtop_runner::store::Store::backup`], taken while the server runs) as an
/// `application/vnd.sqlite3` download; `x-backup-contents` says what it holds. The copy is made
/// beside the database and removed once opened, so nothing is left behind.
pub(super) async fn backup(State(s): State<AppState>, _: Allowed<ToAdminister>) -> ApiResult {
    let stamp = now_ms();
    let database = &s.config.server.database;
    let mut name = database.file_name().unwrap_or_default().to_os_string();
    name.push(format!(
        ".backup-{}-{stamp}-{}",
        std::process::id(),
        BACKUPS.fetch_add(1, Ordering::Relaxed)
    ));
    let path = database.with_file_name(name);
    let contents = s.store.backup(&path).await?;
    let file = std::fs::File::open(&path).map_err(|e| io_error("opening the backup", e));
    // Unlinked while open: the download reads it, and nothing stays on disk whatever happens.
    let _ = std::fs::remove_file(&path);
    let file = file?;
    let len = file
        .metadata()
        .map_err(|e| io_error("reading the backup", e))?
        .len();
    let chunks = futures_util::stream::unfold(Some(file), |file| async move {
        let mut file = file?;
        let read = tokio::task::spawn_blocking(move || {
            let mut buf = vec![0; CHUNK];
            let n = std::io::Read::read(&mut file, &mut buf)?;
            buf.truncate(n);
            Ok::<_, std::io::Error>((file, buf))
        })
        .await
        .unwrap_or_else(|e| Err(std::io::Error::other(e)));
        match read {
            Ok((_, buf)) if buf.is_empty() => None,
            Ok((file, buf)) => Some((Ok(Bytes::from(buf)), Some(file))),
            Err(e) => Some((Err(e), None)),
        }
    });
    let mut response = Body::from_stream(chunks).into_response();
    let h = response.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/vnd.sqlite3"),
    );
    h.insert(header::CONTENT_LENGTH, HeaderValue::from(len));
    if let Ok(v) = HeaderValue::from_str(&format!(
        "attachment; filename=\"overtop-backup-{stamp}.db\""
    )) {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    if let Ok(v) = HeaderValue::from_str(&serde_json::to_string(&contents).unwrap_or_default()) {
        h.insert("x-backup-contents", v);
    }
    Ok(response)
}
