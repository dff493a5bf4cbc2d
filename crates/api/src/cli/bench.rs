//! `overtop bench`: the dam break, the flume, the queue and the scaling benchmark.

use super::*;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(super) enum BenchKind {
    DamBreak,
    Flume,
    /// The job queue: claims + completions per second, on the store and over HTTP.
    Queue,
    /// Case 8 for --scaling-end-time at each of --spacings, on 1 and all cores: the cost per
    /// particle-step and per stage as the particle count grows (not part of `all`).
    Scaling,
    /// Dam break, flume and queue.
    All,
}

#[derive(Debug, Args)]
pub(super) struct BenchArgs {
    /// Which benchmark: the dam break, the flume (study case 8, reflective), or both.
    #[arg(long, value_enum, default_value = "all")]
    case: BenchKind,
    /// Jobs of each store run of the queue benchmark (the HTTP runs take half as many).
    #[arg(long, default_value_t = 2000)]
    queue_jobs: usize,
    /// Threads to measure; default: 1 and all cores.
    #[arg(long)]
    threads: Option<usize>,
    /// Simulated time of the dam break (s).
    #[arg(long, default_value_t = 0.2, allow_negative_numbers = true)]
    end_time: f64,
    /// Simulated time of the flume (s); 8 is the study's whole experiment.
    #[arg(long, default_value_t = 8.0, allow_negative_numbers = true)]
    flume_end_time: f64,
    /// Particle spacings of the scaling benchmark (m); 0.0035 (about 100 k particles) and 0.0025
    /// (about 200 k) when asked.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0.02,0.01,0.005",
        allow_negative_numbers = true
    )]
    spacings: Vec<f64>,
    /// Simulated time of each scaling run (s).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    scaling_end_time: f64,
    /// PPE linear solver.
    #[arg(long, value_enum)]
    pressure_solver: Option<Solver>,
    /// Preconditioner of the conjugate gradient.
    #[arg(long, value_enum)]
    preconditioner: Option<Precond>,
    /// Print the reports as JSON.
    #[arg(long)]
    json: bool,
}

/// `copies` one-thread dam breaks at once (how a sweep's local slots use the cores), against the
/// one run on as many threads (`shared`) and the one-thread run.
pub(super) fn print_independent(
    independent: &overtop_mps::bench::IndependentReport,
    shared: &overtop_mps::bench::BenchReport,
    single_thread_rate: Option<f64>,
) {
    let each: Vec<String> = independent
        .runs
        .iter()
        .map(|r| format!("{:.0}", r.particle_steps_per_second))
        .collect();
    println!(
        "dam break, {} independent 1-thread runs at once: {:.0} particle-steps/s in all ({} each)",
        independent.copies,
        independent.particle_steps_per_second,
        each.join(", ")
    );
    let all = independent.particle_steps_per_second;
    let one_run = shared.particle_steps_per_second;
    if let Some(one) = single_thread_rate {
        println!(
            "  {:.2}× the 1-thread run, where one run on {} threads gave {:.2}× ({:.0} % of the independent runs)",
            all / one,
            shared.threads,
            one_run / one,
            100.0 * one_run / all
        );
    } else {
        println!(
            "  one run on {} threads gave {:.0} % of that",
            shared.threads,
            100.0 * one_run / all
        );
    }
}

/// The process's peak resident memory so far (bytes; Linux `VmHWM`), `None` elsewhere.
pub(super) fn peak_rss() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024.0)
}

/// `bench --case scaling`: case 8 at each spacing (coarse to fine) and thread count, the cost
/// per particle-step and per stage against the coarsest one-thread run, and the process's peak
/// memory per particle after each run (a high-water mark: the runs go from small to large).
/// Beside the cost per particle (every kind) it gives the cost per fluid particle: the walls
/// and dummies, which do little work in a step, are a line along the flume's boundary while
/// the fluid fills its area, so they are 36 % of the particles at l0 = 0.02 m and 12 % at
/// 0.005 m, and the cost per particle grows by that share alone (1.37× from 0.02 to 0.005 m).
pub(super) fn scaling(
    args: &BenchArgs,
    params: &SolverParams,
    thread_counts: &[usize],
) -> Result<()> {
    let mut spacings = args.spacings.clone();
    anyhow::ensure!(
        spacings.iter().all(|s| s.is_finite() && *s > 0.0),
        "--spacings must be positive, got {spacings:?}"
    );
    spacings.sort_by(|a, b| b.total_cmp(a));
    let mut reports = Vec::new();
    // The coarsest one-thread run's cost per particle-step and per fluid particle-step.
    let mut reference: Option<(f64, f64)> = None;
    for &l0 in &spacings {
        let params = SolverParams {
            particle_spacing: l0,
            ..params.clone()
        };
        for &threads in thread_counts {
            let report = overtop_mps::bench::run_flume(args.scaling_end_time, &params, threads)?;
            let rss = peak_rss();
            let per =
                |seconds: f64, count: usize| 1e9 * seconds / (count as f64 * report.steps as f64);
            let ns = |seconds: f64| per(seconds, report.particles);
            let per_particle_step = ns(report.wall_seconds);
            let per_fluid_step = per(report.wall_seconds, report.fluid);
            if threads == 1 && reference.is_none() {
                reference = Some((per_particle_step, per_fluid_step));
            }
            let s = &report.stages;
            if !args.json {
                // Without a one-thread run yet (--threads 2 alone) there is nothing to compare with.
                let relative = |ours: f64, coarsest: Option<f64>| {
                    coarsest.map_or(String::new(), |c| {
                        format!(" ({:.2}× the coarsest on one thread)", ours / c)
                    })
                };
                println!(
                    "case 8, l0 = {l0} m, {} particles ({} fluid), {} steps, {threads} thread(s): {:.0} particle-steps/s, \
                     {per_particle_step:.0} ns per particle-step{}, \
                     {per_fluid_step:.0} ns per fluid particle-step{}, \
                     {:.1} CG iterations/step (0: envelope solves), wall {:.1} s",
                    report.particles,
                    report.fluid,
                    report.steps,
                    report.particle_steps_per_second,
                    relative(per_particle_step, reference.map(|r| r.0)),
                    relative(per_fluid_step, reference.map(|r| r.1)),
                    report.ppe_iterations_per_step,
                    report.wall_seconds
                );
                println!(
                    "  ns per particle-step: neighbours {:.0}, explicit {:.0}, PPE assembly {:.0}, PPE solve {:.0} ({:.0} %), correction {:.0}; peak memory {}",
                    ns(s.neighbours),
                    ns(s.explicit),
                    ns(s.ppe_assembly),
                    ns(s.ppe_solve),
                    100.0 * s.ppe_solve / report.wall_seconds,
                    ns(s.correction),
                    rss.map_or("unknown".into(), |b| format!(
                        "{:.0} MB ({:.0} bytes per particle)",
                        b / 1e6,
                        b / report.particles as f64
                    ))
                );
            }
            reports.push(serde_json::json!({
                "case": "scaling", "spacing": l0, "report": report,
                "ns_per_particle_step": per_particle_step,
                "relative_to_coarsest_one_thread": reference.map(|(r, _)| per_particle_step / r),
                "ns_per_fluid_particle_step": per_fluid_step,
                "fluid_relative_to_coarsest_one_thread": reference.map(|(_, r)| per_fluid_step / r),
                "peak_rss_bytes": rss,
            }));
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&reports)?);
    }
    Ok(())
}

pub(super) fn bench(args: BenchArgs) -> Result<()> {
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let thread_counts = match args.threads {
        Some(0) => anyhow::bail!("--threads must be at least 1"),
        Some(n) => vec![n],
        None if cores > 1 => vec![1, cores],
        None => vec![1],
    };
    let case = overtop_mps::bench::BenchCase {
        end_time: args.end_time,
        ..Default::default()
    };
    let mut params = SolverParams::default();
    if let Some(solver) = args.pressure_solver {
        params.pressure_solver = solver.into();
    }
    if let Some(p) = args.preconditioner {
        params.pressure_preconditioner = p.into();
    }
    let mut reports = Vec::new();
    if matches!(args.case, BenchKind::Queue | BenchKind::All) {
        anyhow::ensure!(
            (2..=1_000_000).contains(&args.queue_jobs),
            "--queue-jobs must be in [2, 1000000], got {}",
            args.queue_jobs
        );
        let queue = runtime()?.block_on(overtop_api::bench_queue::run(args.queue_jobs))?;
        for q in &queue {
            if !args.json {
                println!(
                    "queue via {}, {} concurrent claimer(s): {} jobs in {:.2} s = {:.0} claims+completions/s ({:.2} ms per job and claimer)",
                    q.path, q.workers, q.jobs, q.seconds, q.jobs_per_second, q.ms_per_job
                );
            }
            reports.push(serde_json::json!({"case": "queue", "report": q}));
        }
        if args.case == BenchKind::Queue {
            if args.json {
                println!("{}", serde_json::to_string_pretty(&reports)?);
            }
            return Ok(());
        }
    }
    if args.case == BenchKind::Scaling {
        return scaling(&args, &params, &thread_counts);
    }
    let mut runs: Vec<(&str, usize)> = Vec::new();
    for &threads in &thread_counts {
        if args.case != BenchKind::Flume {
            runs.push(("dam break", threads));
        }
        if args.case != BenchKind::DamBreak {
            runs.push(("flume case 8", threads));
        }
    }
    // The one-thread dam-break rate, to set the many-thread and the independent runs against.
    let mut single_thread_rate = None;
    for (name, threads) in runs {
        let (report, dt) = if name == "dam break" {
            (
                overtop_mps::bench::run(&case, &params, threads)?,
                format!("{} s", case.dt),
            )
        } else {
            (
                overtop_mps::bench::run_flume(args.flume_end_time, &params, threads)?,
                "Courant".to_string(),
            )
        };
        if !args.json {
            let s = &report.stages;
            println!(
                "{name}, {} particles ({} fluid), {} steps (Δt {dt}), {} thread(s): {:.0} particle-steps/s ({:.0} fluid), \
                 {:.1} PPE iterations/step, wall {:.2} s",
                report.particles,
                report.fluid,
                report.steps,
                report.threads,
                report.particle_steps_per_second,
                report.fluid_particle_steps_per_second,
                report.ppe_iterations_per_step,
                report.wall_seconds
            );
            let per_step = |x: f64| 1e3 * x / report.steps as f64;
            println!(
                "  per step (ms): neighbours {:.3}, explicit {:.3}, PPE assembly {:.3}, PPE solve {:.3}, correction {:.3}",
                per_step(s.neighbours),
                per_step(s.explicit),
                per_step(s.ppe_assembly),
                per_step(s.ppe_solve),
                per_step(s.correction)
            );
            // The dam break runs at a fixed Δt; the flume's Δt keeps to the limit by itself.
            let limit = params.courant;
            let remark = if name == "dam break" && report.max_courant > limit {
                format!(", above the {limit} that a Courant-limited Δt would keep")
            } else {
                String::new()
            };
            println!(
                "  largest Courant number {:.2} (at t = {:.3} s){remark}",
                report.max_courant, report.max_courant_time,
            );
        }
        if name == "dam break" && threads == 1 {
            single_thread_rate = Some(report.particle_steps_per_second);
        }
        let many_threads = name == "dam break" && threads > 1;
        reports.push(serde_json::json!({"case": name, "report": report}));
        if many_threads {
            let independent = overtop_mps::bench::run_independent(&case, &params, threads)?;
            if !args.json {
                print_independent(&independent, &report, single_thread_rate);
            }
            reports.push(
                serde_json::json!({"case": "dam break, independent runs", "report": independent}),
            );
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&reports)?);
    }
    Ok(())
}
