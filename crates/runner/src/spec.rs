//! The RunSpec (DESIGN §4): what a user submits for one experiment, and its hash.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use overtop_mps::MpsError;
use overtop_mps::flume::{
    BreakwaterSpec, FlumeCase, FlumeSpec, MeasurementSpec, SolverSpec, WaveSpec,
};

/// Most frames or snapshots one run may write.
pub const MAX_FRAMES: usize = 2000;

/// What a run writes besides its result and series.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSpec {
    /// Interval of the ParaView frames (s); 0 for none. Default 0.
    pub frame_interval: f64,
    /// Simulated times (s) of the PNG snapshots, coloured by pressure. Default none.
    pub snapshot_times: Vec<f64>,
}

impl Default for OutputSpec {
    fn default() -> Self {
        Self {
            frame_interval: 0.0,
            snapshot_times: Vec::new(),
        }
    }
}

/// One experiment: the flume case plus its outputs. Unknown fields are rejected everywhere.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct RunSpec {
    /// The wave: `{"case": 1–8}` or `{"amplitude": m, "period": s}`, plus `ramp_periods`.
    pub wave: WaveSpec,
    /// The breakwater: kind, slope_length, toe_depth, crest_height (m), …
    pub breakwater: BreakwaterSpec,
    /// The flume: length, depth, breakwater_x, wall_height (m).
    pub flume: FlumeSpec,
    /// end_time (s) and the solver settings (particle_spacing, …).
    pub solver: SolverSpec,
    /// Frames and snapshots.
    pub outputs: OutputSpec,
    /// Waves measured one by one: `waves`, `skip_waves`. Off by default (and then left out of the
    /// canonical JSON, so older specs keep their hash); when on and `solver.end_time` is not
    /// given, the end time follows from them ([`FlumeCase::measurement_end_time`]).
    #[serde(skip_serializing_if = "MeasurementSpec::is_default")]
    pub measurement: MeasurementSpec,
}

/// A spec that failed to parse or validate: the field (dotted path) and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct SpecError {
    /// Dotted field path, when known.
    pub field: Option<String>,
    /// Message naming the field and the bound.
    pub message: String,
}

/// A [`RunSpec`] that passed [`RunSpec::validate`] (issue 19, item 1): the only kind the queue
/// stores ([`crate::store::NewJob`]) and [`crate::execute`] runs. The edges make one — the CLI's
/// file and flags, the HTTP body, each point of a sweep's grid, the spec a worker's lease
/// carries — and everything below them trusts it without checking again.
/// It serialises as the spec it holds; it is never deserialised, only checked into being.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(transparent)]
pub struct CheckedSpec(RunSpec);

impl CheckedSpec {
    /// Parses and checks a spec's JSON.
    pub fn from_value(value: serde_json::Value) -> Result<Self, SpecError> {
        RunSpec::from_value(value)?.check()
    }

    /// The spec.
    pub fn spec(&self) -> &RunSpec {
        &self.0
    }

    /// The spec, to change it (and check it again).
    pub fn into_spec(self) -> RunSpec {
        self.0
    }
}

impl std::ops::Deref for CheckedSpec {
    type Target = RunSpec;

    fn deref(&self) -> &RunSpec {
        &self.0
    }
}

impl From<MpsError> for SpecError {
    fn from(e: MpsError) -> Self {
        let field = match &e {
            MpsError::InvalidParameter { name, .. } => Some(name.clone()),
            _ => None,
        };
        Self {
            field,
            message: e.to_string(),
        }
    }
}

impl RunSpec {
    /// Parses JSON text (unknown fields, wrong types and NaN-as-string are refused with the field).
    pub fn from_json(text: &str) -> Result<Self, SpecError> {
        let value: serde_json::Value = serde_json::from_str(text).map_err(|e| SpecError {
            field: None,
            message: format!("malformed JSON: {e}"),
        })?;
        Self::from_value(value)
    }

    /// Builds a spec from a JSON value. When it measures waves, it absorbs at the paddle unless
    /// `wave.absorption` is given, and without `solver.end_time` it lasts as long as its waves
    /// need.
    pub fn from_value(value: serde_json::Value) -> Result<Self, SpecError> {
        let end_time_given = value.pointer("/solver/end_time").is_some();
        let absorption_given = value.pointer("/wave/absorption").is_some();
        let solver = value.get("solver").cloned();
        let mut spec: Self =
            serde_path_to_error::deserialize(value).map_err(|e| parse_error(&e, solver))?;
        // A run over many waves absorbs at the paddle unless told not to (the standing wave
        // between paddle and structure would build up otherwise: `tests/absorption.rs`).
        if spec.measurement.is_on() && !absorption_given {
            spec.wave.absorption = true;
        }
        if spec.measurement.is_on() && !end_time_given {
            // An invalid wave leaves the default end time for `validate` to report the wave.
            if let Ok(end) = spec.case().measurement_end_time() {
                spec.solver.end_time = end;
            }
        }
        Ok(spec)
    }

    /// The flume part.
    pub fn case(&self) -> FlumeCase {
        FlumeCase {
            wave: self.wave.clone(),
            breakwater: self.breakwater.clone(),
            flume: self.flume.clone(),
            solver: self.solver.clone(),
            measurement: self.measurement,
        }
    }

    /// This spec, checked ([`RunSpec::validate`]).
    pub fn check(self) -> Result<CheckedSpec, SpecError> {
        self.validate()?;
        Ok(CheckedSpec(self))
    }

    /// Checks every field; the error names the field and its bound.
    pub fn validate(&self) -> Result<(), SpecError> {
        self.case().validate()?;
        let end = self.solver.end_time;
        let o = &self.outputs;
        let bad = |field: &str, message: String| SpecError {
            field: Some(field.to_string()),
            message: format!("invalid parameter `{field}`: {message}"),
        };
        if !o.frame_interval.is_finite() || o.frame_interval < 0.0 || o.frame_interval > end {
            return Err(bad(
                "outputs.frame_interval",
                format!(
                    "must be 0 (none) or in (0, end_time = {end}], got {}",
                    o.frame_interval
                ),
            ));
        }
        if o.frame_interval > 0.0 && end / o.frame_interval > MAX_FRAMES as f64 {
            return Err(bad(
                "outputs.frame_interval",
                format!(
                    "would write more than {MAX_FRAMES} frames; use at least {} s",
                    end / MAX_FRAMES as f64
                ),
            ));
        }
        if o.snapshot_times.len() > MAX_FRAMES {
            return Err(bad(
                "outputs.snapshot_times",
                format!("at most {MAX_FRAMES} snapshots"),
            ));
        }
        if let Some(t) = o
            .snapshot_times
            .iter()
            .find(|t| !t.is_finite() || **t < 0.0 || **t > end)
        {
            return Err(bad(
                "outputs.snapshot_times",
                format!("every time must be in [0, end_time = {end}] s, got {t}"),
            ));
        }
        Ok(())
    }

    /// A rough estimate of the run's work, as (particles, steps): the water of the flume at rest
    /// (depth × length / l0²) and its walls (bottom and end walls, ⌈re_max / l0⌉ + 1 layers), and
    /// `end_time` over the fixed Δt, or over the Courant rule's Δt for the shallow-water celerity
    /// √(g h) (at most `dt_max`). It is for refusing the absurd (a fixed Δt of 1e-7 s over 120 s),
    /// not for scheduling: a breaking wave takes smaller steps.
    pub fn estimated_work(&self) -> (f64, f64) {
        let p = &self.solver.params;
        let (l0, f) = (p.particle_spacing, &self.flume);
        let layers = (p.re_max() / l0).ceil() + 1.0;
        let particles =
            f.depth * f.length / (l0 * l0) + (f.length + 2.0 * f.wall_height) * layers / l0;
        let dt = p
            .dt_fixed
            .unwrap_or_else(|| (p.courant * l0 / (p.gravity * f.depth).sqrt()).min(p.dt_max));
        (particles, (self.solver.end_time / dt).ceil())
    }

    /// The spec with every default filled in, as canonical JSON (keys sorted, shortest floats).
    pub fn canonical_json(&self) -> String {
        serde_json::to_string(&serde_json::to_value(self).expect("a spec always serialises"))
            .expect("a value always serialises")
    }

    /// SHA-256 (hex) of the canonical spec and the solver's version: equal hashes give equal results.
    pub fn hash(&self) -> String {
        let mut h = Sha256::new();
        h.update(self.canonical_json().as_bytes());
        h.update(b"\n");
        h.update(overtop_mps::SOLVER_VERSION.as_bytes());
        h.finalize().iter().map(|b| format!("{b:02x}")).collect()
    }
}

/// The dotted path of the field a spec failed to parse at, and serde's message.
fn parse_error(
    e: &serde_path_to_error::Error<serde_json::Error>,
    solver: Option<serde_json::Value>,
) -> SpecError {
    let (mut path, mut message) = (e.path().to_string(), e.inner().to_string());
    if path == "solver" {
        // The solver section is split by hand (`SolverSpec`'s deserialiser), which loses the
        // path below it: parse its settings again to find it.
        if let Some(serde_json::Value::Object(mut map)) = solver {
            let end_time = map.remove("end_time");
            match serde_path_to_error::deserialize::<_, overtop_mps::SolverParams>(
                serde_json::Value::Object(map),
            ) {
                Err(inner) => {
                    let below = inner.path().to_string();
                    if below != "." {
                        path = format!("solver.{below}");
                    }
                    message = inner.inner().to_string();
                }
                Ok(_) if end_time.is_some() => path = "solver.end_time".to_string(),
                Ok(_) => {}
            }
        }
    }
    let unknown = message
        .strip_prefix("unknown field `")
        .and_then(|rest| rest.split('`').next())
        .map(str::to_string);
    let field = match (path.as_str(), unknown) {
        (".", unknown) => unknown,
        (path, Some(unknown)) if !path.ends_with(&unknown) => Some(format!("{path}.{unknown}")),
        (path, _) => Some(path.to_string()),
    };
    let at = field
        .as_deref()
        .map_or(String::new(), |f| format!(" at `{f}`"));
    SpecError {
        field,
        message: format!("invalid spec{at}: {message}"),
    }
}

/// Sets the field at a dotted `path` (e.g. `breakwater.toe_depth`) of a JSON object, creating the
/// sections on the way. Used by CLI flags and sweep grids.
pub fn set_path(
    root: &mut serde_json::Value,
    path: &str,
    value: serde_json::Value,
) -> Result<(), SpecError> {
    let invalid = |m: &str| SpecError {
        field: Some(path.to_string()),
        message: format!("invalid field path `{path}`: {m}"),
    };
    let parts: Vec<&str> = path.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) || parts.len() > 4 {
        return Err(invalid(
            "expected names separated by dots, like `wave.case`",
        ));
    }
    let mut node = root;
    for part in &parts[..parts.len() - 1] {
        let object = node
            .as_object_mut()
            .ok_or_else(|| invalid("a parent is not an object"))?;
        node = object
            .entry(part.to_string())
            .or_insert_with(|| serde_json::Value::Object(Default::default()));
    }
    node.as_object_mut()
        .ok_or_else(|| invalid("a parent is not an object"))?
        .insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    const MINIMAL: &str = r#"{"wave": {"case": 8},
        "breakwater": {"kind": "reflective", "slope_length": 0.6, "toe_depth": 0.05, "crest_height": 0.04},
        "solver": {"particle_spacing": 0.02, "end_time": 8.0}}"#;

    #[test]
    fn minimal_spec_validates_and_hashes_stably() {
        let spec = RunSpec::from_json(MINIMAL).unwrap();
        spec.validate().unwrap();
        // The same experiment written differently (defaults spelled out, keys reordered) has the same hash.
        let explicit = RunSpec::from_json(
            r#"{"solver": {"end_time": 8, "particle_spacing": 0.02, "courant": 0.2},
                "breakwater": {"crest_height": 0.04, "toe_depth": 0.05, "slope_length": 0.6},
                "wave": {"case": 8, "ramp_periods": 1}, "outputs": {}}"#,
        )
        .unwrap();
        assert_eq!(spec.hash(), explicit.hash());
        let mut other = spec.clone();
        other.breakwater.toe_depth = 0.1;
        assert_ne!(spec.hash(), other.hash());
        assert_eq!(spec.hash().len(), 64);
    }

    #[test]
    fn errors_name_the_field() {
        let err =
            RunSpec::from_json(r#"{"wave": {"case": 8}, "outputs": {"frames": 1}}"#).unwrap_err();
        assert_eq!(err.field.as_deref(), Some("outputs.frames"));
        let err = RunSpec::from_json(r#"{"wave": {"case": "8"}}"#).unwrap_err();
        assert!(err.message.contains("invalid type"), "{}", err.message);
        let err = RunSpec::from_json(r#"{"wave": {"amplitude": "NaN", "period": 2}}"#).unwrap_err();
        assert!(err.message.contains("invalid type"), "{}", err.message);
        let err = RunSpec::from_json("{").unwrap_err();
        assert!(err.message.contains("malformed JSON"));
        let mut spec = RunSpec::from_json(MINIMAL).unwrap();
        spec.outputs.snapshot_times = vec![9.0];
        assert_eq!(
            spec.validate().unwrap_err().field.as_deref(),
            Some("outputs.snapshot_times")
        );
        spec.outputs.snapshot_times.clear();
        spec.breakwater.crest_height = -0.02;
        assert_eq!(
            spec.validate().unwrap_err().field.as_deref(),
            Some("breakwater.crest_height")
        );
    }

    #[test]
    fn measured_waves_set_the_end_time_unless_it_is_given() {
        let plain = RunSpec::from_json(MINIMAL).unwrap();
        assert!(!plain.canonical_json().contains("measurement"));
        let measured = RunSpec::from_value(json!({
            "wave": {"case": 8}, "measurement": {"waves": 10}
        }))
        .unwrap();
        measured.validate().unwrap();
        // Case 8 (T = 3 s): its first crest at the toe by linear theory at 1 T + 4.9 m / 1.38 m/s
        // = 6.55 s, then the skipped wave, the ten measured periods and half a period.
        let expected = measured.case().first_crest_estimate().unwrap() + 11.5 * 3.0;
        assert!((measured.solver.end_time - expected).abs() < 1e-12);
        assert!(
            (measured.solver.end_time - 41.05).abs() < 0.01,
            "{}",
            measured.solver.end_time
        );
        assert!(
            measured
                .canonical_json()
                .contains(r#""measurement":{"skip_waves":1,"waves":10}"#)
        );
        // It absorbs at the paddle, and says so in its canonical form; unless told not to.
        assert!(
            measured.wave.absorption && measured.canonical_json().contains(r#""absorption":true"#)
        );
        assert!(!plain.wave.absorption && !plain.canonical_json().contains("absorption"));
        let reflecting = RunSpec::from_value(json!({
            "wave": {"case": 8, "absorption": false}, "measurement": {"waves": 10}
        }))
        .unwrap();
        assert!(!reflecting.wave.absorption);
        // The canonical spec parses back to itself: the end time is then given.
        let again = RunSpec::from_json(&measured.canonical_json()).unwrap();
        assert_eq!(again.hash(), measured.hash());
        // A given end time stays, and one too short for the waves is refused naming it.
        let short = RunSpec::from_value(json!({
            "wave": {"case": 8}, "measurement": {"waves": 10}, "solver": {"end_time": 20}
        }))
        .unwrap();
        assert_eq!(short.solver.end_time, 20.0);
        let err = short.validate().unwrap_err();
        assert_eq!(err.field.as_deref(), Some("solver.end_time"));
        assert!(err.message.contains("41.0"), "{}", err.message);
        // More waves than the longest run holds, and counts out of bounds, name their field.
        for (measurement, field, bound) in [
            (json!({"waves": 60}), "measurement.waves", "at most 36 fit"),
            (json!({"waves": 201}), "measurement.waves", "200"),
            (
                json!({"waves": 2, "skip_waves": 51}),
                "measurement.skip_waves",
                "50",
            ),
        ] {
            let spec =
                RunSpec::from_value(json!({"wave": {"case": 8}, "measurement": measurement}))
                    .unwrap();
            let err = spec.validate().unwrap_err();
            assert_eq!(err.field.as_deref(), Some(field), "{}", err.message);
            assert!(err.message.contains(bound), "{}", err.message);
        }
        let err = RunSpec::from_value(json!({"measurement": {"wave": 3}})).unwrap_err();
        assert_eq!(
            err.field.as_deref(),
            Some("measurement.wave"),
            "{}",
            err.message
        );
        let err = RunSpec::from_value(json!({"measurement": {"waves": -1}})).unwrap_err();
        assert_eq!(
            err.field.as_deref(),
            Some("measurement.waves"),
            "{}",
            err.message
        );
    }

    #[test]
    fn parse_errors_name_the_dotted_path() {
        for (spec, field) in [
            (json!({"colour": 1}), "colour"),
            (json!({"wave": {"case": 300}}), "wave.case"),
            (json!({"wave": {"case": "8"}}), "wave.case"),
            (json!({"wave": {"heigth": 1}}), "wave.heigth"),
            (json!({"wave": 8}), "wave"),
            (json!({"breakwater": {"kind": "porous"}}), "breakwater.kind"),
            (json!({"flume": {"length": [1]}}), "flume.length"),
            (
                json!({"solver": {"particle_spacing": "0.04"}}),
                "solver.particle_spacing",
            ),
            (json!({"solver": {"foo": 1}}), "solver.foo"),
            (json!({"solver": {"end_time": "8"}}), "solver.end_time"),
            (
                json!({"solver": {"numerics": {"shifting": "lots"}}}),
                "solver.numerics.shifting",
            ),
            (json!({"solver": {"replicate": -1}}), "solver.replicate"),
            (
                json!({"outputs": {"snapshot_times": [1, "2"]}}),
                "outputs.snapshot_times[1]",
            ),
            (
                json!({"measurement": {"skip_waves": 1.5}}),
                "measurement.skip_waves",
            ),
        ] {
            let err = RunSpec::from_value(spec.clone()).unwrap_err();
            assert_eq!(err.field.as_deref(), Some(field), "{spec}: {}", err.message);
            assert!(
                err.message.contains(&format!("`{field}`")),
                "{}",
                err.message
            );
        }
    }

    #[test]
    fn set_path_creates_sections() {
        let mut v = json!({"wave": {"case": 8}});
        set_path(&mut v, "breakwater.toe_depth", json!(0.1)).unwrap();
        set_path(&mut v, "wave.case", json!(3)).unwrap();
        assert_eq!(
            v,
            json!({"wave": {"case": 3}, "breakwater": {"toe_depth": 0.1}})
        );
        assert!(set_path(&mut v, "wave..case", json!(1)).is_err());
        assert!(set_path(&mut v, "wave.case.x", json!(1)).is_err());
    }
}
