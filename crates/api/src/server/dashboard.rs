//! The dashboard (issue 20): one HTML page, its script and its style sheet, embedded in the binary
//! so that the server needs no files, no build step and no network to serve it. The page reads
//! the same JSON API as every other client, with the token a person types in (kept in the
//! browser's session storage), so the API's role rules apply to it unchanged.

use super::*;

/// The embedded files: (name under `/ui/`, media type, contents).
const ASSETS: &[(&str, &str, &str)] = &[
    (
        "app.js",
        "text/javascript; charset=utf-8",
        include_str!("../../dashboard/app.js"),
    ),
    (
        "plot.js",
        "text/javascript; charset=utf-8",
        include_str!("../../dashboard/plot.js"),
    ),
    (
        "app.css",
        "text/css; charset=utf-8",
        include_str!("../../dashboard/app.css"),
    ),
];

const INDEX: &str = include_str!("../../dashboard/index.html");

/// Scripts and styles from this server only, no inline script, images from `blob:` (the
/// snapshots, fetched with the token) and `data:`.
const POLICY: &str = "default-src 'self'; img-src 'self' blob: data:; object-src 'none'; \
                      frame-ancestors 'none'; base-uri 'none'; form-action 'none'";

fn page(media: &'static str, body: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, media),
            (header::CONTENT_SECURITY_POLICY, POLICY),
            (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        body,
    )
        .into_response()
}

/// `GET /`: the page (a reader needs no token to load it; its data is read with one where the
/// configuration asks for it).
pub(super) async fn index() -> Response {
    page("text/html; charset=utf-8", INDEX)
}

/// `GET /ui/{asset}`: the page's script and style sheet.
pub(super) async fn asset(Path(name): Path<String>) -> Result<Response, ApiError> {
    ASSETS
        .iter()
        .find(|(n, _, _)| *n == name)
        .map(|(_, media, body)| page(media, body))
        .ok_or_else(|| {
            ApiError::new(
                StatusCode::NOT_FOUND,
                "not_found",
                format!("no dashboard file `{name}`"),
            )
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every file the page loads is embedded, and nothing it loads comes from elsewhere.
    #[test]
    fn the_page_loads_only_embedded_files() {
        // What the browser fetches to show the page: scripts' src and style sheets' href.
        let attribute = |tag: &str, name: &str| {
            let attr = format!("{name}=\"");
            let at = tag.find(&attr).map(|k| k + attr.len());
            at.map(|k| tag[k..].split('"').next().unwrap().to_string())
        };
        let mut loaded = Vec::new();
        for tag in INDEX.split('<').skip(1) {
            let tag = tag.split('>').next().unwrap();
            if tag.starts_with("script") {
                loaded.extend(attribute(tag, "src"));
            } else if tag.starts_with("link") {
                loaded.extend(attribute(tag, "href"));
            }
        }
        assert!(!loaded.is_empty());
        for path in &loaded {
            let name = path
                .strip_prefix("/ui/")
                .unwrap_or_else(|| panic!("`{path}` is not an embedded file"));
            assert!(
                ASSETS.iter().any(|(n, _, _)| *n == name),
                "`{path}` missing"
            );
        }
        for (name, _, body) in ASSETS {
            let body = body.replace("http://www.w3.org/2000/svg", "");
            assert!(
                !body.contains("http://") && !body.contains("https://"),
                "{name}"
            );
        }
    }
}
