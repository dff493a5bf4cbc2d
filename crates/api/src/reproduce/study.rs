//! The reference study's figures: what each sweeps, the spec of its runs, one run's numbers
//! as a point, and EurOtop's formula beside them.

use serde_json::{Value, json};

use overtop_mps::flume::FlumeResult;

use super::ReproduceOptions;

/// One figure of the study.
#[derive(Debug, Clone)]
pub(super) struct Figure {
    pub(super) id: &'static str,
    pub(super) title: &'static str,
    pub(super) kind: &'static str,
    pub(super) slope_length: f64,
    pub(super) crest_height: f64,
    /// Wave cases (figures 3, 5) or toe depths (7–12).
    pub(super) cases: Vec<u8>,
    pub(super) toe_depths: Vec<f64>,
    /// x axis: `H/L` or `tanθ`.
    pub(super) by_steepness: bool,
}

pub(super) fn figures(quick: bool) -> Vec<Figure> {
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
pub(super) struct Point {
    /// `solver.replicate` of the run (0 without replicates).
    pub(super) replicate: u32,
    pub(super) case: u8,
    pub(super) toe_depth: f64,
    pub(super) state: String,
    pub(super) b: f64,
    pub(super) d: f64,
    pub(super) q: f64,
    pub(super) q_hl: f64,
    pub(super) quantum: f64,
    pub(super) h: f64,
    pub(super) l: f64,
    pub(super) c: f64,
    /// Whether H and C were measured (false: the theory's values, as the result says).
    pub(super) h_measured: bool,
    pub(super) c_measured: bool,
    pub(super) steepness: f64,
    pub(super) tan_theta: f64,
    pub(super) wall: f64,
    pub(super) eurotop_q_hl: f64,
    pub(super) first_entry: Option<f64>,
    /// The run's simulated time (s).
    pub(super) end_time: f64,
    /// The 95 % interval of Q/HL over the measured waves (runs that measure waves).
    pub(super) q_hl_ci: Option<[f64; 2]>,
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

pub(super) fn base_spec(f: &Figure, o: &ReproduceOptions) -> Value {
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

pub(super) fn grid(f: &Figure) -> Value {
    if f.by_steepness {
        json!({"wave.case": f.cases})
    } else {
        json!({"breakwater.toe_depth": f.toe_depths})
    }
}

/// One row of a sweep's results as a point of its figure. The result is read as the
/// [`FlumeResult`] the API checked it against when it was stored; a job without one (failed,
/// cancelled) gives NaNs, which the report shows as missing.
pub(super) fn point(f: &Figure, r: &Value, g: f64) -> Point {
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

pub(super) fn x_of(f: &Figure, p: &Point) -> f64 {
    if f.by_steepness {
        p.steepness
    } else {
        p.tan_theta
    }
}
