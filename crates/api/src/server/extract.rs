//! The extractors every handler starts with, so that a handler reads as what it does: who may
//! call it ([`Allowed`]) or who calls ([`Caller`]), its JSON body under the API's rules ([`JsonBody`]), its path ([`Path`]).

use std::marker::PhantomData;

use axum::body::Bytes;
use axum::extract::{FromRequest, FromRequestParts, Request};
use axum::http::StatusCode;
use serde_json::Value;

use super::{ApiError, AppState, json_body};
use crate::config::Role;

/// What a route needs of its caller's token.
pub(super) trait Need: Send + Sync + 'static {
    /// The role (none: a read, open where `server.read_without_token` allows it).
    const ROLE: Option<Role>;
}

/// Any reader.
pub(super) struct ToRead;
/// The `submit` role (or `admin`).
pub(super) struct ToSubmit;
/// The `work` role (or `admin`).
pub(super) struct ToWork;
/// The `admin` role.
pub(super) struct ToAdminister;

impl Need for ToRead {
    const ROLE: Option<Role> = None;
}
impl Need for ToSubmit {
    const ROLE: Option<Role> = Some(Role::Submit);
}
impl Need for ToWork {
    const ROLE: Option<Role> = Some(Role::Work);
}
impl Need for ToAdminister {
    const ROLE: Option<Role> = Some(Role::Admin);
}

/// The caller's token allows `N` ([`AppState::authorize`]); 401 or 403 otherwise, before the
/// body is read.
pub(super) struct Allowed<N>(PhantomData<N>);

impl<N: Need> FromRequestParts<AppState> for Allowed<N> {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut axum::http::request::Parts,
        state: &AppState,
    ) -> Result<Self, Self::Rejection> {
        state.authorize(&parts.headers, N::ROLE).await?;
        Ok(Self(PhantomData))
    }
}

/// Who calls: the name and roles of the caller's token (`None` without one, or with auth off),
/// after the same check as [`Allowed<ToRead>`] (401 where reads need a token).
pub(super) struct Caller(pub Option<(String, Vec<Role>)>);

impl FromRequestParts<AppState> for Caller {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut axum::http::request::Parts,
        state: &AppState,
    ) -> Result<Self, Self::Rejection> {
        state.authorize(&parts.headers, None).await?;
        if !state.auth {
            return Ok(Self(None));
        }
        Ok(Self(state.identify(&parts.headers).await?))
    }
}

/// A JSON body read under the API's rules: `Content-Type: application/json` (415), the body
/// limit (413), UTF-8 and well-formed with no duplicate key (400).
pub(super) struct JsonBody(pub Value);

impl FromRequest<AppState> for JsonBody {
    type Rejection = ApiError;

    async fn from_request(request: Request, state: &AppState) -> Result<Self, Self::Rejection> {
        let headers = request.headers().clone();
        let body = Bytes::from_request(request, state).await;
        json_body(&headers, body).map(Self)
    }
}

/// axum's path extractor, whose refusals (a percent-encoding that is not UTF-8, say) are
/// answered like every other error, in JSON (issue 18, item 6), instead of as plain text.
pub(super) struct Path<T>(pub T);

impl<S: Send + Sync, T: serde::de::DeserializeOwned + Send> FromRequestParts<S> for Path<T> {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut axum::http::request::Parts,
        state: &S,
    ) -> Result<Self, Self::Rejection> {
        match axum::extract::Path::<T>::from_request_parts(parts, state).await {
            Ok(axum::extract::Path(value)) => Ok(Self(value)),
            Err(e) => Err(ApiError::new(
                StatusCode::BAD_REQUEST,
                "bad_request",
                format!("the path cannot be read: {}", e.body_text()),
            )),
        }
    }
}
