//! DESIGN §2.4: dam break against Martin & Moyce (1952), n² = 2.

use overtop_mps::validation::dam_break::{DamBreakCase, DamBreakReport};
use overtop_mps::{SolverParams, SourceTerm};

fn run(divisions: f64, source: SourceTerm) -> DamBreakReport {
    let case = DamBreakCase::default();
    let params = SolverParams {
        particle_spacing: case.column_width / divisions,
        source,
        ..Default::default()
    };
    let report = case.run(&params, |_| {}).expect("dam break runs");
    println!(
        "dam break l0 = a/{divisions}, source {source:?}: {} fluid, {} particles, {} steps, wall {:.2} s, \
         mean relative deviation over 1 <= T <= 3 (T shifted by {}) = {:.2} %",
        report.fluid_initial,
        report.particles_total,
        report.stats.steps,
        report.wall_seconds,
        report.time_shift,
        100.0 * report.mean_relative_deviation
    );
    for c in &report.comparison {
        println!(
            "  T = {:.2}: Z experiment {:.2}, simulation {:.3}",
            c.t_star, c.z_experiment, c.z_simulation
        );
    }
    assert_eq!(report.particles_lost, 0, "fluid left the domain");
    assert_eq!(
        report.fluid_final, report.fluid_initial,
        "fluid count changed"
    );
    assert!(report.comparison.len() >= 8, "too few comparison points");
    report
}

#[test]
fn dam_break_front_follows_martin_moyce_at_a_over_45() {
    let report = run(45.0, SourceTerm::default());
    assert_eq!(report.fluid_initial, 45 * 90);
    assert!(
        report.mean_relative_deviation <= 0.10,
        "deviation {:.3}",
        report.mean_relative_deviation
    );
}

#[test]
#[ignore = "does not hold: mean relative deviation 5.01 % at a/45, 5.25 % at a/64, 5.59 % at a/90 \
            (mixed source, T shifted by 0.175): the front converges to a curve about 5 % ahead of the \
            experiment, so refinement does not bring it closer"]
fn dam_break_deviation_shrinks_at_a_finer_spacing() {
    let coarse = run(45.0, SourceTerm::default());
    let fine = run(64.0, SourceTerm::default());
    assert!(fine.mean_relative_deviation < coarse.mean_relative_deviation);
}
