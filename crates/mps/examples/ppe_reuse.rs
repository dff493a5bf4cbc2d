//! Does the multigrid hierarchy of one step still precondition the systems of the steps after it?
//! Runs the study's case 8 (reflective, l = 0.6, h' = 0.05, hc = 0.04) at a chosen spacing to a
//! chosen time, keeps that step's PPE system and the next ones', and solves the system `lag` steps
//! later to 1e-6 from the step before's pressure (as the solver does) three ways: with a hierarchy
//! built for it; with the first step's hierarchy as it was, its finest aggregates carried over by
//! particle ([`MultigridWorkspace::remap_finest`]); and with those aggregates and the Galerkin
//! products redone for the later system ([`MultigridWorkspace::redo_products`], what
//! `solver.multigrid_pairing_steps` does between two pairings). Prints iterations and times (one
//! thread; the preconditioned conjugate gradient here is a plain serial one).
//! `cargo run --release -p overtop-mps --example ppe_reuse -- [spacing (m), default 0.005] [time (s), default 0.5] [lags, default 1,2,5,10,20]`

use overtop_mps::linear::{self, MultigridWorkspace, SparseSystem};

mod common;
use common::fastest;

struct Kept {
    system: SparseSystem,
    unknowns: Vec<u32>,
    /// The step before's pressure at each unknown.
    warm: Vec<f64>,
}

fn main() {
    let mut args = std::env::args().skip(1);
    let (spacing, time) = common::spacing_and_time(&mut args, 0.5);
    let lags: Vec<usize> = args.next().map_or(vec![1, 2, 5, 10, 20], |l| {
        l.split(',').map(|v| v.parse().expect("lag")).collect()
    });
    common::on_threads(1, || measure(spacing, time, &lags));
}

fn measure(spacing: f64, time: f64, lags: &[usize]) {
    let params = overtop_mps::SolverParams {
        particle_spacing: spacing,
        ..overtop_mps::SolverParams::default()
    };
    let last = *lags.iter().max().expect("a lag");
    let case = overtop_mps::bench::flume_case_8(10.0 * time + 1.0, &params);
    let mut run = overtop_mps::flume::FlumeRun::new(&case.check().expect("case")).expect("flume");
    let mut kept: Vec<Kept> = Vec::new();
    let mut before: Vec<f64> = Vec::new();
    run.run(|r| {
        let sim = r.simulation();
        let pressure = &sim.particles().pressure;
        if sim.time() >= time {
            let unknowns = sim.pressure_unknowns().to_vec();
            let warm = unknowns
                .iter()
                .map(|&i| before.get(i as usize).copied().unwrap_or(0.0))
                .collect();
            kept.push(Kept {
                system: sim.pressure_system().clone(),
                unknowns,
                warm,
            });
        }
        before.clone_from(pressure);
        kept.len() <= last
    })
    .ok(); // Cancelled once the last lag's system is kept.
    let first = &kept[0];
    println!(
        "case 8, l0 = {spacing} m, from t = {time} s: {} unknowns",
        first.system.len()
    );
    let mut frozen = MultigridWorkspace::default();
    frozen.setup(&first.system).expect("setup");
    let mut fresh = MultigridWorkspace::default();
    let setup = fastest(5, || fresh.setup(&first.system).expect("setup"));
    println!(
        "setup {:.2} ms, levels {:?}",
        1e3 * setup,
        fresh.level_sizes(&first.system)
    );
    let particles = first.unknowns.iter().copied().max().unwrap_or(0) as usize + 1;
    let mut old_unknown = vec![u32::MAX; particles.max(1)];
    for (u, &i) in first.unknowns.iter().enumerate() {
        old_unknown[i as usize] = u as u32;
    }
    for &lag in lags {
        let Some(later) = kept.get(lag) else { break };
        let old_of_new: Vec<u32> = later
            .unknowns
            .iter()
            .map(|&i| old_unknown.get(i as usize).copied().unwrap_or(u32::MAX))
            .collect();
        let new = old_of_new.iter().filter(|&&o| o == u32::MAX).count();
        fresh.setup(&later.system).expect("setup");
        let (fresh_iterations, fresh_seconds) = solve(&later.system, &later.warm, &fresh);
        let setup = fastest(5, || fresh.setup(&later.system).expect("setup"));
        let mut reused = frozen.clone();
        reused.remap_finest(&later.system, &old_of_new);
        let (reused_iterations, reused_seconds) = solve(&later.system, &later.warm, &reused);
        let products = fastest(5, || reused.redo_products(&later.system).expect("products"));
        let (redone_iterations, redone_seconds) = solve(&later.system, &later.warm, &reused);
        println!(
            "lag {lag}: {} unknowns ({new} new). Own hierarchy: setup {:.2} ms, {fresh_iterations} \
             iterations in {:.2} ms. The first step's as it was: {reused_iterations} iterations in \
             {:.2} ms. Its aggregates, products redone: {:.2} ms, {redone_iterations} iterations \
             in {:.2} ms",
            later.system.len(),
            1e3 * setup,
            1e3 * fresh_seconds,
            1e3 * reused_seconds,
            1e3 * products,
            1e3 * redone_seconds
        );
    }
}

/// Preconditioned conjugate gradient to 1e-6 (relative residual) from `start` with the W-cycle of
/// `mg`: iterations and the fastest of three solves' times.
fn solve(system: &SparseSystem, start: &[f64], mg: &MultigridWorkspace) -> (usize, f64) {
    let n = system.len();
    let mut iterations = 0;
    let seconds = fastest(3, || {
        let mut x = start.to_vec();
        let mut r = vec![0.0; n];
        system.multiply(&x, &mut r);
        for (r, b) in r.iter_mut().zip(&system.rhs) {
            *r = b - *r;
        }
        let bb = linear::dot(&system.rhs, &system.rhs).sqrt();
        let mut z = vec![0.0; n];
        mg.apply(system, &r, &mut z);
        let mut d = z.clone();
        let mut q = vec![0.0; n];
        let mut rz = linear::dot(&r, &z);
        iterations = 0;
        while linear::dot(&r, &r).sqrt() > 1e-6 * bb && iterations < 500 {
            system.multiply(&d, &mut q);
            let alpha = rz / linear::dot(&d, &q);
            for i in 0..n {
                x[i] += alpha * d[i];
                r[i] -= alpha * q[i];
            }
            mg.apply(system, &r, &mut z);
            let next = linear::dot(&r, &z);
            for i in 0..n {
                d[i] = z[i] + next / rz * d[i];
            }
            rz = next;
            iterations += 1;
        }
    });
    (iterations, seconds)
}
