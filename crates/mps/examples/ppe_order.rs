//! How the numbering of the PPE's unknowns changes the multigrid's conjugate gradient: the system
//! of case 8 (reflective, l = 0.6, h' = 0.05, hc = 0.04) at a chosen spacing and time, or the dam
//! break's (`--dam-break`), permuted symmetrically into several orders and solved from zero to
//! 1e-6 and 1e-8. The pairwise aggregation visits rows in index order, so the aggregates, and with
//! them the iterations, follow the numbering; the simulation numbers the unknowns in the
//! particles' order (rows of the lattice along the flume). What this showed, and why numbering
//! by columns was not taken, is in `docs/performance.md` ("Numbering the unknowns by columns").
//! `cargo run --release -p overtop-mps --example ppe_order -- [spacing (m), default 0.005] [time (s), default 0.3] [--dam-break]`
//! Every time printed is the fastest of five solves.

use overtop_mps::linear::{self, CgWorkspace, MultigridWorkspace, Preconditioner, SparseSystem};
use overtop_mps::{Simulation, SolverParams};

mod common;
use common::fastest;

/// P A Pᵀ for the order `order` (row k of the result is row `order[k]` of `system`).
fn permuted(system: &SparseSystem, order: &[usize]) -> SparseSystem {
    let mut new_of = vec![0u32; system.len()];
    for (new, &old) in order.iter().enumerate() {
        new_of[old] = new as u32;
    }
    let mut out = SparseSystem::default();
    out.row_offsets.push(0);
    for &old in order {
        let range = system.row_offsets[old] as usize..system.row_offsets[old + 1] as usize;
        let mut row: Vec<(u32, f64)> = system.columns[range.clone()]
            .iter()
            .zip(&system.values[range])
            .map(|(&j, &v)| (new_of[j as usize], v))
            .collect();
        row.sort_by_key(|e| e.0);
        out.columns.extend(row.iter().map(|e| e.0));
        out.values.extend(row.iter().map(|e| e.1));
        out.row_offsets.push(out.columns.len() as u32);
        out.diagonal.push(system.diagonal[old]);
        out.rhs.push(system.rhs[old]);
    }
    out
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dam_break = args.iter().any(|a| a == "--dam-break");
    let mut numbers = args.iter().filter(|a| !a.starts_with("--")).cloned();
    let (spacing, time) = common::spacing_and_time(&mut numbers, 0.3);
    let (mut tank, mut flume) = (None, None);
    let sim: &Simulation = if dam_break {
        let bench = overtop_mps::bench::BenchCase::default();
        let (case, params) = bench.dam_break(&SolverParams::default());
        let params = params.check().expect("settings");
        let sim = tank.insert(
            Simulation::new(case.scenario(&params).expect("scenario"), params).expect("sim"),
        );
        sim.run_until(time, |_| true).expect("run");
        sim
    } else {
        let params = SolverParams {
            particle_spacing: spacing,
            ..SolverParams::default()
        };
        let case = overtop_mps::bench::flume_case_8(time, &params);
        let run = flume.insert(
            overtop_mps::flume::FlumeRun::new(&case.check().expect("case")).expect("flume"),
        );
        run.run(|_| true).expect("run");
        run.simulation()
    };
    let l0 = sim.params().particle_spacing;
    let system = sim.pressure_system();
    let p = sim.particles();
    let n = system.len();
    // The positions of the unknowns on the lattice, in spacings.
    let lattice = |c: f64| (c / l0).round() as i64;
    let (xs, ys): (Vec<i64>, Vec<i64>) = sim
        .pressure_unknowns()
        .iter()
        .map(|&i| (lattice(p.x[i as usize]), lattice(p.y[i as usize])))
        .unzip();
    println!(
        "{}, l0 = {l0} m, t = {:.3} s: {n} unknowns (in the order the simulation assembled them)",
        if dam_break { "dam break" } else { "case 8" },
        sim.time()
    );
    let assembled: Vec<usize> = (0..n).collect();
    let mut x_major = assembled.clone();
    x_major.sort_by_key(|&i| (xs[i], ys[i]));
    let mut y_major = assembled.clone();
    y_major.sort_by_key(|&i| (ys[i], xs[i]));
    let mut cells = assembled.clone();
    cells.sort_by_key(|&i| (xs[i].div_euclid(3), ys[i], xs[i]));
    for (name, order) in [
        ("as assembled", &assembled),
        ("columns (x, then y)", &x_major),
        ("rows (y, then x)", &y_major),
        ("strips 3 l0 wide, by rows", &cells),
    ] {
        let s = permuted(system, order);
        let mut mg = MultigridWorkspace::default();
        mg.setup(&s).expect("setup");
        for tolerance in [1e-6, 1e-8] {
            let mut work = CgWorkspace::default();
            let mut iterations = 0;
            let seconds = fastest(5, || {
                let mut x = vec![0.0; n];
                iterations = linear::conjugate_gradient(
                    &s,
                    &mut x,
                    tolerance,
                    5000,
                    Preconditioner::Multigrid,
                    &mut work,
                )
                .expect("solve")
                .iterations;
            });
            println!(
                "{name:>26}: to {tolerance:.0e} from zero {iterations} iterations, {:.2} ms; levels {:?}",
                1e3 * seconds,
                mg.level_sizes(&s)
            );
        }
    }
}
