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
}
