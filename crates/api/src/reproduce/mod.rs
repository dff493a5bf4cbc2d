//! `overtop reproduce`: the reference study's figures as sweeps through the service (an embedded
//! server with local workers by default, or `--server URL`), then CSV files, plots, snapshots and
//! `REPORT.md` with the six findings decided by the numbers (DESIGN §3.3).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use serde_json::{Value, json};

use overtop_mps::SolverParams;
use overtop_runner::http::Client;
use overtop_runner::spec::RunSpec;

mod convergence;
mod findings;
mod report;
mod study;

use convergence::ladder;
pub use convergence::richardson;
use findings::replicate;
use report::{report, snapshots, write_outputs};
pub use study::eurotop_q;
use study::{Figure, Point, base_spec, figures, grid, point};

/// How to reproduce.
#[derive(Debug, Clone)]
pub struct ReproduceOptions {
    /// A running server; none: an embedded one with local workers.
    pub server: Option<String>,
    /// Bearer token (submit role) for `server`.
    pub token: Option<String>,
    /// Output folder.
    pub out: PathBuf,
    /// Database of the embedded server (default `<out>/reproduce.db`, so a rerun resumes).
    pub database: Option<PathBuf>,
    /// Particle spacing l0 (m) of the report's runs.
    pub spacing: f64,
    /// Coarser spacings (m) run beside it for the convergence table (each from the cache when
    /// run before); empty: l0 = 0.02 m when `spacing` is another.
    pub ladder: Vec<f64>,
    /// Simulated time (s), when `waves` is 0.
    pub end_time: f64,
    /// Wave periods measured one by one at every point (`measurement.waves`; the end time then
    /// follows from them and the paddle absorbs); 0: the study's single window of `end_time`.
    pub waves: u32,
    /// The reduced set (fewer points, l0 = 0.04 m) for CI.
    pub quick: bool,
    /// Only these figures (`fig3`, …); empty: all.
    pub only: Vec<String>,
    /// Local worker slots of the embedded server (default: one per core).
    pub slots: Option<usize>,
    /// Runs of every point (`"replicates"` of the sweeps): 1, or N to decide each finding on
    /// every replicate set.
    pub replicates: u32,
    /// Print progress on stderr.
    pub progress: bool,
    /// A RunSpec fragment merged into every run's spec (`{}`: none), to reproduce the study with
    /// another scheme, e.g. `{"flume": {"paddle_foot": false}}` or
    /// `{"solver": {"numerics": {"pressure_gradient": "minimum"}}}`.
    pub spec: Value,
}

impl ReproduceOptions {
    /// What each run measures, for titles: `8 s` or `10 waves`.
    fn window(&self) -> String {
        if self.waves > 0 {
            format!("{} waves", self.waves)
        } else {
            format!("{} s", self.end_time)
        }
    }
}

async fn request(client: &Client, method: &str, path: &str, body: Option<&Value>) -> Result<Value> {
    let r = client
        .request(method, path, body, Some(Duration::from_secs(60)))
        .await?;
    if !(200..300).contains(&r.status) {
        bail!("{method} {path}: {} {}", r.status, r.error_message());
    }
    Ok(r.json()?)
}

/// Runs the reproduction and writes the output folder; returns the report's text.
pub async fn run(o: ReproduceOptions) -> Result<String> {
    let o = if o.quick {
        ReproduceOptions {
            spacing: if o.spacing == 0.02 { 0.04 } else { o.spacing },
            ..o
        }
    } else {
        o
    };
    let most = overtop_runner::sweep::MAX_REPLICATES;
    anyhow::ensure!(
        (1..=most).contains(&o.replicates),
        "--replicates must be in [1, {most}], got {}",
        o.replicates
    );
    std::fs::create_dir_all(&o.out).with_context(|| format!("creating {}", o.out.display()))?;
    let started = Instant::now();
    let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
    let mut embedded = None;
    let base_url = match &o.server {
        Some(url) => url.clone(),
        None => {
            let mut config = crate::config::Config::default();
            config.server.bind = "127.0.0.1:0".into();
            config.server.database = o
                .database
                .clone()
                .unwrap_or_else(|| o.out.join("reproduce.db"));
            // The embedded server's slots are the only workers: with none, no run would finish.
            anyhow::ensure!(
                o.slots != Some(0),
                "--slots must be at least 1 with the embedded server (0 only with --server URL, \
                 whose workers run the jobs)"
            );
            config.server.local_slots = o.slots;
            config.validate()?;
            let (addr_tx, addr_rx) = tokio::sync::oneshot::channel();
            embedded = Some(tokio::spawn(crate::serve::serve(
                config,
                stop_rx,
                move |a| {
                    let _ = addr_tx.send(a);
                },
            )));
            format!(
                "http://{}",
                addr_rx.await.context("the embedded server did not start")?
            )
        }
    };
    let client = Client::new(&base_url, o.token.clone())?;
    let figs: Vec<Figure> = figures(o.quick)
        .into_iter()
        .filter(|f| o.only.is_empty() || o.only.iter().any(|x| x == f.id))
        .collect();
    if figs.is_empty() {
        bail!("--figures names none of fig3, fig5, fig7, fig9, fig10, fig12");
    }
    // The coarser levels of the convergence table run too (from the cache when run before): by
    // default the study's resolution, at another spacing than it.
    let levels: Vec<ReproduceOptions> = ladder(&o)?
        .into_iter()
        .map(|spacing| ReproduceOptions {
            spacing,
            ..o.clone()
        })
        .collect();
    let (sweeps, mut hits) = submit_sweeps(&client, &figs, &o).await?;
    let mut level_sweeps = Vec::new();
    for level in &levels {
        let (ids, h) = submit_sweeps(&client, &figs, level).await?;
        level_sweeps.push(ids);
        hits += h;
    }
    let per_set: u64 = figs
        .iter()
        .map(|f| (f.cases.len() * f.toe_depths.len()) as u64)
        .sum::<u64>()
        * u64::from(o.replicates);
    let total = per_set * (1 + levels.len() as u64);
    let all_sweeps: Vec<i64> = sweeps
        .iter()
        .chain(level_sweeps.iter().flatten())
        .copied()
        .collect();
    if o.progress {
        eprintln!(
            "overtop reproduce: {total} runs in {} sweeps on {base_url} ({hits} from the cache)",
            sweeps.len()
        );
    }
    let mut shown = u64::MAX;
    loop {
        let mut done = 0;
        let mut failed = 0;
        for id in &all_sweeps {
            let s = request(&client, "GET", &format!("/api/v1/sweeps/{id}"), None).await?;
            let c = &s["sweep"]["counts"];
            done += c["succeeded"].as_u64().unwrap_or(0)
                + c["failed"].as_u64().unwrap_or(0)
                + c["cancelled"].as_u64().unwrap_or(0);
            failed += c["failed"].as_u64().unwrap_or(0);
        }
        if o.progress && done != shown {
            shown = done;
            let elapsed = started.elapsed().as_secs_f64();
            // The remaining time, from the runs finished here (not those from the cache).
            let eta = if done >= total {
                String::new()
            } else if done > hits {
                let eta = elapsed / (done - hits) as f64 * (total - done) as f64;
                format!(", ETA {eta:.0} s")
            } else {
                ", ETA unknown".to_string()
            };
            if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
                eprint!(
                    "\r  {done}/{total} runs finished ({failed} failed), {elapsed:.0} s{eta}   "
                );
            } else {
                eprintln!("  {done}/{total} runs finished ({failed} failed), {elapsed:.0} s{eta}");
            }
        }
        if done >= total {
            break;
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    if o.progress {
        eprintln!();
    }
    let data = fetch_points(&client, &figs, &sweeps, &o).await?;
    let mut level_data = Vec::new();
    for (ids, level) in level_sweeps.iter().zip(&levels) {
        level_data.push(replicate(
            &fetch_points(&client, &figs, ids, level).await?,
            0,
        ));
    }
    let wall = started.elapsed().as_secs_f64();
    write_outputs(&o, &data)?;
    // The snapshots and the convergence table are of the plain runs (replicate 0).
    let plain = replicate(&data, 0);
    snapshots(&o, &plain).await?;
    let mut report = report(&o, &data, wall, hits, total, &base_url);
    if !level_data.is_empty() {
        let spacings: Vec<f64> = levels
            .iter()
            .map(|l| l.spacing)
            .chain([o.spacing])
            .collect();
        let sets: Vec<&[(Figure, Vec<Point>)]> = level_data
            .iter()
            .map(Vec::as_slice)
            .chain([plain.as_slice()])
            .collect();
        report.push_str(&convergence::convergence(&o, &spacings, &sets)?);
    }
    std::fs::write(o.out.join("REPORT.md"), &report)?;
    let _ = stop_tx.send(true);
    if let Some(h) = embedded {
        let _ = tokio::time::timeout(Duration::from_secs(15), h).await;
    }
    Ok(report)
}

/// Submits one sweep per figure (cache on); returns the sweep ids and the cache hits.
async fn submit_sweeps(
    client: &Client,
    figs: &[Figure],
    o: &ReproduceOptions,
) -> Result<(Vec<i64>, u64)> {
    let (mut ids, mut hits) = (Vec::new(), 0);
    for f in figs {
        let window = if o.waves > 0 {
            format!("waves={}", o.waves)
        } else {
            format!("T={}", o.end_time)
        };
        let name = if o.replicates > 1 {
            format!("{} l0={} {window} x{}", f.id, o.spacing, o.replicates)
        } else {
            format!("{} l0={} {window}", f.id, o.spacing)
        };
        let body = json!({"name": name, "base": base_spec(f, o), "grid": grid(f), "cache": true,
            "replicates": o.replicates});
        let v = request(client, "POST", "/api/v1/sweeps", Some(&body)).await?;
        hits += v["cache_hits"].as_u64().unwrap_or(0);
        ids.push(v["sweep"]["id"].as_i64().context("sweep id")?);
    }
    Ok((ids, hits))
}

/// The points of each figure's sweep.
async fn fetch_points(
    client: &Client,
    figs: &[Figure],
    sweeps: &[i64],
    o: &ReproduceOptions,
) -> Result<Vec<(Figure, Vec<Point>)>> {
    let mut data = Vec::new();
    for (f, id) in figs.iter().zip(sweeps) {
        let v = request(client, "GET", &format!("/api/v1/sweeps/{id}/results"), None).await?;
        let rows = v["results"].as_array().cloned().unwrap_or_default();
        // g as the figure's runs had it (the solver's default unless --spec-json changes it).
        let g = RunSpec::from_value(base_spec(f, o)).map_or(SolverParams::default().gravity, |s| {
            s.case.solver.params.gravity
        });
        data.push((f.clone(), rows.iter().map(|r| point(f, r, g)).collect()));
    }
    Ok(data)
}

/// The `overtop reproduce` command line that writes this report again: every option that shaped
/// it (spacings, figures, end time, waves, replicates), none that only says where it ran.
fn regenerate_command(o: &ReproduceOptions) -> String {
    let mut cmd = format!("overtop reproduce --out {}", o.out.display());
    if o.quick {
        cmd.push_str(" --quick");
    }
    let default_spacing = if o.quick { 0.04 } else { 0.02 };
    if !o.ladder.is_empty() || o.spacing != default_spacing {
        let mut levels: Vec<f64> = o.ladder.iter().copied().chain([o.spacing]).collect();
        levels.sort_by(|a, b| b.total_cmp(a));
        let list: Vec<String> = levels.iter().map(|l| format!("{l}")).collect();
        cmd.push_str(&format!(" --spacing {}", list.join(",")));
    }
    if !o.only.is_empty() {
        cmd.push_str(&format!(" --figures {}", o.only.join(",")));
    }
    if o.waves > 0 {
        cmd.push_str(&format!(" --waves {}", o.waves));
    } else if o.end_time != 8.0 {
        cmd.push_str(&format!(" --end-time {}", o.end_time));
    }
    if o.replicates > 1 {
        cmd.push_str(&format!(" --replicates {}", o.replicates));
    }
    if o.spec.as_object().is_some_and(|m| !m.is_empty()) {
        cmd.push_str(&format!(" --spec-json '{}'", o.spec));
    }
    cmd
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_regenerate_line_carries_every_option_that_shaped_the_report() {
        let mut o = ReproduceOptions {
            server: None,
            token: None,
            out: "docs/reproduction/l0_0.01".into(),
            database: None,
            spacing: 0.01,
            ladder: vec![0.02],
            end_time: 8.0,
            waves: 0,
            quick: false,
            only: vec!["fig7".into(), "fig10".into()],
            slots: Some(2),
            replicates: 1,
            progress: false,
            spec: json!({}),
        };
        assert_eq!(
            regenerate_command(&o),
            "overtop reproduce --out docs/reproduction/l0_0.01 --spacing 0.02,0.01 --figures fig7,fig10"
        );
        o.ladder.clear();
        o.spacing = 0.02;
        o.only.clear();
        o.waves = 10;
        o.replicates = 3;
        assert_eq!(
            regenerate_command(&o),
            "overtop reproduce --out docs/reproduction/l0_0.01 --waves 10 --replicates 3"
        );
        o.spec = json!({"flume": {"paddle_foot": false}});
        assert!(
            regenerate_command(&o).ends_with(" --spec-json '{\"flume\":{\"paddle_foot\":false}}'"),
            "{}",
            regenerate_command(&o)
        );
    }

    /// `--spec-json` reaches every run: merged key by key into the figure's spec, replacing
    /// only what it names.
    #[test]
    fn a_spec_fragment_is_merged_into_every_runs_spec() {
        let mut o = ReproduceOptions {
            server: None,
            token: None,
            out: "r".into(),
            database: None,
            spacing: 0.02,
            ladder: vec![],
            end_time: 8.0,
            waves: 0,
            quick: false,
            only: vec![],
            slots: None,
            replicates: 1,
            progress: false,
            spec: json!({"flume": {"paddle_foot": false}, "solver": {"particle_spacing": 0.03}}),
        };
        for f in figures(false) {
            let spec = base_spec(&f, &o);
            assert_eq!(spec["flume"]["paddle_foot"], false);
            assert_eq!(spec["solver"]["particle_spacing"], 0.03);
            assert_eq!(spec["solver"]["end_time"], 8.0, "the rest kept");
            assert_eq!(spec["breakwater"]["kind"], f.kind);
            overtop_runner::spec::RunSpec::from_value(spec).expect("a RunSpec");
        }
        o.spec = json!({});
        let f = &figures(false)[0];
        assert!(base_spec(f, &o).get("flume").is_none());
    }
}
