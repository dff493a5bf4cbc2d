//! The RunSpec (DESIGN §4): what a user submits for one experiment, and its hash.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use overtop_mps::MpsError;
use overtop_mps::flume::{CheckedCase, FlumeCase};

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

/// One experiment: the solver's [`FlumeCase`] (wave, breakwater, flume, solver, measurement)
/// plus what the run writes (`outputs`), all in one JSON object, unknown fields rejected
/// everywhere. The case is the solver's own type, owned here rather than mirrored: its sections
/// are parsed, defaulted and checked by `overtop-mps` ([`FlumeCase::validate`]), and only
/// `outputs` is the runner's.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunSpec {
    /// The experiment, as the solver takes it.
    pub case: FlumeCase,
    /// Frames and snapshots.
    pub outputs: OutputSpec,
}

/// The key of the runner's own section in a spec's JSON object; every other key is the case's.
const OUTPUTS: &str = "outputs";

/// The case's sections, then `outputs`, in one object (flattening is fine this way round: only
/// deserialising it cannot deny unknown fields). How a spec serialises, checked or not.
#[derive(Serialize)]
struct Sections<'a> {
    #[serde(flatten)]
    case: &'a FlumeCase,
    outputs: &'a OutputSpec,
}

impl Serialize for RunSpec {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        Sections {
            case: &self.case,
            outputs: &self.outputs,
        }
        .serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for RunSpec {
    /// As [`RunSpec::from_value`], with its defaults that follow from the measurement.
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let value = serde_json::Value::deserialize(deserializer)?;
        Self::from_value(value).map_err(serde::de::Error::custom)
    }
}

impl schemars::JsonSchema for RunSpec {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "RunSpec".into()
    }

    /// The case's schema (which admits no other field) with `outputs` beside its sections.
    fn json_schema(generator: &mut schemars::SchemaGenerator) -> schemars::Schema {
        let mut schema = FlumeCase::json_schema(generator);
        let outputs = serde_json::json!({
            "allOf": [generator.subschema_for::<OutputSpec>()],
            "default": OutputSpec::default(),
            "description": "Frames and snapshots.",
        });
        let object = schema.ensure_object();
        object.insert(
            "description".into(),
            "One experiment: the flume case (wave, breakwater, flume, solver, measurement) and \
             what the run writes (outputs). Unknown fields are rejected everywhere."
                .into(),
        );
        object
            .entry("properties")
            .or_insert_with(|| serde_json::Value::Object(Default::default()))
            .as_object_mut()
            .expect("a struct's schema has an object of properties")
            .insert(OUTPUTS.into(), outputs);
        schema
    }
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
/// stores ([`crate::store::NewJob`]) and [`crate::execute()`] runs. The edges make one — the CLI's
/// file and flags, the HTTP body, each point of a sweep's grid, the spec a worker's lease
/// carries — and everything below them trusts it without checking again: its case is the
/// solver's [`CheckedCase`], which [`overtop_mps::flume::FlumeRun::new`] takes as it is.
/// It serialises as the spec it holds; it is never deserialised, only checked into being.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedSpec {
    case: CheckedCase,
    outputs: OutputSpec,
}

impl CheckedSpec {
    /// Parses and checks a spec's JSON.
    pub fn from_value(value: serde_json::Value) -> Result<Self, SpecError> {
        RunSpec::from_value(value)?.check()
    }

    /// The experiment, checked.
    pub fn case(&self) -> &CheckedCase {
        &self.case
    }

    /// Frames and snapshots.
    pub fn outputs(&self) -> &OutputSpec {
        &self.outputs
    }

    /// The spec, to change it (and check it again).
    pub fn into_spec(self) -> RunSpec {
        RunSpec {
            case: self.case.into_case(),
            outputs: self.outputs,
        }
    }

    /// A rough estimate of the run's work, as (particles, steps): the water of the flume at rest
    /// (depth × length / l0²) and its walls (bottom and end walls, ⌈re_max / l0⌉ + 1 layers), and
    /// `end_time` over the fixed Δt, or over the Courant rule's Δt for the shallow-water celerity
    /// √(g h) (at most `dt_max`). It is for refusing the absurd (a fixed Δt of 1e-7 s over 120 s),
    /// not for scheduling: a breaking wave takes smaller steps.
    pub fn estimated_work(&self) -> (f64, f64) {
        let p = &self.case.solver.params;
        let (l0, f) = (p.particle_spacing, &self.case.flume);
        let layers = (p.re_max() / l0).ceil() + 1.0;
        let particles =
            f.depth * f.length / (l0 * l0) + (f.length + 2.0 * f.wall_height) * layers / l0;
        let dt = p
            .dt_fixed
            .unwrap_or_else(|| (p.courant * l0 / (p.gravity * f.depth).sqrt()).min(p.dt_max));
        (particles, (self.case.solver.end_time / dt).ceil())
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

impl Serialize for CheckedSpec {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        Sections {
            case: &self.case,
            outputs: &self.outputs,
        }
        .serialize(serializer)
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
        let serde_json::Value::Object(mut sections) = value else {
            return Err(SpecError {
                field: None,
                message: format!("invalid spec: expected a JSON object, got {value}"),
            });
        };
        let outputs = match sections.remove(OUTPUTS) {
            None => OutputSpec::default(),
            Some(v) => serde_path_to_error::deserialize(v)
                .map_err(|e| parse_error(&e, Some(OUTPUTS), None))?,
        };
        let solver = sections.get("solver").cloned();
        let mut case: FlumeCase =
            serde_path_to_error::deserialize(serde_json::Value::Object(sections))
                .map_err(|e| parse_error(&e, None, solver))?;
        // A run over many waves absorbs at the paddle unless told not to (the standing wave
        // between paddle and structure would build up otherwise: `tests/absorption.rs`).
        if case.measurement.is_on() && !absorption_given {
            case.wave.absorption = true;
        }
        if case.measurement.is_on() && !end_time_given {
            // An invalid wave leaves the default end time for `validate` to report the wave.
            if let Ok(end) = case.measurement_end_time() {
                case.solver.end_time = end;
            }
        }
        Ok(Self { case, outputs })
    }

    /// This spec, checked ([`RunSpec::validate`]).
    pub fn check(self) -> Result<CheckedSpec, SpecError> {
        let Self { case, outputs } = self;
        let case = case.check()?;
        validate_outputs(&outputs, case.solver.end_time)?;
        Ok(CheckedSpec { case, outputs })
    }

    /// Checks every field; the error names the field and its bound.
    pub fn validate(&self) -> Result<(), SpecError> {
        self.case.validate()?;
        validate_outputs(&self.outputs, self.case.solver.end_time)
    }
}

/// Checks the outputs against the case's end time `end` (s).
fn validate_outputs(o: &OutputSpec, end: f64) -> Result<(), SpecError> {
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

/// The dotted path of the field a spec failed to parse at, and serde's message.
/// `section` names the object the error's path is inside (`outputs`; none: the case's top
/// level), `solver` is the case's solver section as given.
fn parse_error(
    e: &serde_path_to_error::Error<serde_json::Error>,
    section: Option<&str>,
    solver: Option<serde_json::Value>,
) -> SpecError {
    let (mut path, mut message) = (e.path().to_string(), e.inner().to_string());
    if let Some(section) = section {
        path = match path.as_str() {
            "." => section.to_string(),
            below => format!("{section}.{below}"),
        };
    } else if !path.contains('.') && message.starts_with("unknown field") {
        // An unknown section: the case's are all a spec has, but for the runner's own.
        message = message.replace("`measurement`", "`measurement`, `outputs`");
    }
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
        let spec = RunSpec::from_json(MINIMAL).unwrap().check().unwrap();
        // The same experiment written differently (defaults spelled out, keys reordered) has the same hash.
        let explicit = RunSpec::from_json(
            r#"{"solver": {"end_time": 8, "particle_spacing": 0.02, "courant": 0.2},
                "breakwater": {"crest_height": 0.04, "toe_depth": 0.05, "slope_length": 0.6},
                "wave": {"case": 8, "ramp_periods": 1}, "outputs": {}}"#,
        )
        .unwrap()
        .check()
        .unwrap();
        assert_eq!(spec.hash(), explicit.hash());
        let mut other = spec.clone().into_spec();
        other.case.breakwater.toe_depth = 0.1;
        assert_ne!(spec.hash(), other.check().unwrap().hash());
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
        let err = RunSpec::from_json("[8]").unwrap_err();
        assert!(
            err.message.contains("expected a JSON object"),
            "{}",
            err.message
        );
        // An unknown section is told every section there is, the runner's own included.
        let err = RunSpec::from_json(r#"{"colour": 1}"#).unwrap_err();
        assert_eq!(err.field.as_deref(), Some("colour"));
        assert!(
            err.message.contains("`solver`, `measurement`, `outputs`"),
            "{}",
            err.message
        );
        let mut spec = RunSpec::from_json(MINIMAL).unwrap();
        spec.outputs.snapshot_times = vec![9.0];
        assert_eq!(
            spec.validate().unwrap_err().field.as_deref(),
            Some("outputs.snapshot_times")
        );
        spec.outputs.snapshot_times.clear();
        spec.case.breakwater.crest_height = -0.02;
        assert_eq!(
            spec.validate().unwrap_err().field.as_deref(),
            Some("breakwater.crest_height")
        );
    }

    #[test]
    fn measured_waves_set_the_end_time_unless_it_is_given() {
        let plain = RunSpec::from_json(MINIMAL).unwrap().check().unwrap();
        assert!(!plain.canonical_json().contains("measurement"));
        let measured = RunSpec::from_value(json!({
            "wave": {"case": 8}, "measurement": {"waves": 10}
        }))
        .unwrap()
        .check()
        .unwrap();
        // Case 8 (T = 3 s): its first crest at the toe by linear theory at 1 T + 4.9 m / 1.38 m/s
        // = 6.55 s, then the skipped wave, the ten measured periods and half a period.
        let expected = measured.case.first_crest_estimate().unwrap() + 11.5 * 3.0;
        assert!((measured.case.solver.end_time - expected).abs() < 1e-12);
        assert!(
            (measured.case.solver.end_time - 41.05).abs() < 0.01,
            "{}",
            measured.case.solver.end_time
        );
        assert!(
            measured
                .canonical_json()
                .contains(r#""measurement":{"skip_waves":1,"waves":10}"#)
        );
        // It absorbs at the paddle, and says so in its canonical form; unless told not to.
        assert!(
            measured.case.wave.absorption
                && measured.canonical_json().contains(r#""absorption":true"#)
        );
        assert!(!plain.case.wave.absorption && !plain.canonical_json().contains("absorption"));
        let reflecting = RunSpec::from_value(json!({
            "wave": {"case": 8, "absorption": false}, "measurement": {"waves": 10}
        }))
        .unwrap();
        assert!(!reflecting.case.wave.absorption);
        // The canonical spec parses back to itself: the end time is then given.
        let again = RunSpec::from_json(&measured.canonical_json()).unwrap();
        assert_eq!(again.check().unwrap().hash(), measured.hash());
        // A given end time stays, and one too short for the waves is refused naming it.
        let short = RunSpec::from_value(json!({
            "wave": {"case": 8}, "measurement": {"waves": 10}, "solver": {"end_time": 20}
        }))
        .unwrap();
        assert_eq!(short.case.solver.end_time, 20.0);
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

    /// The case is the solver's own: a spec serialises as its sections and `outputs` in one
    /// object, reads back to itself, and its schema names the same properties, no others.
    #[test]
    fn the_case_and_outputs_are_one_object() {
        let mut spec = RunSpec::from_json(MINIMAL).unwrap();
        spec.outputs.frame_interval = 0.5;
        let value = serde_json::to_value(&spec).unwrap();
        let keys: Vec<&str> = value
            .as_object()
            .unwrap()
            .keys()
            .map(|k| k.as_str())
            .collect();
        assert_eq!(keys, ["breakwater", "flume", "outputs", "solver", "wave"]);
        assert_eq!(value["outputs"]["frame_interval"], 0.5);
        let again: RunSpec = serde_json::from_value(value).unwrap();
        assert_eq!(again, spec);
        let schema = serde_json::to_value(schemars::schema_for!(RunSpec)).unwrap();
        let mut properties: Vec<&str> = schema["properties"]
            .as_object()
            .unwrap()
            .keys()
            .map(|k| k.as_str())
            .collect();
        properties.sort();
        assert_eq!(
            properties,
            [
                "breakwater",
                "flume",
                "measurement",
                "outputs",
                "solver",
                "wave"
            ]
        );
        assert_eq!(schema["additionalProperties"], false);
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
