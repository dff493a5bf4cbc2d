//! `overtop validate`: still water, the dam break and the wave case, against their references.

use super::*;

#[derive(Debug, Subcommand)]
pub(super) enum ValidateCase {
    /// Still water in a tank: bottom pressure against ρgh, surface flatness, particles lost.
    StillWater(StillWaterArgs),
    /// Dam break against Martin & Moyce (1952), n² = 2.
    DamBreak(DamBreakArgs),
    /// Wave propagation in an empty flume: H(x), its decay and the celerity against theory.
    Wave(WaveArgs),
}

#[derive(Debug, Args)]
pub(super) struct WaveArgs {
    /// Paddle amplitude A (m).
    #[arg(long, default_value_t = 0.02, allow_negative_numbers = true)]
    amplitude: f64,
    /// Wave period T (s).
    #[arg(long, default_value_t = 1.5, allow_negative_numbers = true)]
    period: f64,
    /// Still-water depth h (m).
    #[arg(long, default_value_t = 0.2, allow_negative_numbers = true)]
    depth: f64,
    /// Flume length from the paddle to the end wall (m).
    #[arg(long, default_value_t = 12.0, allow_negative_numbers = true)]
    flume_length: f64,
    /// Simulated time (s); default: until the 4.5 m gauge has seen two full periods.
    #[arg(long, allow_negative_numbers = true)]
    end_time: Option<f64>,
    /// Leave out the paddle's foot (flume.paddle_foot = false), to see what it does to the wave.
    #[arg(long)]
    no_paddle_foot: bool,
    #[command(flatten)]
    solver: SolverArgs,
}

#[derive(Debug, Args)]
pub(super) struct StillWaterArgs {
    /// Water depth h (m).
    #[arg(long, default_value_t = 0.2, allow_negative_numbers = true)]
    depth: f64,
    /// Tank width (m).
    #[arg(long, default_value_t = 0.8, allow_negative_numbers = true)]
    width: f64,
    /// Simulated time (s).
    #[arg(long, default_value_t = 3.0, allow_negative_numbers = true)]
    end_time: f64,
    #[command(flatten)]
    solver: SolverArgs,
}

#[derive(Debug, Args)]
pub(super) struct DamBreakArgs {
    /// Column width a (m).
    #[arg(long, default_value_t = 0.146, allow_negative_numbers = true)]
    column_width: f64,
    /// Column height (m); default 2a.
    #[arg(long, allow_negative_numbers = true)]
    column_height: Option<f64>,
    /// Tank width (m); default 4a.
    #[arg(long, allow_negative_numbers = true)]
    width: Option<f64>,
    /// Simulated time (s). The comparison over 1 ≤ T ≤ 3 needs the front up to T = 2.98 less the
    /// shift of 0.175: 0.242 s at a = 0.146 m (it scales with √a).
    #[arg(long, default_value_t = 0.3, allow_negative_numbers = true)]
    end_time: f64,
    /// Particle spacing as a fraction of a: l0 = a / divisions (ignored when --spacing is given).
    #[arg(long, default_value_t = 45.0, allow_negative_numbers = true)]
    divisions: f64,
    #[command(flatten)]
    solver: SolverArgs,
}

/// Runs a validation case on the requested thread pool with a progress bar; prints the report as JSON
/// (and returns `None`) under `--json`, else returns it for the human summary.
pub(super) fn run_case<R: serde::Serialize + Send>(
    solver: &SolverArgs,
    end_time: f64,
    run: impl FnOnce(&mut dyn FnMut(f64)) -> overtop_mps::Result<R> + Send,
) -> Result<Option<R>> {
    let mut progress = Progress::new(end_time, solver.json);
    let report = solver
        .pool()?
        .install(|| run(&mut |t| progress.update(t)))?;
    progress.finish();
    if solver.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(None);
    }
    Ok(Some(report))
}

pub(super) fn still_water(args: StillWaterArgs) -> Result<()> {
    let params = args.solver.params(0.02)?;
    let case = StillWaterCase {
        depth: args.depth,
        width: args.width,
        end_time: args.end_time,
        ..Default::default()
    };
    let run = |progress: &mut dyn FnMut(f64)| case.run(&params, progress);
    if let Some(report) = run_case(&args.solver, case.end_time, run)? {
        println!(
            "still water: h = {} m, width = {} m, l0 = {} m, source {:?}",
            case.depth, case.width, params.particle_spacing, params.source
        );
        println!(
            "  bottom pressure mean       {:.1} Pa (ρgh = {:.1} Pa, error {:+.2} %)",
            report.bottom_pressure_mean,
            report.hydrostatic_pressure,
            100.0 * report.bottom_pressure_relative_error
        );
        println!(
            "  bottom pressure std        {:.1} Pa (gauge), {:.1} Pa (one particle)",
            report.bottom_pressure_std, report.bottom_pressure_point_std
        );
        println!(
            "  surface max deviation      {:.3} l0 (strip gauge), {:.3} l0 (top particle)",
            report.surface_max_deviation_over_l0,
            report.surface_top_particle_max_deviation / params.particle_spacing
        );
        println!("  particles lost             {}", report.particles_lost);
        println!(
            "  steps {}, wall {:.2} s",
            report.stats.steps, report.wall_seconds
        );
    }
    Ok(())
}

pub(super) fn wave(args: WaveArgs) -> Result<()> {
    let params = args.solver.params(0.02)?;
    let case = overtop_mps::validation::wave::WaveCase {
        amplitude: args.amplitude,
        period: args.period,
        depth: args.depth,
        flume_length: args.flume_length,
        end_time: args.end_time,
        paddle_foot: !args.no_paddle_foot,
        ..Default::default()
    };
    let end = case.end_time(params.gravity);
    let run = |progress: &mut dyn FnMut(f64)| case.run(&params, progress);
    let Some(r) = run_case(&args.solver, end, run)? else {
        return Ok(());
    };
    println!(
        "wave: A = {} m, T = {} s, h = {} m, flume {} m, l0 = {} m, {end:.2} s",
        case.amplitude, case.period, case.depth, case.flume_length, params.particle_spacing
    );
    println!(
        "  theory: Biesel H = {:.4} m, linear L = {:.3} m, C = {:.3} m/s (group {:.3}), \
         Ursell {:.1}: {} (solitary √(g(h+H)) = {:.3} m/s)",
        r.h_piston_theory, r.l_linear, r.c_linear, r.c_group, r.ursell, r.theory, r.c_solitary
    );
    for g in &r.gauges {
        match &g.fit {
            Some(f) => println!(
                "  x = {:4.1} m: H = {:.4} m ({:.0} % of Biesel), crest to trough {:.4} m, residual {:.4} m, 2nd harmonic {:.2}, window {:.2}–{:.2} s",
                g.x,
                f.height,
                100.0 * f.height / r.h_piston_theory,
                g.crest_to_trough.unwrap_or(f64::NAN),
                f.residual_rms,
                f.second_harmonic_ratio,
                f.from,
                f.to
            ),
            None => println!("  x = {:4.1} m: no window of a whole period", g.x),
        }
    }
    if let (Some((h0, x0)), Some((h1, x1)), Some(change)) = (r.h_first, r.h_last, r.h_change) {
        println!(
            "  H from {x0} m to {x1} m: {h0:.4} → {h1:.4} m ({:+.1} %), decay rate {:.3} ± {:.3} 1/m \
             over every gauge between ({:+.1} % from {x0} m to {x1} m)",
            100.0 * change,
            r.decay_per_metre.unwrap_or(f64::NAN),
            r.decay_standard_error.unwrap_or(f64::NAN),
            100.0 * r.h_change_fitted.unwrap_or(f64::NAN)
        );
        if let Some(c) = r.h_change_linear {
            println!(
                "  a lossless linear wave through the same windows: {:+.1} % (the measurement's own bias)",
                100.0 * c
            );
        }
        if let Some(c) = r.crest_to_trough_change {
            println!(
                "  crest-to-trough height from {x0} m to {x1} m: {:+.1} %",
                100.0 * c
            );
        }
    }
    if let (Some(hm), Some(u)) = (r.h_mean, r.ursell_measured) {
        println!(
            "  measured wave: mean H {hm:.4} m over 1–4.5 m, Ursell {u:.1}: {} theory applies (celerity {:.3} m/s; cnoidal {})",
            r.theory,
            r.c_theory,
            r.c_cnoidal
                .map_or("—".to_string(), |c| format!("{c:.3} m/s"))
        );
    }
    match (r.celerity, r.celerity_vs_linear, r.celerity_vs_theory) {
        (Some(c), Some(d), Some(dt)) => println!(
            "  celerity from the phase: {c:.3} m/s ({:+.1} % against linear theory, {:+.1} % against {})",
            100.0 * d,
            100.0 * dt,
            r.theory
        ),
        _ => println!("  celerity: not measurable (fewer than two gauges with a window)"),
    }
    println!(
        "  particles lost {}, largest Courant number {:.2}, steps {}, wall {:.1} s",
        r.particles_lost, r.stats.max_courant, r.stats.steps, r.wall_seconds
    );
    Ok(())
}

pub(super) fn dam_break(args: DamBreakArgs) -> Result<()> {
    let a = args.column_width;
    let case = DamBreakCase {
        column_width: a,
        column_height: args.column_height.unwrap_or(2.0 * a),
        width: args.width.unwrap_or(4.0 * a),
        tank_height: 2.0 * args.column_height.unwrap_or(2.0 * a),
        end_time: args.end_time,
        ..Default::default()
    };
    if args.solver.spacing.is_none() {
        anyhow::ensure!(
            args.divisions.is_finite() && args.divisions >= 1.0,
            "--divisions must be a finite number of at least 1 (l0 = a / divisions), got {}",
            args.divisions
        );
    }
    let params = args.solver.params(a / args.divisions)?;
    let run = |progress: &mut dyn FnMut(f64)| case.run(&params, progress);
    if let Some(report) = run_case(&args.solver, case.end_time, run)? {
        println!(
            "dam break: a = {a} m, l0 = {:.5} m, {} fluid particles, source {:?}",
            params.particle_spacing, report.fluid_initial, params.source
        );
        println!("  {:>6} {:>8} {:>8}", "T", "Z exp", "Z sim");
        for c in &report.comparison {
            println!(
                "  {:>6.2} {:>8.2} {:>8.3}",
                c.t_star, c.z_experiment, c.z_simulation
            );
        }
        if report.mean_relative_deviation.is_finite() {
            println!(
                "  mean relative deviation over 1 <= T <= 3: {:.2} % (numerical T shifted by {})",
                100.0 * report.mean_relative_deviation,
                report.time_shift
            );
        } else {
            let (t, t_star) = report.front.last().map_or((0.0, 0.0), |s| (s.t, s.t_star));
            println!(
                "  mean relative deviation over 1 <= T <= 3: not measured: the run ends at T = {t_star:.2} \
                 (t = {t:.3} s); the comparison needs --end-time {:.3} or more",
                case.comparison_end_time(params.gravity)
            );
        }
        if report.fitted_time_shift.is_finite() {
            println!(
                "  best-fitting shift {:.3}: deviation {:.2} % (how much a pure time offset explains)",
                report.fitted_time_shift,
                100.0 * report.deviation_at_fitted_shift
            );
        }
        println!(
            "  particles lost {}, steps {}, wall {:.2} s",
            report.particles_lost, report.stats.steps, report.wall_seconds
        );
    }
    Ok(())
}
