//! `overtop reproduce`: the reference study's figures as sweeps through the service (an embedded
//! server with local workers by default, or `--server URL`), then CSV files, plots, snapshots and
//! `REPORT.md` with the six findings decided by the numbers (DESIGN §3.3).

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use serde_json::{Value, json};

use crate::plot::{Plot, Series};
use overtop_mps::SolverParams;
use overtop_mps::flume::FlumeResult;
use overtop_runner::http::Client;
use overtop_runner::spec::RunSpec;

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

/// One figure of the study.
#[derive(Debug, Clone)]
struct Figure {
    id: &'static str,
    title: &'static str,
    kind: &'static str,
    slope_length: f64,
    crest_height: f64,
    /// Wave cases (figures 3, 5) or toe depths (7–12).
    cases: Vec<u8>,
    toe_depths: Vec<f64>,
    /// x axis: `H/L` or `tanθ`.
    by_steepness: bool,
}

fn figures(quick: bool) -> Vec<Figure> {
    let all_cases: Vec<u8> = if quick { vec![3, 8] } else { (1..=8).collect() };
    let toes = |q: &[f64]| -> Vec<f64> {
        if quick {
            q.to_vec()
        } else {
            vec![0.0, 0.05, 0.10, 0.15, 0.20]
        }
    };
    vec![
        Figure {
            id: "fig3",
            title: "Fig. 3: reflective, l = 0.60 m, h' = 0, hc = 0.04 m",
            kind: "reflective",
            slope_length: 0.6,
            crest_height: 0.04,
            cases: all_cases.clone(),
            toe_depths: vec![0.0],
            by_steepness: true,
        },
        Figure {
            id: "fig5",
            title: "Fig. 5: reflective, l = 0.20 m, h' = 0, hc = 0.04 m",
            kind: "reflective",
            slope_length: 0.2,
            crest_height: 0.04,
            cases: all_cases,
            toe_depths: vec![0.0],
            by_steepness: true,
        },
        Figure {
            id: "fig7",
            title: "Fig. 7: reflective, l = 0.60 m, hc = 0.04 m, case 8",
            kind: "reflective",
            slope_length: 0.6,
            crest_height: 0.04,
            cases: vec![8],
            toe_depths: toes(&[0.0, 0.1, 0.2]),
            by_steepness: false,
        },
        Figure {
            id: "fig9",
            title: "Fig. 9: reflective, l = 0.60 m, hc = 0.08 m, case 8",
            kind: "reflective",
            slope_length: 0.6,
            crest_height: 0.08,
            cases: vec![8],
            toe_depths: toes(&[0.0, 0.2]),
            by_steepness: false,
        },
        Figure {
            id: "fig10",
            title: "Fig. 10: transmissive, l = 0.60 m, hc = 0.04 m, case 8",
            kind: "transmissive",
            slope_length: 0.6,
            crest_height: 0.04,
            cases: vec![8],
            toe_depths: toes(&[0.0, 0.1, 0.15, 0.2]),
            by_steepness: false,
        },
        Figure {
            id: "fig12",
            title: "Fig. 12: transmissive, l = 0.60 m, hc = 0.08 m, case 8",
            kind: "transmissive",
            slope_length: 0.6,
            crest_height: 0.08,
            cases: vec![8],
            toe_depths: toes(&[0.0, 0.2]),
            by_steepness: false,
        },
    ]
}

/// One run's numbers.
#[derive(Debug, Clone)]
struct Point {
    /// `solver.replicate` of the run (0 without replicates).
    replicate: u32,
    case: u8,
    toe_depth: f64,
    state: String,
    b: f64,
    d: f64,
    q: f64,
    q_hl: f64,
    quantum: f64,
    h: f64,
    l: f64,
    c: f64,
    /// Whether H and C were measured (false: the theory's values, as the result says).
    h_measured: bool,
    c_measured: bool,
    steepness: f64,
    tan_theta: f64,
    wall: f64,
    eurotop_q_hl: f64,
    first_entry: Option<f64>,
    /// The run's simulated time (s).
    end_time: f64,
    /// The 95 % interval of Q/HL over the measured waves (runs that measure waves).
    q_hl_ci: Option<[f64; 2]>,
}

/// EurOtop (2018) mean overtopping discharge for smooth slopes, eqs. 5.10 with the maximum 5.11
/// (all γ = 1), for regular waves of height H (m) and period T (s), freeboard Rc (m), slope
/// tanα: q in m²/s.
pub fn eurotop_q(h: f64, t: f64, rc: f64, tan_alpha: f64, g: f64) -> f64 {
    let l0 = g * t * t / (2.0 * std::f64::consts::PI);
    let xi = tan_alpha / (h / l0).sqrt();
    let scale = (g * h * h * h).sqrt();
    let breaking = 0.023 / tan_alpha.sqrt() * xi * (-(2.7 * rc / (xi * h)).powf(1.3)).exp();
    let maximum = 0.09 * (-(1.5 * rc / h).powf(1.3)).exp();
    scale * breaking.min(maximum)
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

fn base_spec(f: &Figure, o: &ReproduceOptions) -> Value {
    let mut spec = json!({
        "wave": {"case": f.cases[0]},
        "breakwater": {"kind": f.kind, "slope_length": f.slope_length, "toe_depth": f.toe_depths[0], "crest_height": f.crest_height},
        "solver": {"particle_spacing": o.spacing, "end_time": o.end_time}
    });
    if o.waves > 0 {
        spec["solver"]
            .as_object_mut()
            .expect("an object")
            .remove("end_time");
        spec["measurement"] = json!({"waves": o.waves});
    }
    if f.kind == "transmissive" && o.spacing > 0.02 {
        // The plate must be at least two spacings thick (0.04 m at the study's l0).
        spec["breakwater"]["plate_thickness"] = json!(2.0 * o.spacing);
    }
    merge(&mut spec, &o.spec);
    spec
}

/// Merges `patch` into `spec`: objects key by key, anything else replaced.
fn merge(spec: &mut Value, patch: &Value) {
    match (spec, patch) {
        (Value::Object(s), Value::Object(p)) => {
            for (k, v) in p {
                merge(s.entry(k.clone()).or_insert(Value::Null), v);
            }
        }
        (s, p) => *s = p.clone(),
    }
}

fn grid(f: &Figure) -> Value {
    if f.by_steepness {
        json!({"wave.case": f.cases})
    } else {
        json!({"breakwater.toe_depth": f.toe_depths})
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
        report.push_str(&convergence(&o, &spacings, &sets)?);
    }
    std::fs::write(o.out.join("REPORT.md"), &report)?;
    let _ = stop_tx.send(true);
    if let Some(h) = embedded {
        let _ = tokio::time::timeout(Duration::from_secs(15), h).await;
    }
    Ok(report)
}

/// The points of replicate `k` of every figure.
fn replicate(data: &[(Figure, Vec<Point>)], k: u32) -> Vec<(Figure, Vec<Point>)> {
    data.iter()
        .map(|(f, points)| {
            let mine = points
                .iter()
                .filter(|p| p.replicate == k)
                .cloned()
                .collect();
            (f.clone(), mine)
        })
        .collect()
}

/// Each finding decided on every replicate set: `holds` when it holds in all, `does not hold`
/// when in none, `undecided` otherwise (with how many), and the first set's evidence.
fn decided(data: &[(Figure, Vec<Point>)], replicates: u32) -> Vec<(Finding, String)> {
    let sets: Vec<Vec<Finding>> = (0..replicates.max(1))
        .map(|k| findings(&replicate(data, k)))
        .collect();
    let mut first = sets[0].iter();
    (0..sets[0].len())
        .map(|i| {
            let votes: Vec<Verdict> = sets.iter().map(|s| s[i].verdict).collect();
            let count = |v: Verdict| votes.iter().filter(|&&x| x == v).count();
            let (yes, no, n) = (count(Verdict::Holds), count(Verdict::Fails), votes.len());
            let verdict = match (yes, no) {
                _ if count(Verdict::NotRun) > 0 => "not decided".to_string(),
                (y, _) if y == n => "holds".to_string(),
                (_, f) if f == n => "does not hold".to_string(),
                _ if n == 1 => "undecided (the intervals overlap)".to_string(),
                (y, _) => format!("undecided (holds in {y} of {n} replicate sets)"),
            };
            let f = first.next().expect("as many findings in every set");
            let finding = Finding {
                text: f.text,
                verdict: f.verdict,
                evidence: if votes.len() > 1 {
                    format!("replicate 0: {}", f.evidence)
                } else {
                    f.evidence.clone()
                },
            };
            (finding, verdict)
        })
        .collect()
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

/// One row of a sweep's results as a point of its figure. The result is read as the
/// [`FlumeResult`] the API checked it against when it was stored; a job without one (failed,
/// cancelled) gives NaNs, which the report shows as missing.
fn point(f: &Figure, r: &Value, g: f64) -> Point {
    let result: Option<FlumeResult> = serde_json::from_value(r["result"].clone()).ok();
    let case = r["parameters"]["wave.case"]
        .as_u64()
        .map_or(f.cases[0], |c| c as u8);
    let toe = r["parameters"]["breakwater.toe_depth"]
        .as_f64()
        .unwrap_or(f.toe_depths[0]);
    let tan_theta = (f.crest_height + toe) / f.slope_length;
    let nan = f64::NAN;
    let mut p = Point {
        replicate: r["parameters"]["solver.replicate"]
            .as_u64()
            .map_or(0, |k| k as u32),
        case,
        toe_depth: toe,
        state: r["state"].as_str().unwrap_or("?").to_string(),
        b: nan,
        d: nan,
        q: nan,
        q_hl: nan,
        quantum: nan,
        h: nan,
        l: nan,
        c: nan,
        h_measured: true,
        c_measured: true,
        steepness: nan,
        tan_theta,
        wall: nan,
        eurotop_q_hl: nan,
        first_entry: None,
        end_time: nan,
        q_hl_ci: None,
    };
    if let Some(res) = result {
        let (o, w) = (&res.overtopping, &res.waves);
        p.b = o.b as f64;
        p.d = o.d as f64;
        p.q = o.q;
        p.q_hl = o.q_over_hl;
        p.quantum = o.quantum_q_over_hl;
        (p.h, p.l, p.c) = (w.h, w.l, w.c);
        (p.h_measured, p.c_measured) = (w.h_measured, w.c_measured);
        p.steepness = w.steepness;
        p.wall = res.run.wall_seconds;
        p.end_time = res.run.end_time;
        p.eurotop_q_hl = eurotop_q(w.h, w.t, f.crest_height, tan_theta, g) * w.t / (w.h * w.l);
        p.first_entry = o.b_series.first().map(|e| e[0]);
        p.q_hl_ci = o
            .per_wave
            .as_ref()
            .and_then(|pw| pw.q_over_hl.as_ref())
            .and_then(|s| s.ci95);
    }
    p
}

fn x_of(f: &Figure, p: &Point) -> f64 {
    if f.by_steepness {
        p.steepness
    } else {
        p.tan_theta
    }
}

fn write_outputs(o: &ReproduceOptions, data: &[(Figure, Vec<Point>)]) -> Result<()> {
    for (f, points) in data {
        let replicated = o.replicates > 1;
        let mut csv = String::from(if replicated { "replicate," } else { "" });
        csv.push_str(
            "case,toe_depth_m,tan_theta,H_over_L,H_m,L_m,C_m_s,B,d,Q_m2_per_wave,Q_over_HL,quantum_Q_over_HL,EurOtop_Q_over_HL,wall_seconds,state",
        );
        csv.push_str(if o.waves > 0 {
            ",Q_over_HL_ci95_low,Q_over_HL_ci95_high\n"
        } else {
            "\n"
        });
        for p in points {
            if replicated {
                let _ = write!(csv, "{},", p.replicate);
            }
            let _ = write!(
                csv,
                "{},{},{:.4},{:.5},{:.5},{:.4},{:.4},{},{},{:.6e},{:.6e},{:.6e},{:.6e},{:.2},{}",
                p.case,
                p.toe_depth,
                p.tan_theta,
                p.steepness,
                p.h,
                p.l,
                p.c,
                p.b,
                p.d,
                p.q,
                p.q_hl,
                p.quantum,
                p.eurotop_q_hl,
                p.wall,
                p.state
            );
            match (o.waves > 0, p.q_hl_ci) {
                (true, Some([lo, hi])) => {
                    let _ = writeln!(csv, ",{lo:.6e},{hi:.6e}");
                }
                (true, None) => csv.push_str(",,\n"),
                _ => csv.push('\n'),
            }
        }
        std::fs::write(o.out.join(format!("{}.csv", f.id)), csv)?;
        let quantum = points
            .iter()
            .map(|p| p.quantum)
            .filter(|q| q.is_finite())
            .fold(0.0, f64::max);
        let pts: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| p.q_hl.is_finite())
            .map(|p| (x_of(f, p), p.q_hl))
            .collect();
        let bars: Vec<(f64, [f64; 2])> = points
            .iter()
            .filter(|p| p.q_hl.is_finite())
            .filter_map(|p| p.q_hl_ci.map(|ci| (x_of(f, p), ci)))
            .collect();
        let eu: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| p.eurotop_q_hl.is_finite())
            .map(|p| (x_of(f, p), p.eurotop_q_hl))
            .collect();
        let plot = Plot {
            title: format!("{} (l0 = {} m, {})", f.title, o.spacing, o.window()),
            x_label: if f.by_steepness {
                "wave steepness H/L (-)".into()
            } else {
                "front slope tanθ (-)".into()
            },
            y_label: "Q/(H·L) (-)".into(),
            series: vec![
                Series {
                    label: if bars.is_empty() {
                        "MPS (overtop)".into()
                    } else {
                        "MPS (overtop), 95 % interval over the waves".into()
                    },
                    points: pts,
                    colour: "#1f5fbf",
                    line: false,
                    bars,
                },
                Series {
                    label: "EurOtop 2018, smooth slope".into(),
                    points: eu,
                    colour: "#d04020",
                    line: true,
                    bars: Vec::new(),
                },
            ],
            band: Some((quantum, format!("one particle: l0²/(HL) ≤ {quantum:.2e}"))),
        };
        std::fs::write(o.out.join(format!("{}.svg", f.id)), plot.svg())?;
        let (w, h, rgb) = plot.raster();
        std::fs::write(
            o.out.join(format!("{}.png", f.id)),
            overtop_runner::artifacts::png(w, h, &rgb),
        )?;
    }
    Ok(())
}

/// Reruns, locally, the point with the largest B of figures 7 and 10 with a snapshot just after
/// water first entered the reservoir.
async fn snapshots(o: &ReproduceOptions, data: &[(Figure, Vec<Point>)]) -> Result<()> {
    let dir = o.out.join("snapshots");
    std::fs::create_dir_all(&dir)?;
    for id in ["fig7", "fig10"] {
        let Some((f, points)) = data.iter().find(|(f, _)| f.id == id) else {
            continue;
        };
        let Some(p) = points
            .iter()
            .filter(|p| p.b > 0.0)
            .max_by(|a, b| a.b.total_cmp(&b.b))
        else {
            continue;
        };
        let end = if o.waves > 0 { p.end_time } else { o.end_time };
        let t = (p.first_entry.unwrap_or(end) + 0.15).min(end);
        let mut spec = base_spec(f, o);
        spec["breakwater"]["toe_depth"] = json!(p.toe_depth);
        spec["outputs"] = json!({"snapshot_times": [t]});
        if o.waves > 0 {
            // The same run up to the snapshot: the measurement does not change the flow, so a
            // run that ends at the snapshot (absorbing like the measured one) is its first part.
            let map = spec.as_object_mut().expect("an object");
            map.remove("measurement");
            spec["wave"]["absorption"] = json!(true);
            spec["solver"]["end_time"] = json!(t);
        }
        let spec = overtop_runner::CheckedSpec::from_value(spec)?;
        let scratch =
            std::env::temp_dir().join(format!("overtop-reproduce-{}-{id}", std::process::id()));
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        let outcome = tokio::task::spawn_blocking(move || {
            overtop_runner::execute(&spec, threads, Some(&scratch), &mut |_| true)
                .map(|o| (o, scratch))
        })
        .await??;
        let (outcome, scratch) = outcome;
        for file in outcome.files.iter().filter(|f| f.starts_with("snapshots")) {
            let name = format!(
                "{}_{}_{}",
                f.kind,
                id,
                file.file_name().unwrap_or_default().to_string_lossy()
            );
            std::fs::copy(scratch.join(file), dir.join(name))?;
        }
        let _ = std::fs::remove_dir_all(&scratch);
    }
    Ok(())
}

/// The coarser spacings of the convergence table, coarsest first: the `ladder` given (each
/// coarser than `spacing`), or l0 = 0.02 m when `spacing` is another and none is given.
fn ladder(o: &ReproduceOptions) -> Result<Vec<f64>> {
    if o.quick {
        return Ok(Vec::new());
    }
    if o.ladder.is_empty() {
        return Ok(if (o.spacing - 0.02).abs() > 1e-12 {
            vec![0.02]
        } else {
            Vec::new()
        });
    }
    let mut levels = o.ladder.clone();
    levels.sort_by(|a, b| b.total_cmp(a));
    levels.dedup();
    let coarser = |l: f64| l.is_finite() && l > o.spacing * (1.0 + 1e-9);
    if let Some(bad) = levels.iter().find(|&&l| !coarser(l)) {
        bail!(
            "--spacing: every level must be coarser than the finest ({} m), got {bad}",
            o.spacing
        );
    }
    Ok(levels)
}

/// Observed order and Richardson extrapolation from three levels of a ladder with constant ratio
/// `ratio` = h₁/h₂ = h₂/h₃ (coarse to fine values `q`): p = ln((q₁ − q₂)/(q₂ − q₃)) / ln r and
/// q∞ = q₃ + (q₃ − q₂)/(r^p − 1). `None` when the differences change sign or vanish (no
/// monotone convergence to extrapolate).
pub fn richardson(q: [f64; 3], ratio: f64) -> Option<(f64, f64)> {
    let (d1, d2) = (q[0] - q[1], q[1] - q[2]);
    if d1 == 0.0 || d2 == 0.0 || d1.signum() != d2.signum() || ratio <= 1.0 {
        return None;
    }
    let order = (d1 / d2).ln() / ratio.ln();
    if !order.is_finite() || order <= 0.0 {
        return None;
    }
    Some((order, q[2] + (q[2] - q[1]) / (ratio.powf(order) - 1.0)))
}

/// The convergence table over the levels `spacings` (coarse to fine, the report's runs last) of
/// `sets`, and its CSV: Q/HL at every level, the last step's change, and with three levels or
/// more the observed order of the finest three, the Richardson-extrapolated value and whether
/// the finest run is within 20 % of it (with two levels, or where nothing can be extrapolated:
/// a last step above 20 % is not converged, one below it converged with two levels and
/// undecided with three).
fn convergence(
    o: &ReproduceOptions,
    spacings: &[f64],
    sets: &[&[(Figure, Vec<Point>)]],
) -> Result<String> {
    let names: Vec<String> = spacings.iter().map(|s| format!("{s}")).collect();
    let three = spacings.len() >= 3;
    let mut md = format!(
        "\n## Convergence over l0 = {} m\n\n| figure | case | h' (m) | tanθ |{} last change |{} converged within 20 % |\n|---|---|---|---|{}---|{}---|\n",
        names.join(", "),
        names
            .iter()
            .map(|n| format!(" Q/HL ({n}) |"))
            .collect::<String>(),
        if three {
            " order p | Q/HL extrapolated |"
        } else {
            ""
        },
        "---|".repeat(spacings.len()),
        if three { "---|---|" } else { "" },
    );
    let mut csv = String::from("figure,case,toe_depth_m,tan_theta");
    for n in &names {
        let _ = write!(csv, ",Q_over_HL_{n},B_{n}");
    }
    csv.push_str(",last_change,order,Q_over_HL_extrapolated,converged_20\n");
    let finest = sets[sets.len() - 1];
    for (k, (f, fp)) in finest.iter().enumerate() {
        for p in fp {
            let at: Vec<Option<&Point>> = sets
                .iter()
                .map(|set| {
                    set.get(k).and_then(|(_, ps)| {
                        ps.iter()
                            .find(|c| c.case == p.case && (c.toe_depth - p.toe_depth).abs() < 1e-12)
                    })
                })
                .collect();
            let Some(values) = at
                .iter()
                .map(|c| c.map(|c| c.q_hl))
                .collect::<Option<Vec<f64>>>()
            else {
                continue;
            };
            let n = values.len();
            let (prev, last) = (values[n - 2], values[n - 1]);
            let change = (prev > 0.0).then(|| last / prev - 1.0);
            let extrapolated = three
                .then(|| {
                    let r = spacings[n - 2] / spacings[n - 1];
                    richardson([values[n - 3], prev, last], r)
                })
                .flatten();
            // Without an extrapolation, a last step above 20 % is not converged either way.
            let converged = match (three, extrapolated, change) {
                (true, Some((_, q)), _) => Some(q != 0.0 && ((last - q) / q).abs() <= 0.2),
                (_, _, Some(c)) if c.abs() > 0.2 => Some(false),
                (false, _, c) => c.map(|c| c.abs() <= 0.2),
                (true, None, _) => None,
            };
            let (d1, d2) = if three {
                (values[n - 3] - prev, prev - last)
            } else {
                (0.0, 0.0)
            };
            let why = if d1 * d2 <= 0.0 {
                "not monotone"
            } else {
                "the steps grow"
            };
            let _ = writeln!(
                md,
                "| {} | {} | {} | {:.3} |{} {} |{} {} |",
                f.id,
                p.case,
                p.toe_depth,
                p.tan_theta,
                values
                    .iter()
                    .map(|v| format!(" {v:.4} |"))
                    .collect::<String>(),
                change.map_or("—".into(), |c| format!("{:+.0} %", 100.0 * c)),
                if three {
                    match extrapolated {
                        Some((order, q)) => format!(" {order:.2} | {q:.4} |"),
                        None => format!(" — | — ({why}) |"),
                    }
                } else {
                    String::new()
                },
                match converged {
                    Some(true) => "yes",
                    Some(false) => "no",
                    None => "undecided",
                }
            );
            let _ = write!(
                csv,
                "{},{},{},{:.4}",
                f.id, p.case, p.toe_depth, p.tan_theta
            );
            for c in at.iter().flatten() {
                let _ = write!(csv, ",{:.6e},{}", c.q_hl, c.b);
            }
            let _ = writeln!(
                csv,
                ",{},{},{},{}",
                change.map_or(String::new(), |c| format!("{c:.4}")),
                extrapolated.map_or(String::new(), |(p, _)| format!("{p:.4}")),
                extrapolated.map_or(String::new(), |(_, q)| format!("{q:.6e}")),
                converged.map_or(String::new(), |c| c.to_string())
            );
        }
    }
    std::fs::write(o.out.join("convergence.csv"), csv)?;
    Ok(md)
}

struct Finding {
    text: &'static str,
    verdict: Verdict,
    evidence: String,
}

/// A finding's outcome on one set of runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Verdict {
    Holds,
    Fails,
    /// The intervals overlap where the finding needs them apart.
    Undecided,
    /// Its figures were not run.
    NotRun,
}

impl From<bool> for Verdict {
    fn from(holds: bool) -> Self {
        if holds { Self::Holds } else { Self::Fails }
    }
}

impl From<Option<bool>> for Verdict {
    fn from(holds: Option<bool>) -> Self {
        holds.map_or(Self::Undecided, Self::from)
    }
}

fn by(data: &[(Figure, Vec<Point>)], id: &str) -> Vec<Point> {
    data.iter()
        .find(|(f, _)| f.id == id)
        .map(|(_, p)| p.clone())
        .unwrap_or_default()
}

fn list(points: &[Point], x: impl Fn(&Point) -> String) -> String {
    points
        .iter()
        .map(|p| format!("{} → {:.4}", x(p), p.q_hl))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Finding 1's "around H/L ≈ 0.02".
const STEEPNESS_AROUND_0_02: std::ops::RangeInclusive<f64> = 0.015..=0.03;

/// Finding 5's "up to tanθ ≈ 0.3": the points at or below it rise, those above level off.
const RISES_UP_TO: f64 = 0.32;

/// The points in order of their slope tanθ.
fn by_slope(points: &[Point]) -> Vec<Point> {
    let mut v = points.to_vec();
    v.sort_by(|a, b| a.tan_theta.total_cmp(&b.tan_theta));
    v
}

/// Q/HL of a point with its 95 % interval over the measured waves.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Band {
    lo: f64,
    mean: f64,
    hi: f64,
}

impl Band {
    fn of(p: &Point) -> Self {
        let [lo, hi] = p.q_hl_ci.unwrap_or([p.q_hl, p.q_hl]);
        Self {
            lo,
            mean: p.q_hl,
            hi,
        }
    }

    /// The sum of the points' values, or their mean with `mean`, with the half-widths of their
    /// intervals added in quadrature (the runs are independent experiments).
    fn total(points: &[Point], mean: bool) -> Self {
        let n = if mean {
            points.len().max(1) as f64
        } else {
            1.0
        };
        let (sum, squares) = points.iter().map(Self::of).fold((0.0, 0.0), |(s, q), b| {
            let half = 0.5 * (b.hi - b.lo);
            (s + b.mean, q + half * half)
        });
        let (centre, half) = (sum / n, squares.sqrt() / n);
        Self {
            lo: centre - half,
            mean: centre,
            hi: centre + half,
        }
    }

    /// self > other: wholly above it, wholly below, or overlapping (`None`).
    fn above(self, other: Self) -> Option<bool> {
        if self.lo > other.hi {
            Some(true)
        } else if self.hi < other.lo {
            Some(false)
        } else {
            None
        }
    }

    /// self ≥ other: its lower end at or above the other's upper end, or wholly below.
    fn at_least(self, other: Self) -> Option<bool> {
        if self.lo >= other.hi {
            Some(true)
        } else if self.hi < other.lo {
            Some(false)
        } else {
            None
        }
    }

    /// Water overtops: the interval above zero, or every measured wave dry ([0, 0]).
    fn overtops(self) -> Option<bool> {
        if self.lo > 0.0 {
            Some(true)
        } else if self.hi <= 0.0 {
            Some(false)
        } else {
            None
        }
    }

    fn show(self) -> String {
        format!("{:.4} [{:.4}, {:.4}]", self.mean, self.lo, self.hi)
    }
}

/// Three-valued "and": false when any is, true when all are, undecided otherwise.
fn all_of(values: impl IntoIterator<Item = Option<bool>>) -> Option<bool> {
    let mut out = Some(true);
    for v in values {
        match v {
            Some(false) => return Some(false),
            None => out = None,
            Some(true) => {}
        }
    }
    out
}

/// Three-valued "or".
fn any_of(values: impl IntoIterator<Item = Option<bool>>) -> Option<bool> {
    all_of(values.into_iter().map(|v| v.map(|b| !b))).map(|b| !b)
}

fn bands(points: &[Point], x: impl Fn(&Point) -> String) -> String {
    points
        .iter()
        .map(|p| format!("{} → {}", x(p), Band::of(p).show()))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The six findings decided from the points' 95 % intervals over their measured waves (figures
/// 3, 5, 7, 9, 10, 12 in that order). The rule: a > b holds when a's interval lies wholly above
/// b's, fails when wholly below, and is undecided when they overlap; a point overtops when its
/// interval's lower end is above zero and does not when every wave stayed dry; a sum or mean of
/// points has their intervals' half-widths added in quadrature (independent runs); a finding
/// holds when all its comparisons hold, fails when one fails, and is undecided otherwise.
fn interval_findings(figures: [&[Point]; 6]) -> Vec<(Verdict, String)> {
    let [f3, f5, f7, f9, f10, f12] = figures;
    let case = |ps: &[Point], c: u8| ps.iter().find(|p| p.case == c).map(Band::of);
    // Rising: no step wholly down, and the last wholly above the first.
    let grows = |ps: &[Point]| match (ps.first(), ps.last()) {
        (Some(first), Some(last)) if ps.len() >= 2 => all_of(
            ps.windows(2)
                .map(|w| Some(Band::of(&w[0]).above(Band::of(&w[1])) != Some(true)))
                .chain([Band::of(last).above(Band::of(first))]),
        ),
        _ => Some(false),
    };
    let band = STEEPNESS_AROUND_0_02;
    let one = all_of([
        all_of(
            f3.iter()
                .filter(|p| !band.contains(&p.steepness))
                .map(|p| Band::of(p).overtops().map(|o| !o)),
        ),
        any_of(
            f3.iter()
                .filter(|p| band.contains(&p.steepness))
                .map(|p| Band::of(p).overtops()),
        ),
    ]);
    let gentlest_overtopping = f3
        .iter()
        .filter(|p| Band::of(p).overtops() == Some(true))
        .map(|p| p.steepness)
        .fold(f64::INFINITY, f64::min);
    let two = all_of([
        any_of(
            f5.iter()
                .filter(|p| p.steepness < gentlest_overtopping)
                .map(|p| Band::of(p).overtops()),
        ),
        match (case(f5, 8), case(f3, 8)) {
            (Some(a), Some(b)) => a.above(b),
            _ => Some(false),
        },
    ]);
    let (s7, s10) = (by_slope(f7), by_slope(f10));
    let three = grows(&s7);
    let (sum7, sum9, sum10, sum12) = (
        Band::total(f7, false),
        Band::total(f9, false),
        Band::total(f10, false),
        Band::total(f12, false),
    );
    let four = all_of([sum7.above(sum9), sum10.above(sum12)]);
    let (up, rest): (Vec<Point>, Vec<Point>) = s10
        .iter()
        .cloned()
        .partition(|p| p.tan_theta <= RISES_UP_TO);
    let five = match up.last() {
        Some(top) if !rest.is_empty() => all_of([
            grows(&up),
            all_of(rest.iter().map(|p| {
                let (b, t) = (Band::of(p), Band::of(top));
                Some(b.above(t).is_none() && t.above(b).is_none())
            })),
        ]),
        _ => Some(false),
    };
    let (m7, m9, m10, m12) = (
        Band::total(f7, true),
        Band::total(f9, true),
        Band::total(f10, true),
        Band::total(f12, true),
    );
    let six = all_of([m7.above(m10), m9.at_least(m12)]);
    vec![
        (
            one.into(),
            format!(
                "l = 0.60 m, Q/HL [95 % interval] by case (H/L): {}",
                f3.iter()
                    .map(|p| format!(
                        "case {} ({:.4}) → {}",
                        p.case,
                        p.steepness,
                        Band::of(p).show()
                    ))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ),
        (
            two.into(),
            format!(
                "l = 0.20 m: {}; l = 0.60 m overtops from H/L {}",
                bands(f5, |p| format!("case {} ({:.4})", p.case, p.steepness)),
                if gentlest_overtopping.is_finite() {
                    format!("{gentlest_overtopping:.4}")
                } else {
                    "— (none)".into()
                }
            ),
        ),
        (
            three.into(),
            format!(
                "fig. 7 (tanθ → Q/HL [95 %]): {}",
                bands(&s7, |p| format!("{:.3}", p.tan_theta))
            ),
        ),
        (
            four.into(),
            format!(
                "Σ Q/HL over h': reflective {} (hc 0.04) vs {} (0.08); transmissive {} vs {}",
                sum7.show(),
                sum9.show(),
                sum10.show(),
                sum12.show()
            ),
        ),
        (
            five.into(),
            format!(
                "fig. 10 (tanθ → Q/HL [95 %]): {} (levelling = the intervals beyond {RISES_UP_TO} overlap the last one below)",
                bands(&s10, |p| format!("{:.3}", p.tan_theta))
            ),
        ),
        (
            six.into(),
            format!(
                "mean Q/HL over h': hc 0.04: reflective {} vs transmissive {}; hc 0.08: {} vs {}",
                m7.show(),
                m10.show(),
                m9.show(),
                m12.show()
            ),
        ),
    ]
}

fn findings(data: &[(Figure, Vec<Point>)]) -> Vec<Finding> {
    let (f3, f5, f7, f9, f10, f12) = (
        by(data, "fig3"),
        by(data, "fig5"),
        by(data, "fig7"),
        by(data, "fig9"),
        by(data, "fig10"),
        by(data, "fig12"),
    );
    let over = |ps: &[Point]| {
        ps.iter()
            .filter(|p| p.q_hl > 0.0)
            .cloned()
            .collect::<Vec<_>>()
    };
    let case = |ps: &[Point], c: u8| ps.iter().find(|p| p.case == c).map_or(0.0, |p| p.q_hl);
    let sum = |ps: &[Point]| {
        ps.iter()
            .map(|p| p.q_hl)
            .filter(|v| v.is_finite())
            .fold(0.0, |a, b| a + b)
    };
    let quantum = |ps: &[Point]| {
        ps.iter()
            .map(|p| p.quantum)
            .filter(|q| q.is_finite())
            .fold(0.0, f64::max)
    };
    // 1. Only around H/L ≈ 0.02 with l = 0.6.
    let o3 = over(&f3);
    let f1 = Finding {
        text: "With l = 0.60 m (tanθ = 0.067) overtopping appears only around H/L ≈ 0.02 (case 8).",
        verdict: (!o3.is_empty()
            && o3
                .iter()
                .all(|p| STEEPNESS_AROUND_0_02.contains(&p.steepness)))
        .into(),
        evidence: format!(
            "l = 0.60 m, Q/HL by case (H/L): {}; one particle ≈ {:.4}",
            f3.iter()
                .map(|p| format!("case {} ({:.4}) → {:.4}", p.case, p.steepness, p.q_hl))
                .collect::<Vec<_>>()
                .join(", "),
            quantum(&f3)
        ),
    };
    // 2. l = 0.2: smaller steepness overtops too, and more.
    let o5 = over(&f5);
    let min_s = |ps: &[Point]| ps.iter().map(|p| p.steepness).fold(f64::INFINITY, f64::min);
    let show = |v: f64| {
        if v.is_finite() {
            format!("{v:.4}")
        } else {
            "—".into()
        }
    };
    let f2 = Finding {
        text: "With l = 0.20 m (tanθ = 0.2) waves of smaller steepness overtop too, and Q/HL is larger than with 0.60 m.",
        verdict: (o5.len() > o3.len() && min_s(&o5) < min_s(&o3) && case(&f5, 8) > case(&f3, 8))
            .into(),
        evidence: format!(
            "{} of {} cases overtop with l = 0.20 (smallest H/L {}) against {} of {} with l = 0.60 (smallest {}); case 8: Q/HL {:.4} vs {:.4}",
            o5.len(),
            f5.len(),
            show(min_s(&o5)),
            o3.len(),
            f3.len(),
            show(min_s(&o3)),
            case(&f5, 8),
            case(&f3, 8)
        ),
    };
    // 3. Reflective grows with tanθ up to 0.4.
    let s7 = by_slope(&f7);
    let q7 = quantum(&f7);
    let grows = |ps: &[Point], q: f64| {
        ps.len() >= 2
            && ps.windows(2).all(|w| w[1].q_hl >= w[0].q_hl - q)
            && ps.last().unwrap().q_hl > ps[0].q_hl
    };
    let f3f = Finding {
        text: "For the reflective type Q/HL grows with tanθ up to about 0.4.",
        verdict: grows(&s7, q7).into(),
        evidence: format!(
            "fig. 7 (tanθ → Q/HL): {} (one particle ≈ {q7:.4})",
            list(&s7, |p| format!("{:.3}", p.tan_theta))
        ),
    };
    // 4. Higher crest gives less, both types.
    let f4 = Finding {
        text: "A higher crest (hc = 0.08 m) gives less overtopping than hc = 0.04 m, for both types.",
        verdict: (sum(&f9) < sum(&f7) && sum(&f12) < sum(&f10)).into(),
        evidence: format!(
            "Σ Q/HL over h': reflective {:.4} (hc 0.04) vs {:.4} (0.08); transmissive {:.4} vs {:.4}",
            sum(&f7),
            sum(&f9),
            sum(&f10),
            sum(&f12)
        ),
    };
    // 5. Transmissive grows to 0.3, then levels off.
    let s10 = by_slope(&f10);
    let q10 = quantum(&f10);
    let (up, rest): (Vec<Point>, Vec<Point>) = s10
        .iter()
        .cloned()
        .partition(|p| p.tan_theta <= RISES_UP_TO);
    let level = up.last().is_some_and(|top| {
        rest.iter()
            .all(|p| (p.q_hl - top.q_hl).abs() <= q10.max(0.25 * top.q_hl))
    });
    let f5f = Finding {
        text: "For the transmissive type Q/HL grows up to tanθ ≈ 0.3 and then levels off.",
        verdict: (grows(&up, q10) && !rest.is_empty() && level).into(),
        evidence: format!(
            "fig. 10 (tanθ → Q/HL): {} (levelling = within max(one particle {q10:.4}, 25 %))",
            list(&s10, |p| format!("{:.3}", p.tan_theta))
        ),
    };
    // 6. Reflective > transmissive.
    let mean = |ps: &[Point]| sum(ps) / ps.len().max(1) as f64;
    let f6 = Finding {
        text: "The reflective type overtops more than the transmissive type.",
        verdict: (mean(&f7) > mean(&f10) && mean(&f9) >= mean(&f12)).into(),
        evidence: format!(
            "mean Q/HL over h': hc 0.04: reflective {:.4} vs transmissive {:.4}; hc 0.08: {:.4} vs {:.4}",
            mean(&f7),
            mean(&f10),
            mean(&f9),
            mean(&f12)
        ),
    };
    let mut out = vec![f1, f2, f3f, f4, f5f, f6];
    // Runs that measured waves are decided on their intervals instead.
    let measured = data
        .iter()
        .all(|(_, ps)| ps.iter().all(|p| p.q_hl_ci.is_some()));
    if measured && data.iter().any(|(_, ps)| !ps.is_empty()) {
        let decided = interval_findings([&f3, &f5, &f7, &f9, &f10, &f12]);
        for (f, (verdict, evidence)) in out.iter_mut().zip(decided) {
            f.verdict = verdict;
            f.evidence = evidence;
        }
    }
    let needs: [&[&[Point]]; 6] = [
        &[&f3],
        &[&f3, &f5],
        &[&f7],
        &[&f7, &f9, &f10, &f12],
        &[&f10],
        &[&f7, &f9, &f10, &f12],
    ];
    for (f, need) in out.iter_mut().zip(needs) {
        if need.iter().any(|ps| ps.is_empty()) {
            f.verdict = Verdict::NotRun;
            f.evidence = "not run: its figures were left out (`--figures`)".into();
        }
    }
    out
}

fn report(
    o: &ReproduceOptions,
    data: &[(Figure, Vec<Point>)],
    wall: f64,
    hits: u64,
    total: u64,
    url: &str,
) -> String {
    let mut s = String::new();
    let compute: f64 = data
        .iter()
        .flat_map(|(_, p)| p.iter().map(|p| p.wall))
        .filter(|w| w.is_finite())
        .sum();
    let _ = writeln!(
        s,
        "# Reproduction of the reference study{}\n",
        if o.quick { " (quick set)" } else { "" }
    );
    let _ = writeln!(
        s,
        "{} runs at l0 = {} m, {} each; solver `{}`.",
        total,
        o.spacing,
        if o.waves > 0 {
            format!(
                "{} wave periods measured one by one (after one skipped, the paddle absorbing)",
                o.waves
            )
        } else {
            format!("{} s simulated", o.end_time)
        },
        overtop_mps::SOLVER_VERSION
    );
    if o.spec.as_object().is_some_and(|m| !m.is_empty()) {
        let _ = writeln!(s, "Every run's spec has `{}` merged into it.", o.spec);
    }
    let _ = writeln!(
        s,
        "Wall time {:.0} s ({} runs from the cache); solver compute {:.0} s in all; through {}.\n",
        wall,
        hits,
        compute,
        if o.server.is_some() {
            url.to_string()
        } else {
            "an embedded server with local workers".into()
        }
    );
    if o.replicates > 1 {
        let _ = writeln!(
            s,
            "Every point ran {} times (`solver.replicate` 0 … {}: the fluid's initial positions moved by at most 10⁻⁶ l0, what round-off does). Each finding is decided on every replicate set alone; it **holds** or **does not hold** only when all sets agree, and is **undecided** otherwise.\n",
            o.replicates,
            o.replicates - 1
        );
    }
    if o.waves > 0 {
        let _ = writeln!(
            s,
            "Every run measured {} wave periods one by one after one skipped, the paddle absorbing what comes back (`measurement`, `wave.absorption`); each Q/HL is the mean over those waves with its 95 % interval (Student's t over the waves, which treats them as independent). The findings are decided from the intervals: a > b **holds** when a's interval lies wholly above b's, **does not hold** when wholly below, and is **undecided** when they overlap; a point overtops when its interval's lower end is above zero and does not when every measured wave stayed dry; a sum or mean of points (independent runs) has their intervals' half-widths added in quadrature; a finding holds when all its comparisons hold, does not when one fails, and is undecided otherwise.\n",
            o.waves
        );
    }
    let _ = writeln!(
        s,
        "## The six findings\n\n| # | finding | verdict | numbers |\n|---|---|---|---|"
    );
    for (k, (f, verdict)) in decided(data, o.replicates).iter().enumerate() {
        let _ = writeln!(
            s,
            "| {} | {} | **{}** | {} |",
            k + 1,
            f.text,
            verdict,
            f.evidence
        );
    }
    let _ = writeln!(s, "\n## Figures\n");
    for (f, points) in data {
        let _ = writeln!(
            s,
            "### {}\n\n![{}]({}.svg) — data: `{}.csv`\n",
            f.title, f.id, f.id, f.id
        );
        let replicated = o.replicates > 1;
        let _ = writeln!(
            s,
            "|{} case | h' (m) | tanθ | H/L | H (m) | L (m) | B | d | Q/HL{} | one particle | EurOtop Q/HL |\n|{}---|---|---|---|---|---|---|---|---|---|---|",
            if replicated { " replicate |" } else { "" },
            if o.waves > 0 { " [95 %]" } else { "" },
            if replicated { "---|" } else { "" }
        );
        for p in points {
            let _ = writeln!(
                s,
                "|{} {} | {} | {:.3} | {:.4} | {:.4}{} | {:.3}{} | {} | {} | {} | {:.4} | {:.4} |",
                if replicated {
                    format!(" {} |", p.replicate)
                } else {
                    String::new()
                },
                p.case,
                p.toe_depth,
                p.tan_theta,
                p.steepness,
                p.h,
                if p.h_measured { "" } else { " (theory)" },
                p.l,
                if p.c_measured { "" } else { " (theory)" },
                p.b,
                p.d,
                match p.q_hl_ci {
                    Some(_) => Band::of(p).show(),
                    None => format!("{:.4}", p.q_hl),
                },
                p.quantum,
                p.eurotop_q_hl
            );
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(s, "## How to read this\n");
    if o.waves > 0 {
        let _ = writeln!(
            s,
            "* Q = (B/d)(V/n_w) with d = {} measured wave periods and B the particles that entered the reservoir in them: the mean volume per wave; each wave's own B and volume are in the run's `overtopping.per_wave`, and the study's single window (B over the whole run, d the crests at the toe gauge) beside it in `overtopping.single_window`.",
            o.waves
        );
    } else {
        let _ = writeln!(
            s,
            "* Q = (B/d)(V/n_w) per wave; d counts the crests at the toe gauge (x_t − 0.1 m) over the whole run, so in {} s a T = 3 s wave gives d = 1–2: each point rests on one or two waves. Values within one particle (the grey band, l0²/(HL)) of each other are not distinguishable. `--waves 10` measures ten wave periods per point with a 95 % interval each and decides the findings from the intervals (about 35 minutes on two cores at l0 = 0.02 m).",
            o.end_time
        );
    }
    let _ = writeln!(
        s,
        "* H and L come from gauges at 1 m and 2 m, in the window before the structure's reflection returns (see `overtop_mps::flume`); with a one-period ramp and T = 3 s the measured wave is the first full crest after the ramp. \"(theory)\" marks a value the gauges could not measure (no full wave in the windows for H; for L, no crest that travelled from one gauge to the other at a plausible speed), replaced by the piston or linear theory's."
    );
    let _ = writeln!(
        s,
        "* EurOtop 2018 (eqs. 5.10/5.11, smooth slope, all γ = 1) is converted with Q = q T. It is a formula for irregular waves on plane slopes, outside its range for tanθ < 1/8 and for the composite (vertical toe + slope) fronts with h' > 0; it is drawn as orientation, not as a target."
    );
    let _ = writeln!(
        s,
        "* Snapshots of an overtopping moment for each type are in `snapshots/` (fluid coloured by pressure). Each snapshot carries its time, a length scale and the pressure colour bar; the PNG and SVG copies of each plot carry the same title, axes, tick labels, legend and one-particle band."
    );
    let _ = writeln!(s, "\nRegenerate: `{}`.", regenerate_command(o));
    s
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

    fn point(case: u8, tan_theta: f64, steepness: f64, q: f64, half: f64) -> Point {
        Point {
            replicate: 0,
            case,
            toe_depth: 0.0,
            state: "succeeded".into(),
            b: 0.0,
            d: 10.0,
            q: 0.0,
            q_hl: q,
            quantum: 0.0005,
            h: 0.1,
            l: 4.5,
            c: 1.5,
            h_measured: true,
            c_measured: true,
            steepness,
            tan_theta,
            wall: 1.0,
            eurotop_q_hl: 0.0,
            first_entry: None,
            end_time: 40.0,
            q_hl_ci: Some([q - half, q + half]),
        }
    }

    #[test]
    fn three_valued_logic() {
        assert_eq!(all_of([Some(true), Some(true)]), Some(true));
        assert_eq!(all_of([Some(true), None]), None);
        assert_eq!(all_of([None, Some(false)]), Some(false));
        assert_eq!(any_of([Some(false), None]), None);
        assert_eq!(any_of([None, Some(true)]), Some(true));
        assert_eq!(any_of([Some(false), Some(false)]), Some(false));
        let band = |lo, hi| Band {
            lo,
            mean: 0.5 * (lo + hi),
            hi,
        };
        assert_eq!(band(0.2, 0.3).above(band(0.0, 0.1)), Some(true));
        assert_eq!(band(0.0, 0.1).above(band(0.2, 0.3)), Some(false));
        assert_eq!(band(0.0, 0.25).above(band(0.2, 0.3)), None);
        assert_eq!(band(0.0, 0.0).at_least(band(0.0, 0.0)), Some(true));
        assert_eq!(band(0.0, 0.0).overtops(), Some(false));
        assert_eq!(band(-0.01, 0.02).overtops(), None);
        assert_eq!(band(0.001, 0.02).overtops(), Some(true));
    }

    #[test]
    fn findings_are_decided_from_the_intervals() {
        let dry = |case, steepness| point(case, 0.067, steepness, 0.0, 0.0);
        let f3 = vec![
            dry(1, 0.08),
            dry(3, 0.05),
            point(8, 0.067, 0.021, 0.01, 0.002),
        ];
        let f5 = vec![
            point(3, 0.2, 0.012, 0.004, 0.001),
            point(8, 0.2, 0.021, 0.03, 0.005),
        ];
        let rising = |qs: &[f64], half: f64| -> Vec<Point> {
            qs.iter()
                .enumerate()
                .map(|(k, &q)| point(8, 0.1 + 0.1 * k as f64, 0.021, q, half))
                .collect()
        };
        let f7 = rising(&[0.01, 0.02, 0.03, 0.04], 0.002);
        let f9 = rising(&[0.0, 0.005, 0.01, 0.015], 0.001);
        let f10 = rising(&[0.004, 0.008, 0.012, 0.012], 0.002);
        let f12 = rising(&[0.0, 0.0, 0.0, 0.0], 0.0);
        let verdicts = |f7: &[Point]| -> Vec<Verdict> {
            interval_findings([&f3, &f5, f7, &f9, &f10, &f12])
                .into_iter()
                .map(|(v, _)| v)
                .collect()
        };
        assert_eq!(verdicts(&f7), [Verdict::Holds; 6]);
        // Figure 7's top point within the noise of the one below: growth is undecided.
        let mut close = f7.clone();
        close[3] = point(8, 0.4, 0.021, 0.031, 0.004);
        close[0] = point(8, 0.1, 0.021, 0.01, 0.025);
        assert_eq!(verdicts(&close)[2], Verdict::Undecided);
        // Wholly falling from one point to the next: it does not hold.
        let mut falling = f7.clone();
        falling[2] = point(8, 0.3, 0.021, 0.001, 0.0005);
        assert_eq!(verdicts(&falling)[2], Verdict::Fails);
    }
}

#[cfg(test)]
mod convergence_tests {
    use super::richardson;

    #[test]
    fn richardson_recovers_the_order_and_the_limit() {
        // q(h) = 0.03 − 20 h² at h = 0.02, 0.01, 0.005: order 2, limit 0.03.
        let q = |h: f64| 0.03 - 20.0 * h * h;
        let (order, limit) = richardson([q(0.02), q(0.01), q(0.005)], 2.0).unwrap();
        assert!(
            (order - 2.0).abs() < 1e-9 && (limit - 0.03).abs() < 1e-12,
            "{order} {limit}"
        );
        // First order from above.
        let q = |h: f64| 0.01 + 0.5 * h;
        let (order, limit) = richardson([q(0.04), q(0.02), q(0.01)], 2.0).unwrap();
        assert!((order - 1.0).abs() < 1e-9 && (limit - 0.01).abs() < 1e-12);
        // Oscillating or stalled sequences have no order.
        assert_eq!(richardson([0.01, 0.02, 0.015], 2.0), None);
        assert_eq!(richardson([0.01, 0.01, 0.02], 2.0), None);
        // Diverging (growing steps): a negative order is refused too.
        assert_eq!(richardson([0.01, 0.011, 0.015], 2.0), None);
    }
}
