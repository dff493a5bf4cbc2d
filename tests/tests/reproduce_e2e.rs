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
