//! Sweeps: a base spec and a grid `{field path: [values…]}` expanded into the Cartesian product of
//! specs, each validated before anything is stored.

use std::collections::BTreeMap;

use serde_json::Value;

pub use overtop_mps::stats::{Spread, student_t_975};

use crate::spec::{CheckedSpec, SpecError, set_path};

/// One expanded point: its grid values and its spec.
#[derive(Debug, Clone)]
pub struct Point {
    /// `{field path: value}` of this point.
    pub parameters: Value,
    /// The spec, checked.
    pub spec: CheckedSpec,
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
        let spec = CheckedSpec::from_value(spec).map_err(|e| SpecError {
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

/// The grid field that numbers a point's replicates ([`overtop_mps::SolverParams::replicate`]).
pub const REPLICATE_FIELD: &str = "solver.replicate";

/// Most replicates of one grid point.
pub const MAX_REPLICATES: u32 = 100;

/// The grid with `replicates` runs of each point: `solver.replicate` = 0 (the particles as
/// sampled), 1, …, replicates − 1 added as the last (fastest-varying) field. Each replicate is an
/// ordinary job with its own spec and hash (so it is cached like any other). `replicates` = 1
/// leaves the grid as it is.
pub fn with_replicates(
    grid: &BTreeMap<String, Vec<Value>>,
    replicates: u32,
) -> Result<BTreeMap<String, Vec<Value>>, SpecError> {
    let bad = |message: String| SpecError {
        field: Some("replicates".into()),
        message,
    };
    if !(1..=MAX_REPLICATES).contains(&replicates) {
        return Err(bad(format!(
            "replicates must be in [1, {MAX_REPLICATES}], got {replicates}"
        )));
    }
    let mut grid = grid.clone();
    if replicates > 1 {
        if grid.contains_key(REPLICATE_FIELD) {
            return Err(bad(format!(
                "give either replicates or a grid over `{REPLICATE_FIELD}`, not both"
            )));
        }
        grid.insert(
            REPLICATE_FIELD.into(),
            (0..replicates).map(Value::from).collect(),
        );
    }
    Ok(grid)
}

/// The result values summarised across a point's replicates: (name, JSON pointer).
pub const SUMMARISED: &[(&str, &str)] = &[
    ("B", "/overtopping/B"),
    ("d", "/overtopping/d"),
    ("Q", "/overtopping/Q"),
    ("Q_over_HL", "/overtopping/Q_over_HL"),
    ("H", "/waves/H"),
];

/// A grid point over its replicates.
#[derive(Debug, Clone, PartialEq, serde::Serialize, schemars::JsonSchema)]
pub struct PointSummary {
    /// The point's grid values, without [`REPLICATE_FIELD`].
    pub parameters: Value,
    /// Its jobs, replicate by replicate.
    pub jobs: Vec<i64>,
    /// How many of them have a result.
    pub finished: usize,
    /// Each [`SUMMARISED`] value over those results.
    pub values: BTreeMap<String, Spread>,
}

/// Groups a sweep's jobs (`(job id, grid values, result)`, in job order) by their grid values
/// less [`REPLICATE_FIELD`], in the order the points first appear, and summarises each
/// [`SUMMARISED`] value over the results they have.
pub fn summarise(rows: &[(i64, &Value, Option<&Value>)]) -> Vec<PointSummary> {
    let mut order: Vec<String> = Vec::new();
    let mut groups: BTreeMap<String, (Value, Vec<i64>, Vec<&Value>)> = BTreeMap::new();
    for &(job, parameters, result) in rows {
        let mut point = parameters.clone();
        if let Some(map) = point.as_object_mut() {
            map.remove(REPLICATE_FIELD);
        }
        let key = point.to_string();
        let entry = groups.entry(key.clone()).or_insert_with(|| {
            order.push(key);
            (point, Vec::new(), Vec::new())
        });
        entry.1.push(job);
        entry.2.extend(result);
    }
    order
        .iter()
        .map(|key| {
            let (parameters, jobs, results) = &groups[key];
            let values = SUMMARISED
                .iter()
                .filter_map(|(name, pointer)| {
                    let values: Vec<f64> = results
                        .iter()
                        .filter_map(|r| r.pointer(pointer).and_then(Value::as_f64))
                        .collect();
                    Spread::of(&values).map(|s| (name.to_string(), s))
                })
                .collect();
            PointSummary {
                parameters: parameters.clone(),
                jobs: jobs.clone(),
                finished: results.len(),
                values,
            }
        })
        .collect()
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
        assert_eq!(points[1].spec.case().breakwater.toe_depth, 0.05);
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

    #[test]
    fn replicates_extend_the_grid_and_are_refused_beside_a_replicate_grid() {
        let base = json!({"wave": {"case": 8}, "solver": {"end_time": 1.0}});
        let grid: BTreeMap<String, Vec<Value>> =
            serde_json::from_value(json!({"breakwater.toe_depth": [0.0, 0.05]})).unwrap();
        let three = with_replicates(&grid, 3).unwrap();
        let points = expand(&base, &three, 100).unwrap();
        assert_eq!(points.len(), 6);
        assert_eq!(
            points[1].parameters,
            json!({"breakwater.toe_depth": 0.0, "solver.replicate": 1})
        );
        assert_eq!(points[2].spec.case().solver.params.replicate, 2);
        let hashes: std::collections::HashSet<String> =
            points.iter().map(|p| p.spec.hash()).collect();
        assert_eq!(hashes.len(), 6, "every replicate is its own job");
        // Replicate 0 is the plain spec: same hash as the point without replicates.
        let plain = expand(&base, &grid, 100).unwrap();
        assert_eq!(plain[0].spec.hash(), points[0].spec.hash());
        assert_eq!(with_replicates(&grid, 1).unwrap(), grid);
        for (n, grid) in [(0, grid.clone()), (101, grid.clone()), (2, three.clone())] {
            let err = with_replicates(&grid, n).unwrap_err();
            assert_eq!(err.field.as_deref(), Some("replicates"), "{}", err.message);
        }
    }

    #[test]
    fn a_point_is_summarised_over_its_replicates() {
        let p = |depth: f64, k: u32| json!({"breakwater.toe_depth": depth, "solver.replicate": k});
        let r =
            |b: f64| json!({"overtopping": {"B": b, "Q_over_HL": b / 1000.0}, "waves": {"H": 0.1}});
        let params = [p(0.0, 0), p(0.0, 1), p(0.0, 2), p(0.05, 0), p(0.05, 1)];
        let results = [r(10.0), r(12.0), r(14.0), r(3.0)];
        let rows: Vec<(i64, &Value, Option<&Value>)> = params
            .iter()
            .enumerate()
            .map(|(k, p)| (k as i64 + 1, p, results.get(k)))
            .collect();
        let points = summarise(&rows);
        assert_eq!(points.len(), 2);
        assert_eq!(points[0].parameters, json!({"breakwater.toe_depth": 0.0}));
        assert_eq!(
            (points[0].jobs.clone(), points[0].finished),
            (vec![1, 2, 3], 3)
        );
        let b = &points[0].values["B"];
        assert_eq!((b.n, b.mean, b.std), (3, 12.0, Some(2.0)));
        let e = 2.0 / 3f64.sqrt();
        assert!((b.standard_error.unwrap() - e).abs() < 1e-12);
        let [lo, hi] = b.ci95.unwrap();
        assert!((hi - 12.0 - 4.303 * e).abs() < 1e-9 && (12.0 - lo - 4.303 * e).abs() < 1e-9);
        assert!(!points[0].values.contains_key("Q"), "no result has Q");
        let one = &points[1].values["B"];
        assert_eq!((one.n, one.mean, one.std, one.ci95), (1, 3.0, None, None));
        assert_eq!(points[1].finished, 1);
    }
}
