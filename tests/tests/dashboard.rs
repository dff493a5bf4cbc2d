//! The dashboard in a real browser (issue 20): headless Chromium, driven over WebDriver, loads
//! the pages the real `overtop serve` embeds, against a finished sweep, and what it shows is
//! checked against the JSON API. Screenshots are kept in `target/dashboard-screenshots/` for a
//! person to look at.

use std::path::PathBuf;

use overtop_e2e::browser::Browser;
use overtop_e2e::{Server, Worker, finished_sweep, get_json, http_with_token, post_json, scratch};
use serde_json::{Value, json};

fn screenshot(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../target/dashboard-screenshots")
        .join(format!("{name}.png"))
}

/// The number a cell shows, which the page rounds to 4 significant digits.
fn close(cell: &str, value: f64, what: &str) {
    let shown: f64 = cell
        .parse()
        .unwrap_or_else(|_| panic!("{what}: `{cell}` is not a number"));
    assert!(
        (shown - value).abs() <= 1e-3 * value.abs().max(1e-12),
        "{what}: the page shows {shown}, the API says {value}"
    );
}

#[test]
fn the_pages_show_the_queue_a_sweep_and_a_job_as_the_api_does() {
    let Some(browser) = Browser::start() else {
        return;
    };
    let dir = scratch("dashboard");
    let server = Server::start("127.0.0.1:0", &dir.join("q.db"), &["--slots", "0"]);
    let worker = Worker::start(&server.url, &["--slots", "2"]);
    let body = json!({"name": "toe depth x kind",
        "base": {"wave": {"case": 8}, "solver": {"end_time": 0.1},
            "outputs": {"frame_interval": 0.05, "snapshot_times": [0.1]}},
        "grid": {"breakwater.toe_depth": [0.0, 0.05, 0.1], "breakwater.kind": ["reflective", "transmissive"]}});
    let (sweep, results) = finished_sweep(&server.addr, &body, 6);
    let rows = results["results"].as_array().unwrap();

    // The sweep: one table row per job with the API's values, one plot mark per job.
    browser.goto(&format!("{}/#/sweeps/{sweep}", server.url));
    let table = browser.wait(
        "the results table",
        "const rows = document.querySelectorAll('#sweep-results-table tbody tr');
         if (rows.length !== 6) return null;
         const head = [...document.querySelectorAll('#sweep-results-table th')].map(th => th.textContent);
         return {head, rows: [...rows].map(tr => ({job: Number(tr.dataset.job),
             cells: [...tr.cells].map(td => td.textContent)}))};",
    );
    let head: Vec<&str> = table["head"]
        .as_array()
        .unwrap()
        .iter()
        .map(|h| h.as_str().unwrap())
        .collect();
    let col = |label: &str| {
        head.iter()
            .position(|h| *h == label)
            .unwrap_or_else(|| panic!("no column `{label}` in {head:?}"))
    };
    for shown in table["rows"].as_array().unwrap() {
        let job = shown["job"].as_i64().unwrap();
        let row = rows
            .iter()
            .find(|r| r["job_id"] == job)
            .expect("a job of the sweep");
        let cells = shown["cells"].as_array().unwrap();
        let cell = |label: &str| cells[col(label)].as_str().unwrap();
        let result = &row["result"];
        assert_eq!(cell("Job"), format!("#{job}"));
        assert_eq!(cell("State"), "succeeded");
        assert_eq!(
            cell("breakwater.kind"),
            row["parameters"]["breakwater.kind"].as_str().unwrap()
        );
        close(
            cell("breakwater.toe_depth"),
            row["parameters"]["breakwater.toe_depth"].as_f64().unwrap(),
            "toe depth",
        );
        assert_eq!(cell("B"), result["overtopping"]["B"].to_string());
        assert_eq!(cell("d"), result["overtopping"]["d"].to_string());
        // H is marked where it is theory's, the run having measured none.
        let h = cell("H (m)");
        let (h, theory) = h
            .strip_suffix(" (theory)")
            .map_or((h, false), |v| (v, true));
        assert_eq!(theory, result["waves"]["h_measured"] == false, "{h}");
        close(h, result["waves"]["H"].as_f64().unwrap(), "H");
        close(
            cell("tanθ"),
            result["structure"]["tan_theta"].as_f64().unwrap(),
            "tanθ",
        );
        close(
            cell("max Courant"),
            result["run"]["max_courant"].as_f64().unwrap(),
            "Courant",
        );
    }
    let marks = browser.script(
        "return [...document.querySelectorAll('#sweep-plot circle.mark')].map(c => Number(c.dataset.job)).sort((a, b) => a - b)",
        json!([]),
    );
    let mut ids: Vec<i64> = rows.iter().map(|r| r["job_id"].as_i64().unwrap()).collect();
    ids.sort_unstable();
    assert_eq!(marks, json!(ids), "one mark per job");
    let axes = browser.script(
        "return [...document.querySelectorAll('#sweep-plot text.axis-title')].map(t => t.textContent)",
        json!([]),
    );
    assert_eq!(axes, json!(["breakwater.toe_depth", "Q/HL"]));
    assert!(
        browser
            .script(
                "return document.querySelectorAll('#sweep-plot text.tick').length",
                json!([])
            )
            .as_u64()
            .unwrap()
            >= 6,
        "the axes have tick labels"
    );
    // Sorting: the job column, clicked twice, puts the last job first.
    browser.click("#sweep-results-table th[data-key=job]");
    browser.click("#sweep-results-table th[data-key=job]");
    let first = browser.script(
        "return Number(document.querySelector('#sweep-results-table tbody tr').dataset.job)",
        json!([]),
    );
    assert_eq!(first, json!(ids[5]), "sorted by job, descending");
    // Colour by kind: two colours, named in the legend.
    browser.click("#plot-colour option[value='breakwater.kind']");
    let colours = browser.wait(
        "the plot coloured by kind",
        "const fills = new Set([...document.querySelectorAll('#sweep-plot circle.mark')].map(c => c.getAttribute('fill')));
         const legend = [...document.querySelectorAll('#sweep-plot text.legend')].map(t => t.textContent);
         return fills.size === 2 ? legend : null;",
    );
    assert_eq!(
        colours,
        json!([
            "breakwater.kind = \"reflective\"",
            "breakwater.kind = \"transmissive\""
        ])
    );
    // The CSV button saves what the API serves (fetched with the page's token).
    browser.script(
        "const made = URL.createObjectURL.bind(URL);
         URL.createObjectURL = (blob) => { blob.text().then(t => { window.savedCsv = t; }); return made(blob); };",
        json!([]),
    );
    browser.click("#csv");
    let saved = browser.wait("the saved CSV", "return window.savedCsv || null;");
    let (status, csv) = overtop_e2e::http(
        &server.addr,
        "GET",
        &format!("/api/v1/sweeps/{sweep}/results.csv"),
        None,
    )
    .unwrap();
    assert_eq!(status, 200);
    assert_eq!(saved, json!(csv));
    browser.screenshot(&screenshot("sweep"));
    // The choice is in the address, so a link shows the same plot.
    let hash = browser.script("return location.hash", json!([]));
    assert!(
        hash.as_str().unwrap().contains("colour=breakwater.kind"),
        "{hash}"
    );
    browser.goto(&format!("{}/#/sweeps/{sweep}?x=tan_theta&y=B", server.url));
    let axes = browser.wait(
        "the plot from the link",
        "const t = [...document.querySelectorAll('#sweep-plot text.axis-title')].map(t => t.textContent);
         return t.length && t[0] === 'tanθ' ? t : null;",
    );
    assert_eq!(axes, json!(["tanθ", "B (particles)"]));

    // The queue: the counts and the worker the API reports.
    let queue = get_json(&server.addr, "/api/v1/queue");
    browser.goto(&format!("{}/#/", server.url));
    let counts = browser.wait(
        "the counts",
        "const cards = document.querySelectorAll('.count');
         return cards.length ? Object.fromEntries([...cards].map(c => [c.dataset.state, Number(c.querySelector('b').textContent)])) : null;",
    );
    for (state, n) in queue["counts"].as_object().unwrap() {
        assert_eq!(&counts[state.as_str()], n, "{state}");
    }
    assert_eq!(counts["total"], 6);
    let workers = browser.wait(
        "the workers",
        "const rows = document.querySelectorAll('#workers-table tbody tr');
         return rows.length ? [...rows].map(r => r.cells[0].textContent) : null;",
    );
    let worker_ids: Vec<Value> = queue["workers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w["id"].clone())
        .collect();
    assert_eq!(workers, json!(worker_ids));
    browser.screenshot(&screenshot("queue"));

    // One job: its result, its series plotted, its snapshots, events and artifacts.
    let job = ids[0];
    let events = get_json(&server.addr, &format!("/api/v1/jobs/{job}/events"));
    let artifacts = get_json(&server.addr, &format!("/api/v1/jobs/{job}/artifacts"));
    let artifacts: Vec<&str> = artifacts["artifacts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a.as_str().unwrap())
        .collect();
    let snapshots = artifacts
        .iter()
        .filter(|a| a.starts_with("snapshots/"))
        .count();
    assert!(snapshots >= 2, "{artifacts:?}");
    browser.goto(&format!("{}/#/jobs/{job}", server.url));
    let page = browser.wait(
        "the job page with its snapshots",
        &format!(
            "const imgs = [...document.querySelectorAll('.snapshots img')];
             if (imgs.length !== {snapshots} || !imgs.every(i => i.complete && i.naturalWidth > 0)) return null;
             return {{B: document.querySelector('#job-result tr[data-key=B] td').textContent,
                 events: document.querySelectorAll('#job-events tbody tr').length,
                 artifacts: [...document.querySelectorAll('#job-artifacts a')].map(a => a.textContent),
                 plots: [...document.querySelectorAll('svg.plot > text[font-weight=bold]')].map(t => t.textContent)}};"
        ),
    );
    let result = rows.iter().find(|r| r["job_id"] == job).unwrap();
    assert_eq!(page["B"], result["result"]["overtopping"]["B"].to_string());
    assert_eq!(page["events"], events["events"].as_array().unwrap().len());
    assert_eq!(page["artifacts"], json!(artifacts));
    assert_eq!(
        page["plots"],
        json!([
            "Surface at the gauges and the paddle",
            "Particles overtopped, B(t)"
        ])
    );
    browser.screenshot(&screenshot("job"));
    drop(worker);
}

#[test]
fn the_submit_form_shows_the_apis_field_errors_and_creates_a_sweep() {
    let dir = scratch("dashboard-submit");
    let server = Server::start("127.0.0.1:0", &dir.join("q.db"), &["--slots", "0"]);
    let Some(browser) = Browser::start() else {
        return;
    };
    browser.goto(&format!("{}/#/submit", server.url));
    browser.wait(
        "the form",
        "return document.querySelector('#sweep-form') !== null",
    );
    browser.fill("#sweep-name", "toe depths");
    let bad_grid = r#"{"breakwater.toe_depth": [0.0, -5.0]}"#;
    browser.fill("#sweep-grid", bad_grid);
    browser.click("#sweep-submit");
    let shown = browser.wait(
        "the grid's error",
        "const e = document.querySelector('#sweep-grid-error');
         return e && !e.hidden ? e.textContent : null;",
    );
    // The same body straight to the API: the page shows its field and message.
    let [base, grid] = ["#sweep-base", "#sweep-grid"].map(|css| {
        browser.script(
            &format!("return JSON.parse(document.querySelector('{css}').value)"),
            json!([]),
        )
    });
    assert_eq!(grid, json!({"breakwater.toe_depth": [0, -5]}));
    let (status, refusal) = post_json(
        &server.addr,
        "/api/v1/sweeps",
        &json!({"name": "toe depths", "base": base, "grid": grid}),
    );
    assert_eq!(status, 422, "{refusal}");
    let field = refusal["error"]["field"].as_str().unwrap();
    let message = refusal["error"]["message"].as_str().unwrap();
    assert_eq!(shown, json!(format!("{field}: {message}")));
    assert_eq!(
        browser.script(
            "return document.querySelector('#sweep-grid').getAttribute('aria-invalid')",
            json!([])
        ),
        json!("true")
    );
    // A bad replicate count is shown beside its own field.
    browser.fill("#sweep-grid", r#"{"breakwater.toe_depth": [0.0, 0.05]}"#);
    browser.fill("#sweep-replicates", "0");
    browser.click("#sweep-submit");
    let shown = browser.wait(
        "the replicates' error",
        "const e = document.querySelector('#sweep-replicates-error');
         const g = document.querySelector('#sweep-grid-error');
         return e && !e.hidden && g.hidden ? e.textContent : null;",
    );
    assert!(
        shown.as_str().unwrap().starts_with("replicates: "),
        "{shown}"
    );
    let sweeps = get_json(&server.addr, "/api/v1/sweeps");
    assert_eq!(sweeps["sweeps"], json!([]), "nothing is stored");
    browser.screenshot(&screenshot("submit-error"));
    // Corrected, it creates the sweep and shows it.
    browser.fill("#sweep-replicates", "2");
    browser.click("#sweep-submit");
    let heading = browser.wait(
        "the new sweep's page",
        "const h = document.querySelector('#sweep-head h1');
         return location.hash.startsWith('#/sweeps/') && h ? [location.hash, h.textContent] : null;",
    );
    let id: i64 = heading[0]
        .as_str()
        .unwrap()
        .trim_start_matches("#/sweeps/")
        .parse()
        .unwrap();
    assert_eq!(heading[1], json!(format!("Sweep #{id}: toe depths")));
    let sweep = get_json(&server.addr, &format!("/api/v1/sweeps/{id}"));
    assert_eq!(sweep["sweep"]["name"], "toe depths");
    assert_eq!(sweep["sweep"]["total"], 4, "2 depths x 2 replicates");
}

#[test]
fn with_auth_on_the_pages_ask_for_a_token_and_work_with_one() {
    let dir = scratch("dashboard-auth");
    let server = Server::start_with_env(
        "127.0.0.1:0",
        &dir.join("q.db"),
        &["--slots", "0"],
        &[
            ("OVERTOP_TOKENS", "lab:submit:lab-secret"),
            ("OVERTOP_READ_WITHOUT_TOKEN", "false"),
        ],
    );
    let Some(browser) = Browser::start() else {
        return;
    };
    browser.goto(&format!("{}/#/", server.url));
    let refused = browser.wait(
        "the refusal",
        "const e = document.querySelector('#error'); return e && !e.hidden ? e.textContent : null;",
    );
    assert!(
        refused.as_str().unwrap().contains("enter a token"),
        "{refused}"
    );
    assert_eq!(
        browser.script(
            "return document.querySelectorAll('.count').length",
            json!([])
        ),
        0
    );
    browser.fill("#token", "lab-secret");
    browser.click("#token-save");
    browser.wait(
        "the counts, read with the token",
        "const t = document.querySelector('.count[data-state=total] b');
         return t && document.querySelector('#error').hidden ? t.textContent === '0' : null;",
    );
    // Kept for this tab's session only.
    assert_eq!(
        browser.script(
            "return [localStorage.length, sessionStorage.getItem('overtop-token')]",
            json!([])
        ),
        json!([0, "lab-secret"])
    );
    browser.goto(&format!("{}/#/submit", server.url));
    browser.wait(
        "the form",
        "return document.querySelector('#sweep-form') !== null",
    );
    browser.fill("#sweep-name", "with a token");
    browser.click("#sweep-submit");
    let hash = browser.wait(
        "the new sweep",
        "return location.hash.startsWith('#/sweeps/') && document.querySelector('#sweep-head h1') ? location.hash : null;",
    );
    let id = hash.as_str().unwrap().trim_start_matches("#/sweeps/");
    let (status, body) = http_with_token(
        &server.addr,
        "GET",
        &format!("/api/v1/sweeps/{id}"),
        None,
        Some("lab-secret"),
    )
    .unwrap();
    assert_eq!(status, 200, "{body}");
    assert!(body.contains("\"name\":\"with a token\""), "{body}");
    browser.screenshot(&screenshot("auth"));
    // Forgotten, the token no longer reads.
    browser.click("#token-clear");
    browser.wait(
        "the refusal again",
        "const e = document.querySelector('#error'); return e && !e.hidden ? e.textContent.includes('enter a token') : null;",
    );
}

#[test]
fn a_running_job_shows_its_progress_live_and_can_be_cancelled() {
    let Some(browser) = Browser::start() else {
        return;
    };
    let dir = scratch("dashboard-live");
    // A short lease: the worker heartbeats its progress every half second.
    let server = Server::start_with_env(
        "127.0.0.1:0",
        &dir.join("q.db"),
        &["--slots", "0"],
        &[("OVERTOP_LEASE_SECONDS", "1.5")],
    );
    let _worker = Worker::start(&server.url, &["--slots", "1"]);
    let spec = json!({"wave": {"case": 8}, "solver": {"end_time": 30.0}});
    let (status, v) = post_json(&server.addr, "/api/v1/jobs", &spec);
    assert_eq!(status, 201, "{v}");
    let job = v["job"]["id"].as_i64().unwrap();
    browser.goto(&format!("{}/#/", server.url));
    let shown = browser.wait(
        "the running job's progress",
        "const row = document.querySelector('#running-jobs tbody tr');
         if (!row) return null;
         const bar = row.querySelector('[role=progressbar]');
         const eta = row.cells[5].textContent;
         return Number(bar.getAttribute('aria-valuenow')) > 0 && eta ? [Number(row.dataset.job), eta] : null;",
    );
    assert_eq!(shown[0], job);
    // The bar is filled as far as it says (its width set under the page's CSP).
    let filled = browser.script(
        "const bar = document.querySelector('#running-jobs [role=progressbar]');
         const fill = bar.querySelector('.fill').getBoundingClientRect().width;
         return [100 * fill / bar.getBoundingClientRect().width, Number(bar.getAttribute('aria-valuenow'))];",
        json!([]),
    );
    let (width, said) = (filled[0].as_f64().unwrap(), filled[1].as_f64().unwrap());
    assert!(
        (width - said).abs() <= 1.5 && width < 100.0,
        "filled {width} % for {said} %"
    );
    let api = get_json(&server.addr, &format!("/api/v1/jobs/{job}"));
    assert_eq!(api["job"]["state"], "running");
    assert!(api["job"]["progress"]["eta_seconds"].as_f64().unwrap() > 0.0);
    // The page follows the job without a reload.
    let first: f64 = browser
        .script(
            "return Number(document.querySelector('#running-jobs [role=progressbar]').getAttribute('aria-valuenow'))",
            json!([]),
        )
        .as_f64()
        .unwrap();
    browser.wait(
        "the progress to move on",
        &format!(
            "const bar = document.querySelector('#running-jobs [role=progressbar]');
             return bar && Number(bar.getAttribute('aria-valuenow')) > {first};"
        ),
    );
    // Cancelled from its page (auth is off on loopback without tokens).
    browser.goto(&format!("{}/#/jobs/{job}", server.url));
    browser.wait(
        "the cancel button",
        "return document.querySelector('#job-cancel') !== null",
    );
    browser.click("#job-cancel");
    browser.wait(
        "the job cancelled on its page",
        "const s = document.querySelector('#job-head .state');
         return s && s.textContent === 'cancelled' && !document.querySelector('#job-cancel');",
    );
    let api = get_json(&server.addr, &format!("/api/v1/jobs/{job}"));
    assert_eq!(api["job"]["state"], "cancelled");
}

#[test]
fn a_reader_without_a_token_sees_no_button_it_may_not_use() {
    let Some(browser) = Browser::start() else {
        return;
    };
    let dir = scratch("dashboard-reader");
    // Reads open (the default), submissions need the token.
    let server = Server::start_with_env(
        "127.0.0.1:0",
        &dir.join("q.db"),
        &["--slots", "0"],
        &[(
            "OVERTOP_TOKENS",
            "lab:submit:lab-secret,ops:admin:ops-secret",
        )],
    );
    let whoami = |token: Option<&str>| {
        let (status, body) =
            http_with_token(&server.addr, "GET", "/api/v1/whoami", None, token).unwrap();
        assert_eq!(status, 200, "{body}");
        serde_json::from_str::<Value>(&body).unwrap()
    };
    assert_eq!(
        whoami(None),
        json!({"auth": true, "token": null, "may": []})
    );
    assert_eq!(
        whoami(Some("lab-secret")),
        json!({"auth": true, "token": "lab", "may": ["submit"]})
    );
    assert_eq!(
        whoami(Some("ops-secret"))["may"],
        json!(["submit", "work", "admin"])
    );
    let body = json!({"name": "queued", "base": {"wave": {"case": 8}},
        "grid": {"breakwater.toe_depth": [0.0, 0.1]}});
    let (status, created) = http_with_token(
        &server.addr,
        "POST",
        "/api/v1/sweeps",
        Some(&body.to_string()),
        Some("lab-secret"),
    )
    .unwrap();
    assert_eq!(status, 201, "{created}");
    let sweep = serde_json::from_str::<Value>(&created).unwrap()["sweep"]["id"].clone();
    let buttons = "const h = document.querySelector('#sweep-head h1');
         return h ? [!!document.querySelector('#retry'), !!document.querySelector('#cancel'),
             document.querySelector('#token-state').textContent] : null;";
    browser.goto(&format!("{}/#/sweeps/{sweep}", server.url));
    assert_eq!(
        browser.wait("the sweep, read without a token", buttons),
        json!([false, false, "no token"])
    );
    browser.goto(&format!("{}/#/submit", server.url));
    let disabled = browser.wait(
        "the form",
        "const b = document.querySelector('#sweep-submit');
         return b ? [b.disabled, !!document.querySelector('#sweep-needs-token')] : null;",
    );
    assert_eq!(disabled, json!([true, true]));
    browser.fill("#token", "lab-secret");
    browser.click("#token-save");
    browser.wait(
        "the form enabled by the token",
        "const b = document.querySelector('#sweep-submit'); return b && !b.disabled;",
    );
    browser.goto(&format!("{}/#/sweeps/{sweep}", server.url));
    assert_eq!(
        browser.wait("the sweep, read with the token", buttons),
        json!([true, true, "token “lab”: submit"])
    );
}

#[test]
fn a_replicated_sweep_plots_each_points_mean_with_its_interval() {
    let Some(browser) = Browser::start() else {
        return;
    };
    let dir = scratch("dashboard-replicates");
    let server = Server::start("127.0.0.1:0", &dir.join("q.db"), &["--slots", "0"]);
    let _worker = Worker::start(&server.url, &["--slots", "2"]);
    let body = json!({"name": "replicated", "replicates": 2,
        "base": {"wave": {"case": 8}, "solver": {"end_time": 0.1}},
        "grid": {"breakwater.toe_depth": [0.0, 0.1]}});
    let (sweep, results) = finished_sweep(&server.addr, &body, 4);
    browser.goto(&format!("{}/#/sweeps/{sweep}", server.url));
    browser.wait(
        "a mark per run",
        "return document.querySelectorAll('#sweep-plot circle.mark[data-job]').length === 4;",
    );
    browser.click("#plot-means");
    let marks = browser.wait(
        "a mark per grid point",
        "const m = [...document.querySelectorAll('#sweep-plot circle.mark')];
         return m.length === 2 && m.every(c => c.dataset.point !== undefined)
             ? m.map(c => c.querySelector('title').textContent) : null;",
    );
    for (k, point) in results["points"].as_array().unwrap().iter().enumerate() {
        let title = marks[k].as_str().unwrap();
        let shown = title
            .strip_prefix("2 runs of ")
            .and_then(|t| t.split_once(": Q/HL"))
            .map(|(p, _)| serde_json::from_str::<Value>(p).unwrap())
            .unwrap_or_else(|| panic!("{title}"));
        let depth = |v: &Value| v["breakwater.toe_depth"].as_f64().unwrap();
        assert_eq!(depth(&shown), depth(&point["parameters"]), "{title}");
        let shown_mean = title
            .split_once(": Q/HL ")
            .and_then(|(_, rest)| rest.split(' ').next())
            .unwrap_or_else(|| panic!("{title}"));
        close(
            shown_mean,
            point["values"]["Q_over_HL"]["mean"].as_f64().unwrap(),
            "the point's mean",
        );
    }
    let legend = browser.script(
        "return [...document.querySelectorAll('#sweep-plot text.legend')].map(t => t.textContent)",
        json!([]),
    );
    assert_eq!(legend, json!(["2 grid points"]));
    assert!(
        browser
            .script("return location.hash", json!([]))
            .as_str()
            .unwrap()
            .contains("means=1")
    );
}
