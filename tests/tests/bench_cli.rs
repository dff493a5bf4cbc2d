//! Runs the real `overtop bench`: its JSON carries each thread count's particle-steps per second
//! and, for a run on several threads, as many independent one-thread runs beside it.

use overtop_e2e::overtop_json;

#[test]
fn bench_json_reports_each_run_and_the_independent_runs() {
    let reports = overtop_json(&[
        "bench",
        "--case",
        "dam-break",
        "--threads",
        "2",
        "--end-time",
        "0.004",
        "--json",
    ]);
    println!("{}", serde_json::to_string(&reports).unwrap());
    let reports = reports.as_array().expect("an array of reports");
    assert_eq!(reports.len(), 2, "{reports:?}");
    let shared = &reports[0]["report"];
    assert_eq!(reports[0]["case"], "dam break");
    assert_eq!(shared["threads"], 2);
    assert_eq!(shared["steps"], 20);
    assert!(shared["particle_steps_per_second"].as_f64().unwrap() > 0.0);
    let independent = &reports[1]["report"];
    assert_eq!(reports[1]["case"], "dam break, independent runs");
    assert_eq!(independent["copies"], 2);
    let runs = independent["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 2);
    let sum: f64 = runs
        .iter()
        .map(|r| {
            assert_eq!(r["threads"], 1);
            assert_eq!(r["steps"], shared["steps"]);
            r["particle_steps_per_second"].as_f64().unwrap()
        })
        .sum();
    let total = independent["particle_steps_per_second"].as_f64().unwrap();
    assert!((total - sum).abs() <= 1e-9 * sum, "{total} against {sum}");
}
