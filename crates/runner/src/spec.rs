//! The RunSpec (DESIGN §4): what a user submits for one experiment, and its hash.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use overtop_mps::MpsError;
use overtop_mps::flume::{BreakwaterSpec, FlumeCase, FlumeSpec, SolverSpec, WaveSpec};

/// Most frames or snapshots one run may write.
pub const MAX_FRAMES: usize = 2000;

/// What a run writes besides its result and series.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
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

    /// Builds a spec from a JSON value.
    pub fn from_value(value: serde_json::Value) -> Result<Self, SpecError> {
        serde_json::from_value(value).map_err(|e| {
            let message = e.to_string();
            // serde names the unknown or mistyped field in backticks.
            let field = message.split('`').nth(1).map(str::to_string);
            SpecError {
                field,
                message: format!("invalid spec: {message}"),
            }
        })
    }

    /// The flume part.
    pub fn case(&self) -> FlumeCase {
        FlumeCase {
            wave: self.wave.clone(),
            breakwater: self.breakwater.clone(),
            flume: self.flume.clone(),
            solver: self.solver.clone(),
        }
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
        assert_eq!(err.field.as_deref(), Some("frames"));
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
