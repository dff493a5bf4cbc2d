//! Sweeps: a base spec and a grid `{field path: [values…]}` expanded into the Cartesian product of
//! specs, each validated before anything is stored.

use std::collections::BTreeMap;

use serde_json::Value;

use crate::spec::{RunSpec, SpecError, set_path};

/// One expanded point: its grid values and its spec.
#[derive(Debug, Clone)]
pub struct Point {
    /// `{field path: value}` of this point.
    pub parameters: Value,
    /// The spec.
    pub spec: RunSpec,
}

/// Expands `grid` over `base` (Cartesian product, the last field varying fastest). Every spec is
/// validated; the first invalid one is reported with its grid values. Refuses more than `max_jobs`
/// points before building any.
pub fn expand(
    base: &Value,
    grid: &BTreeMap<String, Vec<Value>>,
    max_jobs: usize,
) -> Result<Vec<Point>, SpecError> {
    if !base.is_object() {
        return Err(SpecError {
            field: Some("base".into()),
            message: "`base` must be a RunSpec object".into(),
        });
    }
    let mut total: usize = 1;
    for (path, values) in grid {
        if values.is_empty() {
            return Err(SpecError {
                field: Some(format!("grid.{path}")),
                message: format!("grid field `{path}` has no values"),
            });
        }
        total = total.saturating_mul(values.len());
    }
    if total > max_jobs {
        return Err(SpecError {
            field: Some("grid".into()),
            message: format!("the grid expands to {total} jobs, more than the cap of {max_jobs}"),
        });
    }
    let fields: Vec<(&String, &Vec<Value>)> = grid.iter().collect();
    let mut points = Vec::with_capacity(total);
    for k in 0..total {
        let mut spec = base.clone();
        let mut parameters = serde_json::Map::new();
        let mut rest = k;
        for (path, values) in fields.iter().rev() {
            let v = &values[rest % values.len()];
            rest /= values.len();
            set_path(&mut spec, path, v.clone())?;
            parameters.insert((*path).clone(), v.clone());
        }
        let described = Value::Object(parameters.clone());
        let spec = RunSpec::from_value(spec)
            .and_then(|s| s.validate().map(|()| s))
            .map_err(|e| SpecError {
                field: e.field.clone(),
                message: format!("grid point {described}: {}", e.message),
            })?;
        points.push(Point {
            parameters: Value::Object(parameters),
            spec,
        });
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn cartesian_product_with_validation() {
        let base = json!({"wave": {"case": 8}, "solver": {"end_time": 1.0}});
        let grid: BTreeMap<String, Vec<Value>> = serde_json::from_value(json!({
            "breakwater.toe_depth": [0.0, 0.05, 0.1],
            "breakwater.kind": ["reflective", "transmissive"]
        }))
        .unwrap();
        let points = expand(&base, &grid, 100).unwrap();
        assert_eq!(points.len(), 6);
        assert_eq!(
            points[0].parameters,
            json!({"breakwater.kind": "reflective", "breakwater.toe_depth": 0.0})
        );
        assert_eq!(points[1].spec.breakwater.toe_depth, 0.05);
        let hashes: std::collections::HashSet<String> =
            points.iter().map(|p| p.spec.hash()).collect();
        assert_eq!(hashes.len(), 6);
        // One bad point refuses the whole sweep, naming the field and the point.
        let bad: BTreeMap<String, Vec<Value>> =
            serde_json::from_value(json!({"breakwater.toe_depth": [0.0, 0.5]})).unwrap();
        let err = expand(&base, &bad, 100).unwrap_err();
        assert_eq!(err.field.as_deref(), Some("breakwater.toe_depth"));
        assert!(err.message.contains("0.5"), "{}", err.message);
        assert!(
            expand(&base, &grid, 5)
                .unwrap_err()
                .message
                .contains("cap of 5")
        );
    }
}
