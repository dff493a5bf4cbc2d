//! `overtop run` end to end: a short flume run writes its folder; bad input names its field.

use overtop_e2e::overtop;

#[test]
fn run_writes_result_series_frames_and_snapshots() {
    let dir = std::env::temp_dir().join(format!("overtop-run-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let spec = dir.with_extension("json");
    std::fs::write(
        &spec,
        r#"{"wave": {"case": 8}, "breakwater": {"kind": "transmissive", "toe_depth": 0.1},
            "solver": {"end_time": 0.5}}"#,
    )
    .unwrap();
    let out = overtop()
        .arg("run")
        .arg(&spec)
        .args([
            "--crest-height",
            "0.08",
            "--frame-interval",
            "0.25",
            "--snapshot",
            "0.4",
        ])
        .arg("--out")
        .arg(&dir)
        .args(["--threads", "2", "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let printed: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("result.json")).unwrap()).unwrap();
    assert_eq!(printed, written);
    assert_eq!(written["structure"]["kind"], "transmissive");
    assert!((written["structure"]["tan_theta"].as_f64().unwrap() - 0.18 / 0.6).abs() < 1e-12);
    assert!(written["particles"]["fluid"].as_u64().unwrap() > 3000);
    let series = std::fs::read_to_string(dir.join("series.csv")).unwrap();
    assert!(series.starts_with("time_s,paddle_m,eta_g1_strip_m"));
    assert!(series.lines().count() > 40);
    for file in [
        "frames.pvd",
        "frames/frame_00000.vtu",
        "frames/frame_00002.vtu",
        "snapshots/t000.400_flume.png",
        "snapshots/t000.400_structure.png",
        "spec.json",
    ] {
        assert!(dir.join(file).is_file(), "{file} missing");
    }
    let png = std::fs::read(dir.join("snapshots/t000.400_structure.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&spec);
}

#[test]
fn run_refuses_bad_input_naming_the_field() {
    for (args, field) in [
        (
            vec!["--case", "8", "--toe-depth", "0.5"],
            "breakwater.toe_depth",
        ),
        (vec!["--amplitude=-0.1", "--period", "2"], "wave.amplitude"),
        (
            vec!["--case", "8", "--spacing", "0.0001"],
            "solver.particle_spacing",
        ),
        (
            vec!["--case", "8", "--crest-height=-0.01"],
            "breakwater.crest_height",
        ),
        (vec!["--case", "9"], "wave.case"),
        (vec!["--case", "8", "--threads", "0"], "--threads"),
        // Negative numbers are values, not flags (issue 21): they reach the checks.
        (
            vec!["--case", "8", "--crest-height", "-0.1"],
            "breakwater.crest_height`: must be a finite number in (0",
        ),
        (
            vec!["--amplitude", "-0.1", "--period", "2"],
            "wave.amplitude`: must be",
        ),
        // NaN is not "not given".
        (
            vec!["--amplitude", "nan", "--period", "2"],
            "--amplitude (`wave.amplitude`) must be a finite number, got NaN",
        ),
        (
            vec!["--case", "8", "--end-time", "inf"],
            "`solver.end_time`) must be a finite number",
        ),
    ] {
        let out = overtop().arg("run").args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(stderr.contains(field), "{args:?}: {stderr}");
    }
}

/// `overtop geometry`: the flume of the spec's flags, sampled, audited and drawn, without a run;
/// a bad value is refused naming its field, as by `run`.
#[test]
fn geometry_prints_counts_and_the_audit_and_draws_the_flume() {
    let png = std::env::temp_dir().join(format!("overtop-geometry-{}.png", std::process::id()));
    let out = overtop()
        .args(["geometry", "--case", "8", "--breakwater", "transmissive"])
        .args([
            "--toe-depth",
            "0.15",
            "--spacing",
            "0.02",
            "--json",
            "--png",
        ])
        .arg(&png)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let particles = &summary["particles"];
    let total = ["fluid", "wall", "dummy"]
        .iter()
        .map(|k| particles[k].as_u64().unwrap())
        .sum::<u64>();
    assert_eq!(total, particles["total"].as_u64().unwrap());
    assert!(particles["fluid"].as_u64().unwrap() > 3000);
    assert_eq!(summary["audit"]["defects"], 0);
    assert!(summary["audit"]["sources"].as_u64().unwrap() > 5000);
    let image = std::fs::read(&png).unwrap();
    assert_eq!(&image[1..4], b"PNG");
    let _ = std::fs::remove_file(&png);
    // The same door as `run` for bad input.
    let out = overtop()
        .args(["geometry", "--case", "8", "--toe-depth", "0.5"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("breakwater.toe_depth"), "{err}");
}

/// The paddle has its foot by default (`numerics.8`); `--no-paddle-foot` sets
/// `flume.paddle_foot = false`: the flume has one wall particle fewer, under the paddle's face,
/// and the written spec says so (the default is left out of it).
#[test]
fn the_no_paddle_foot_flag_reaches_the_flume() {
    let mut walls = Vec::new();
    for foot in [false, true] {
        let dir = std::env::temp_dir().join(format!("overtop-foot-{}-{foot}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut cmd = overtop();
        cmd.args([
            "run",
            "--case",
            "8",
            "--spacing",
            "0.04",
            "--end-time",
            "0.02",
        ]);
        if !foot {
            cmd.arg("--no-paddle-foot");
        }
        let out = cmd.arg("--out").arg(&dir).arg("--json").output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let result: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        walls.push(result["particles"]["wall"].as_u64().unwrap());
        let spec = std::fs::read_to_string(dir.join("spec.json")).unwrap_or_default();
        assert_eq!(spec.contains("\"paddle_foot\": false"), !foot, "{spec}");
    }
    assert_eq!(walls[1], walls[0] + 1, "{walls:?}");
}
