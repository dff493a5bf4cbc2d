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

/// `bench --case scaling`: one report per spacing (coarse to fine) and thread count, each with
/// its particles, its cost per particle-step and per fluid particle-step against the coarsest
/// one-thread run, and the peak memory; a bad spacing is refused.
#[test]
fn the_scaling_bench_reports_each_spacing() {
    let reports = overtop_json(&[
        "bench",
        "--case",
        "scaling",
        "--spacings",
        "0.025,0.04",
        "--scaling-end-time",
        "0.02",
        "--threads",
        "1",
        "--json",
    ]);
    let reports = reports.as_array().expect("an array of reports");
    let spacings: Vec<f64> = reports
        .iter()
        .map(|r| r["spacing"].as_f64().unwrap())
        .collect();
    assert_eq!(spacings, [0.04, 0.025]);
    let particles: Vec<u64> = reports
        .iter()
        .map(|r| r["report"]["particles"].as_u64().unwrap())
        .collect();
    assert!(particles[1] > 2 * particles[0], "{particles:?}");
    assert_eq!(reports[0]["relative_to_coarsest_one_thread"], 1.0);
    assert_eq!(reports[0]["fluid_relative_to_coarsest_one_thread"], 1.0);
    for r in reports {
        assert!(r["ns_per_particle_step"].as_f64().unwrap() > 0.0, "{r}");
        // The walls and dummies are among the particles, not the fluid: each fluid
        // particle-step costs more, by the particles' share that is fluid.
        let (all, fluid) = (&r["report"]["particles"], &r["report"]["fluid"]);
        let share = fluid.as_f64().unwrap() / all.as_f64().unwrap();
        let per_fluid = r["ns_per_fluid_particle_step"].as_f64().unwrap();
        let per_particle = r["ns_per_particle_step"].as_f64().unwrap();
        assert!(
            share < 1.0 && (per_fluid * share - per_particle).abs() <= 1e-9 * per_particle,
            "{r}"
        );
        assert!(r["report"]["steps"].as_u64().unwrap() > 0);
    }
    let out = overtop_e2e::overtop()
        .args(["bench", "--case", "scaling", "--spacings", "-0.01"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("--spacings must be positive"), "{stderr}");
}

/// The queue benchmark claims and completes every job on each path, the HTTP ones through the
/// worker protocol as it is today (a worker id on every completion, a pid of at least 1): a
/// benchmark that silently measured refusals would report nonsense.
#[test]
fn queue_bench_handles_every_job_on_every_path() {
    let reports = overtop_json(&["bench", "--case", "queue", "--queue-jobs", "40", "--json"]);
    let reports = reports.as_array().expect("an array of reports");
    assert_eq!(reports.len(), 6, "{reports:?}");
    for r in reports {
        let q = &r["report"];
        let expected = if q["path"] == "http" { 20 } else { 40 };
        assert_eq!(q["jobs"], expected, "{q}");
        assert!(q["jobs_per_second"].as_f64().unwrap() > 0.0, "{q}");
    }
}
