//! `overtop reproduce --quick` through the embedded server: every file written, the report's table
//! has the six findings each with a verdict and the numbers behind it; a rerun resumes from the cache.

use overtop_e2e::{overtop, scratch};

#[test]
fn quick_reproduction_writes_every_file_and_decides_every_finding() {
    let dir = scratch("reproduce");
    let out = dir.join("out");
    let run = || {
        overtop()
            .args(["reproduce", "--quick", "--slots", "2", "--out"])
            .arg(&out)
            .output()
            .unwrap()
    };
    let first = run();
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    for fig in ["fig3", "fig5", "fig7", "fig9", "fig10", "fig12"] {
        for ext in ["csv", "svg", "png"] {
            let path = out.join(format!("{fig}.{ext}"));
            assert!(path.is_file(), "{} missing", path.display());
        }
        let csv = std::fs::read_to_string(out.join(format!("{fig}.csv"))).unwrap();
        assert!(csv.lines().count() >= 2, "{fig}.csv has no rows");
        assert!(
            csv.lines().skip(1).all(|l| l.ends_with(",succeeded")),
            "{csv}"
        );
    }
    let svg = std::fs::read_to_string(out.join("fig7.svg")).unwrap();
    assert!(svg.contains("tanθ") && svg.contains("Q/(H·L)") && svg.contains("EurOtop"));
    let snapshots: Vec<_> = std::fs::read_dir(out.join("snapshots")).unwrap().collect();
    assert!(
        !snapshots.is_empty(),
        "no snapshot of an overtopping moment"
    );
    let report = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    let findings = report
        .split("## The six findings")
        .nth(1)
        .and_then(|rest| rest.split("## Figures").next())
        .expect("a findings section");
    let rows: Vec<&str> = findings
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| #") && !l.starts_with("|---"))
        .collect();
    assert_eq!(rows.len(), 6, "{report}");
    for row in rows {
        assert!(
            row.contains("**holds**") || row.contains("**does not hold**"),
            "no verdict: {row}"
        );
        assert!(
            row.chars().any(|c| c.is_ascii_digit()) && row.contains("Q/HL"),
            "no numbers: {row}"
        );
    }
    assert!(report.contains("overtop-mps"), "solver version missing");
    // A second run takes every point from the cache.
    let second = run();
    assert!(second.status.success());
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(stderr.contains("(15 from the cache)"), "{stderr}");
}

#[test]
fn reproduction_without_workers_is_refused_instead_of_waiting_forever() {
    let out = scratch("reproduce_no_slots");
    let result = overtop()
        .args(["reproduce", "--slots", "0", "--out"])
        .arg(&out)
        .output()
        .expect("overtop runs");
    assert!(!result.status.success());
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("--slots must be at least 1"), "{stderr}");
}

/// `--replicates 2`: every point runs twice (the CSV has a replicate column and two rows per
/// point), the finding that the figure decides gets a verdict from both sets, and the report says
/// how the verdicts were drawn.
#[test]
fn reproduction_with_replicates_decides_each_finding_on_every_set() {
    let out = scratch("reproduce_replicates");
    let result = overtop()
        .args([
            "reproduce",
            "--quick",
            "--figures",
            "fig3",
            "--replicates",
            "2",
            "--slots",
            "2",
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("overtop runs");
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let csv = std::fs::read_to_string(out.join("fig3.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert!(lines[0].starts_with("replicate,case,"), "{csv}");
    let replicates: Vec<&str> = lines[1..]
        .iter()
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(replicates.len(), 4, "{csv}");
    assert_eq!(replicates.iter().filter(|r| **r == "0").count(), 2);
    assert_eq!(replicates.iter().filter(|r| **r == "1").count(), 2);
    let report = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    assert!(report.contains("Every point ran 2 times"), "{report}");
    let first = report
        .lines()
        .find(|l| l.starts_with("| 1 |"))
        .expect("finding 1");
    assert!(
        first.contains("**holds**")
            || first.contains("**does not hold**")
            || first.contains("**undecided (holds in 1 of 2 replicate sets)**"),
        "{first}"
    );
    assert!(first.contains("replicate 0:"), "{first}");
    let bad = overtop()
        .args(["reproduce", "--replicates", "0", "--out"])
        .arg(out.join("bad"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--replicates must be in [1, 100]"));
}
