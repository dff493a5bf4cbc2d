//! Runs the real `overtop` binary: `validate still-water --json` must print the documented summary.

use overtop_e2e::{overtop, overtop_json};

#[test]
fn validate_still_water_prints_the_documented_json() {
    let report = overtop_json(&[
        "validate",
        "still-water",
        "--end-time",
        "1.2",
        "--threads",
        "2",
        "--json",
    ]);
    for key in [
        "bottom_pressure_mean",
        "bottom_pressure_std",
        "bottom_pressure_relative_error",
        "particles_lost",
    ] {
        assert!(report[key].is_number(), "missing {key}: {report}");
    }
    assert_eq!(report["particles_lost"], 0);
    println!("{}", serde_json::to_string(&report).unwrap());
}

#[test]
fn bad_flags_fail_with_a_message_naming_the_field() {
    let out = overtop()
        .args(["validate", "dam-break", "--spacing=-0.01"])
        .output()
        .expect("overtop runs");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("particle_spacing"), "{stderr}");
    // The fields the command line sets are named, with the bound, where a check joins two fields.
    for (args, names) in [
        (&["still-water", "--width", "0.05"][..], "`width`"),
        (&["still-water", "--end-time", "0.5"][..], "`end_time`"),
        (&["dam-break", "--divisions", "0"][..], "--divisions"),
    ] {
        let out = overtop()
            .arg("validate")
            .args(args)
            .output()
            .expect("overtop runs");
        assert!(!out.status.success(), "{args:?} succeeded");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(names), "{args:?}: {stderr}");
    }
}

#[test]
fn a_dam_break_too_short_for_the_comparison_says_so() {
    let report = overtop_json(&["validate", "dam-break", "--end-time", "0.05", "--json"]);
    assert!(report["mean_relative_deviation"].is_null(), "{report}");
    assert!(report["fitted_time_shift"].is_null(), "{report}");
    let out = overtop()
        .args(["validate", "dam-break", "--end-time", "0.05"])
        .output()
        .expect("overtop runs");
    assert!(out.status.success());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("not measured") && stdout.contains("--end-time 0.242"),
        "{stdout}"
    );
}

/// `--solver-json` sets any solver field of a validation (here the scheme and a replicate), the
/// named flags override it, and a bad object is refused with the field.
#[test]
fn solver_json_selects_the_scheme_and_refuses_unknown_fields() {
    let plain = overtop_json(&["validate", "still-water", "--end-time", "1.2", "--json"]);
    let shifted = overtop_json(&[
        "validate",
        "still-water",
        "--end-time",
        "1.2",
        "--solver-json",
        r#"{"numerics": {"shifting": "fickian", "shifting_coefficient": 0.2}, "particle_spacing": 0.04}"#,
        "--spacing",
        "0.02",
        "--json",
    ]);
    assert_eq!(shifted["particles_lost"], 0, "{shifted}");
    assert_eq!(
        plain["fluid_initial"], shifted["fluid_initial"],
        "--spacing wins"
    );
    assert_ne!(
        plain["bottom_pressure_mean"], shifted["bottom_pressure_mean"],
        "the shifting changed nothing"
    );
    for (json, names) in [
        (r#"{"numerics": {"shift": "fickian"}}"#, "shift"),
        (r#"{"courant": 7}"#, "courant"),
        (r#"[1, 2]"#, "JSON object"),
        (r#"{"numerics": "#, "not valid JSON"),
    ] {
        let out = overtop()
            .args(["validate", "still-water", "--solver-json", json])
            .output()
            .expect("overtop runs");
        assert!(!out.status.success(), "{json} succeeded");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(names), "{json}: {stderr}");
    }
}
