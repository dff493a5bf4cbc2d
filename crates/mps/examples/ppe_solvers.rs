//! Times the pressure solvers on a real PPE system: the dam-break benchmark's matrix at a chosen time.
//! `cargo run --release -p overtop-mps --example ppe_solvers -- [time (s), default 0.1] [threads, default 1]`
//! Every time printed is the fastest of several repeats (the machine's noise only ever adds).

use std::time::Instant;

use overtop_mps::bench::BenchCase;
use overtop_mps::linear::{self, CgWorkspace, MultigridWorkspace, Preconditioner};
use overtop_mps::{Simulation, SolverParams};

mod common;
use common::fastest;

fn main() {
    let mut args = std::env::args().skip(1);
    let time: f64 = args.next().map_or(0.1, |t| t.parse().expect("time (s)"));
    let threads: usize = args.next().map_or(1, |t| t.parse().expect("threads"));
    common::on_threads(threads, || {
        region_cost();
        measure(time);
        measure_flume(2.0);
    });
}

/// The envelope solver on the flume's matrix (case 8, reflective breakwater) after `time` seconds.
fn measure_flume(time: f64) {
    let case = overtop_mps::bench::flume_case_8(time, &SolverParams::default());
    let mut run = overtop_mps::flume::FlumeRun::new(&case.check().expect("case")).expect("flume");
    run.run(|_| true).expect("run");
    time_envelope(&format!("flume at t = {time} s"), run.simulation());
}

/// Times the envelope solver on the last PPE system of `sim`.
fn time_envelope(label: &str, sim: &Simulation) {
    let system = sim.pressure_system();
    let p = sim.particles();
    let unknowns = sim.pressure_unknowns();
    let key_x: Vec<f64> = unknowns.iter().map(|&i| p.x[i as usize]).collect();
    let key_y: Vec<f64> = unknowns.iter().map(|&i| p.y[i as usize]).collect();
    let mut envelope = linear::EnvelopeWorkspace::default();
    let mut work = 0.0;
    let analyse = fastest(20, || work = envelope.analyse(system, &key_x, &key_y));
    let mut x = vec![0.0; system.len()];
    let factor = fastest(20, || {
        envelope.factor_and_solve(system, &mut x).expect("factor")
    });
    println!(
        "{label}: envelope over {} unknowns, Σb² = {work:.3e}: analyse {:.1} µs, factor and solve {:.1} µs",
        system.len(),
        1e6 * analyse,
        1e6 * factor
    );
    let mut split = linear::SplitEnvelopeWorkspace::default();
    let analyse = fastest(20, || work = split.analyse(system, &key_x, &key_y));
    let mut y = vec![0.0; system.len()];
    let factor = fastest(20, || split.factor(system).expect("factor"));
    let solve = fastest(20, || split.solve(system, &mut y));
    let scale = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let difference = x
        .iter()
        .zip(&y)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    println!(
        "{label}: two slabs and a border of {:?} unknowns (slabs' Σb² {:.3e}, {:.3e}), work {work:.3e}: analyse \
         {:.1} µs, factor {:.1} µs, solve {:.1} µs; largest difference from the single envelope {:.1e} of the \
         largest |x|",
        split.sizes(),
        split.slab_work()[0],
        split.slab_work()[1],
        1e6 * analyse,
        1e6 * factor,
        1e6 * solve,
        difference / scale
    );
}

fn measure(time: f64) {
    let bench = BenchCase::default();
    let (case, params) = bench.dam_break(&SolverParams::default());
    let params = params.check().expect("scenario");
    let mut sim = Simulation::new(case.scenario(&params).expect("scenario"), params).expect("sim");
    sim.run_until(time, |_| true).expect("run");
    let p = sim.particles();
    let active: Vec<bool> = p.kind.iter().map(|k| k.is_active()).collect();
    let mut list = overtop_mps::neighbours::NeighbourList::default();
    let radius = sim.params().re_max();
    let search = fastest(50, || list.rebuild(&p.x, &p.y, &active, radius));
    println!(
        "neighbour search: {:.1} µs for {} particles, {} pairs",
        1e6 * search,
        p.len(),
        list.indices.len()
    );
    time_envelope(&format!("dam break at t = {time} s"), &sim);
    let system = sim.pressure_system().clone();
    let n = system.len();
    println!(
        "t = {time} s: {n} unknowns, {} off-diagonal entries",
        system.columns.len()
    );
    for preconditioner in [
        Preconditioner::Jacobi,
        Preconditioner::BlockIncompleteCholesky,
        Preconditioner::Multigrid,
    ] {
        let mut work = CgWorkspace::default();
        let mut iterations = 0;
        let seconds = fastest(20, || {
            let mut x = vec![0.0; n];
            iterations =
                linear::conjugate_gradient(&system, &mut x, 1e-8, 5000, preconditioner, &mut work)
                    .expect("solve")
                    .iterations;
        });
        println!(
            "{preconditioner:?}: {iterations} iterations from zero to 1e-8, {:.3} ms",
            1e3 * seconds
        );
    }
    let x = vec![1.0; n];
    let mut y = vec![0.0; n];
    let matvec = fastest(200, || system.multiply(&x, &mut y));
    println!("matvec {:.1} µs", 1e6 * matvec);
    let mut mg = MultigridWorkspace::default();
    let setup = fastest(50, || mg.setup(&system).expect("setup"));
    println!(
        "multigrid setup {:.1} µs, levels {:?} with {:?} off-diagonal entries, coarsest factor {} entries",
        1e6 * setup,
        mg.level_sizes(&system),
        mg.level_entries(&system),
        mg.coarsest_factor_entries()
    );
    let cycle = fastest(200, || mg.apply(&system, &x, &mut y));
    println!(
        "multigrid W-cycle {:.1} µs = {:.1} matvecs",
        1e6 * cycle,
        cycle / matvec
    );
}

fn region_cost() {
    use rayon::prelude::*;
    let mut v = vec![1.0f64; 4096];
    let t = fastest(5, || {
        for _ in 0..10_000 {
            v.par_chunks_mut(256).for_each(|c| c[0] += 1.0);
        }
    });
    println!("empty parallel region: {:.2} µs", t / 10_000.0 * 1e6);
    // A loop of one 20 µs task per thread, straight after another loop or after serial work: an
    // idle rayon thread falls asleep within tens of µs, and the caller then starts alone.
    let busy = |d: std::time::Duration| {
        let started = Instant::now();
        while started.elapsed() < d {
            std::hint::spin_loop();
        }
    };
    let threads = rayon::current_num_threads();
    let mut tasks = vec![0u8; threads];
    for gap in [0u64, 10, 30, 100, 1000] {
        let repeats = 1000;
        let mut total = 0.0;
        for _ in 0..repeats {
            busy(std::time::Duration::from_micros(gap));
            let started = Instant::now();
            tasks
                .par_iter_mut()
                .for_each(|_| busy(std::time::Duration::from_micros(20)));
            total += started.elapsed().as_secs_f64();
        }
        let mut kept_awake = 0.0;
        for _ in 0..repeats {
            overtop_mps::parallel::serial(|| busy(std::time::Duration::from_micros(gap)));
            let started = Instant::now();
            tasks
                .par_iter_mut()
                .for_each(|_| busy(std::time::Duration::from_micros(20)));
            kept_awake += started.elapsed().as_secs_f64();
        }
        println!(
            "loop of {threads} × 20 µs tasks after {gap} µs of serial work: {:.1} µs \
             ({:.1} µs with the serial work in parallel::serial)",
            total / repeats as f64 * 1e6,
            kept_awake / repeats as f64 * 1e6
        );
    }
}
