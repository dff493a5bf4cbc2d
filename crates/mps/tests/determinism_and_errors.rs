//! Bit-identical results for any thread count; typed errors for bad input; no singular PPE; the run's
//! counters.

use overtop_mps::linear::{MultigridPairing, Preconditioner};
use overtop_mps::scenario::{Domain, LatticeSampler, Scenario};
use overtop_mps::validation::dam_break::DamBreakCase;
use overtop_mps::validation::still_water::StillWaterCase;
use overtop_mps::{MpsError, ParticleKind, Particles, PressureSolver, Simulation, SolverParams};

fn dam_break_state(threads: usize, solver: PressureSolver) -> Particles {
    dam_break_run(
        threads,
        30.0,
        SolverParams {
            pressure_solver: solver,
            ..Default::default()
        },
    )
}

/// The dam break at l0 = a/45 with the conjugate gradient and `preconditioner`: 4 054 unknowns,
/// enough for the conjugate gradient's team to take a second member on two threads (a/30 has
/// 1 803, below the 2 × [`overtop_mps::linear::UNKNOWNS_PER_MEMBER`] that it needs).
fn dam_break_team(threads: usize, preconditioner: Preconditioner) -> Particles {
    dam_break_run(
        threads,
        45.0,
        SolverParams {
            pressure_solver: PressureSolver::ConjugateGradient,
            pressure_preconditioner: preconditioner,
            ..Default::default()
        },
    )
}

/// The dam break's particles at 0.04 s with `params` at l0 = a / `divisions`, on `threads`
/// threads.
fn dam_break_run(threads: usize, divisions: f64, params: SolverParams) -> Particles {
    let case = DamBreakCase {
        end_time: 0.04,
        ..Default::default()
    };
    let params = SolverParams {
        particle_spacing: case.column_width / divisions,
        ..params
    };
    on_threads(threads, || {
        let params = params.check().unwrap();
        let mut sim = Simulation::new(case.scenario(&params).unwrap(), params).unwrap();
        sim.run_until(case.end_time, |_| true).unwrap();
        println!(
            "{threads} thread(s): {} steps, {} unknowns",
            sim.stats().steps,
            sim.pressure_unknowns().len()
        );
        sim.particles().clone()
    })
}

/// Runs `work` on a fresh rayon pool of `threads` threads.
fn on_threads<R: Send>(threads: usize, work: impl FnOnce() -> R + Send) -> R {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(work)
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn results_are_bit_identical_on_one_and_two_threads() {
    let one = dam_break_state(1, PressureSolver::ConjugateGradient);
    let two = dam_break_state(2, PressureSolver::ConjugateGradient);
    assert_eq!(bits(&one.x), bits(&two.x));
    assert_eq!(bits(&one.y), bits(&two.y));
    assert_eq!(bits(&one.vx), bits(&two.vx));
    assert_eq!(bits(&one.pressure), bits(&two.pressure));
    // The run did something: the column has started to collapse.
    assert!(one.vx.iter().any(|&v| v > 0.1));
}

#[test]
fn envelope_and_auto_solvers_are_bit_identical_on_one_and_two_threads() {
    for solver in [PressureSolver::Envelope, PressureSolver::Auto] {
        let one = dam_break_state(1, solver);
        let two = dam_break_state(2, solver);
        assert_eq!(bits(&one.x), bits(&two.x), "{solver:?}");
        assert_eq!(bits(&one.pressure), bits(&two.pressure), "{solver:?}");
    }
}

#[test]
fn every_preconditioner_is_bit_identical_on_one_and_two_threads() {
    for preconditioner in [
        Preconditioner::Jacobi,
        Preconditioner::BlockIncompleteCholesky,
        Preconditioner::Multigrid,
    ] {
        let one = dam_break_team(1, preconditioner);
        let two = dam_break_team(2, preconditioner);
        assert_eq!(bits(&one.x), bits(&two.x), "{preconditioner:?}");
        assert_eq!(
            bits(&one.pressure),
            bits(&two.pressure),
            "{preconditioner:?}"
        );
    }
}

/// The dam break at l0 = a/45 with the conjugate gradient and the multigrid as `change` sets it
/// up: the same bits on one and two threads (at a/45 the conjugate gradient's team has two
/// members, which share the products), and other bits than the default multigrid's, as another
/// preconditioner gives.
fn assert_multigrid_variant_is_bit_identical(change: impl Fn(&mut SolverParams)) {
    let mut params = SolverParams {
        pressure_solver: PressureSolver::ConjugateGradient,
        ..Default::default()
    };
    change(&mut params);
    let (one, two) = (
        dam_break_run(1, 45.0, params.clone()),
        dam_break_run(2, 45.0, params),
    );
    assert_eq!(bits(&one.x), bits(&two.x));
    assert_eq!(bits(&one.pressure), bits(&two.pressure));
    let default = dam_break_team(1, Preconditioner::Multigrid);
    assert_ne!(bits(&one.pressure), bits(&default.pressure));
}

#[test]
fn a_carried_multigrid_hierarchy_is_bit_identical_on_one_and_two_threads() {
    assert_multigrid_variant_is_bit_identical(|p| p.multigrid_pairing_steps = 10);
}

#[test]
fn the_fewest_options_pairing_is_bit_identical_on_one_and_two_threads() {
    assert_multigrid_variant_is_bit_identical(|p| {
        p.multigrid_pairing = MultigridPairing::FewestOptions;
    });
}

#[test]
fn a_storage_sorted_by_place_is_bit_identical_on_one_and_two_threads() {
    assert_multigrid_variant_is_bit_identical(|p| p.reorder_steps = 7);
}

/// Largest distance (m) between the same particles (by id) of two runs.
fn largest_move_by_id(a: &Particles, b: &Particles) -> f64 {
    let mut at = vec![[f64::NAN; 2]; b.len()];
    for k in 0..b.len() {
        at[b.id[k] as usize] = [b.x[k], b.y[k]];
    }
    (0..a.len())
        .map(|k| {
            let [x, y] = at[a.id[k] as usize];
            (a.x[k] - x).hypot(a.y[k] - y)
        })
        .fold(0.0, f64::max)
}

/// Sorting the storage changes the order of the sums, nothing else: after 0.04 s of the dam break
/// (sorted every 7 steps), every particle is where the unsorted run has it, to round-off with a
/// direct solver and to the solver's tolerance with the conjugate gradient (whose multigrid pairs
/// the unknowns in the new order). A particle given another's state would be l0 away.
#[test]
fn sorting_the_storage_by_place_moves_no_particle() {
    for (solver, bound) in [
        (PressureSolver::Envelope, 1e-12),
        (PressureSolver::ConjugateGradient, 1e-8),
    ] {
        let run = |reorder_steps| {
            let params = SolverParams {
                pressure_solver: solver,
                reorder_steps,
                ..Default::default()
            };
            dam_break_run(1, 45.0, params)
        };
        let (unsorted, sorted) = (run(0), run(7));
        assert_ne!(unsorted.id, sorted.id, "the sort renumbered the particles");
        let worst = largest_move_by_id(&sorted, &unsorted);
        println!("{solver:?}: largest distance sorted vs unsorted after 0.04 s: {worst:e} m");
        assert!(worst < bound, "{solver:?}: {worst:e} m");
    }
}

#[test]
fn cholesky_and_conjugate_gradient_give_the_same_flow() {
    let cg = dam_break_state(2, PressureSolver::ConjugateGradient);
    let direct = dam_break_state(2, PressureSolver::Cholesky);
    let envelope = dam_break_state(2, PressureSolver::Envelope);
    let worst_envelope = envelope
        .x
        .iter()
        .zip(&direct.x)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    println!(
        "largest position difference envelope vs faer Cholesky after 0.04 s: {worst_envelope:e} m"
    );
    assert!(worst_envelope < 1e-9, "{worst_envelope:e}");
    let worst =
        cg.x.iter()
            .zip(&direct.x)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
    println!("largest position difference CG vs Cholesky after 0.04 s: {worst:e} m");
    assert!(worst < 1e-6, "{worst:e}");
}

#[test]
fn bad_parameters_are_typed_errors_that_name_the_field() {
    let case = DamBreakCase::default();
    for (params, field) in [
        (
            SolverParams {
                particle_spacing: 0.0,
                ..Default::default()
            },
            "particle_spacing",
        ),
        (
            SolverParams {
                particle_spacing: f64::NAN,
                ..Default::default()
            },
            "particle_spacing",
        ),
        (
            SolverParams {
                radius_gradient: 0.5,
                ..Default::default()
            },
            "radius_gradient",
        ),
        (
            SolverParams {
                courant: -1.0,
                ..Default::default()
            },
            "courant",
        ),
        (
            SolverParams {
                particle_spacing: 1e-4 * 1.01,
                ..Default::default()
            },
            "particle_spacing",
        ),
        (
            SolverParams {
                multigrid_pairing_steps: 0,
                ..Default::default()
            },
            "multigrid_pairing_steps",
        ),
        (
            SolverParams {
                reorder_steps: 2_000_000,
                ..Default::default()
            },
            "reorder_steps",
        ),
    ] {
        let checked = params.check().and_then(|params| {
            let scenario = case.scenario(&params)?;
            Simulation::new(scenario, params)
        });
        match checked {
            Err(MpsError::InvalidParameter { name, message }) => {
                println!("{name}: {message}");
                assert_eq!(name, field);
            }
            other => panic!("expected an error naming {field}, got {other:?}"),
        }
    }
    // A spacing so fine that the lattice alone would pass the cap is refused before allocation.
    let tiny = SolverParams {
        particle_spacing: 1.01e-4,
        ..Default::default()
    };
    match case.scenario(&tiny.check().unwrap()) {
        Err(MpsError::InvalidParameter { name, message }) => {
            assert_eq!(name, "particle_spacing");
            assert!(message.contains("cap"), "{message}");
        }
        other => panic!(
            "expected the particle cap, got {:?}",
            other.map(|s| s.particles.len())
        ),
    }
    let empty = Scenario {
        particles: Particles::new(),
        domain: Domain {
            x_min: 0.0,
            x_max: 1.0,
            y_min: 0.0,
            y_max: 1.0,
        },
        motions: Vec::new(),
    };
    assert!(matches!(
        Simulation::new(empty, SolverParams::default().check().unwrap()),
        Err(MpsError::InvalidScenario(_))
    ));
}

/// The validation cases refuse what they could not measure, naming the field the command line sets
/// and the bound, instead of running into an internal field or a missing gauge.
#[test]
fn the_validation_cases_refuse_what_they_cannot_measure_naming_the_field() {
    let expect = |outcome: overtop_mps::Result<Scenario>, field: &str, mentions: &str| match outcome
    {
        Err(MpsError::InvalidParameter { name, message }) => {
            println!("{name}: {message}");
            assert_eq!(name, field);
            assert!(message.contains(mentions), "{message}");
        }
        other => panic!(
            "expected an error naming {field}, got {:?}",
            other.map(|s| s.particles.len())
        ),
    };
    let params = SolverParams::default().check().unwrap();
    let narrow = StillWaterCase {
        width: 0.05,
        ..Default::default()
    };
    expect(
        narrow.scenario(&params),
        "width",
        "surface_strip_width = 0.1",
    );
    let short = StillWaterCase {
        end_time: 0.5,
        ..Default::default()
    };
    expect(short.scenario(&params), "end_time", "sample_after = 1");
    // Three columns of 0.3 m: fluid, but no wall particle under the bottom gauge.
    let coarse = SolverParams {
        particle_spacing: 0.3,
        ..Default::default()
    }
    .check()
    .unwrap();
    expect(
        StillWaterCase::default().scenario(&coarse),
        "particle_spacing",
        "gives 3 × 1",
    );
    // Four columns are enough for the gauges: the case runs.
    let four = SolverParams {
        particle_spacing: 0.2,
        ..Default::default()
    };
    let report = StillWaterCase {
        end_time: 1.1,
        ..Default::default()
    }
    .run(&four, |_| {})
    .expect("four columns measure");
    assert!(report.bottom_pressure_mean.is_finite());
    let flat = DamBreakCase {
        column_height: 0.001,
        ..Default::default()
    };
    let spacing = SolverParams {
        particle_spacing: flat.column_width / 45.0,
        ..Default::default()
    }
    .check()
    .unwrap();
    expect(
        flat.scenario(&spacing),
        "particle_spacing",
        "0.146 m × 0.001 m",
    );
}

/// A closed box brim-full of water has no free surface: without compressibility the PPE would be
/// singular. The floating-cluster regularisation must keep it solvable.
#[test]
fn a_box_without_free_surface_does_not_make_the_pressure_singular() {
    let params = SolverParams {
        compressibility: 0.0,
        ..Default::default()
    };
    let l0 = params.particle_spacing;
    let sampler = LatticeSampler {
        l0,
        re_max: params.re_max(),
    };
    let mut particles = Particles::new();
    let (w, h) = (0.2, 0.2);
    sampler.sample(
        &mut particles,
        (-3, 13),
        (-3, 13),
        |x, y| {
            let inside = x > 1e-9 && x < w - 1e-9 && y > 1e-9 && y < h - 1e-9;
            if inside {
                None
            } else {
                let dx = (-x).max(x - w).max(0.0);
                let dy = (-y).max(y - h).max(0.0);
                Some((dx * dx + dy * dy).sqrt())
            }
        },
        |_, _| true,
        0,
    );
    let domain = Domain {
        x_min: -1.0,
        x_max: 1.0,
        y_min: -1.0,
        y_max: 1.0,
    };
    let mut sim = Simulation::new(
        Scenario {
            particles,
            domain,
            motions: Vec::new(),
        },
        params.check().unwrap(),
    )
    .unwrap();
    for _ in 0..20 {
        sim.step().unwrap();
    }
    let p = sim.particles();
    let fluid_surface = (0..p.len())
        .filter(|&i| p.kind[i] == ParticleKind::Fluid && sim.surface()[i])
        .count();
    println!(
        "fluid surface particles: {fluid_surface}, max pressure {:.1} Pa",
        p.pressure.iter().cloned().fold(0.0, f64::max)
    );
    assert!(p.pressure.iter().all(|q| q.is_finite()));
}

#[test]
fn the_largest_courant_number_is_that_of_the_fastest_fluid_particle_after_any_step() {
    let case = DamBreakCase::default();
    let l0 = case.column_width / 20.0;
    let dt = 1.0e-3;
    let params = SolverParams {
        particle_spacing: l0,
        dt_fixed: Some(dt),
        ..Default::default()
    };
    let params = params.check().unwrap();
    let mut sim = Simulation::new(case.scenario(&params).unwrap(), params).unwrap();
    let (mut expected, mut expected_time) = (0.0f64, 0.0);
    for _ in 0..60 {
        sim.step().unwrap();
        let p = sim.particles();
        let fastest = (0..p.len())
            .filter(|&i| p.kind[i] == ParticleKind::Fluid)
            .map(|i| p.vx[i].hypot(p.vy[i]))
            .fold(0.0, f64::max);
        let courant = fastest * dt / l0;
        if courant > expected {
            (expected, expected_time) = (courant, sim.time());
        }
        let stats = sim.stats();
        assert!(
            (stats.max_courant - expected).abs() <= 1e-12 * expected,
            "{} against {expected}",
            stats.max_courant
        );
        assert_eq!(stats.max_courant_time, expected_time);
    }
    println!("largest Courant number {expected:.3} at t = {expected_time:.3} s");
    // The collapsing column has accelerated (0.17 at 60 ms with Δt = 1 ms and l0 = a/20).
    assert!(expected > 0.1, "{expected}");
}

/// With `courant_limit`, no step ends above it: the dam break with the limit at the Courant
/// target itself (0.2) ends every step at or below 0.2, taking some again with half the Δt,
/// where without a limit its steps end above 0.2 (the column accelerates within a step); on one
/// and two threads alike.
#[test]
fn no_step_ends_above_the_courant_limit() {
    let case = DamBreakCase {
        end_time: 0.2,
        ..Default::default()
    };
    let run = |limit: Option<f64>, threads: usize| {
        let params = SolverParams {
            particle_spacing: case.column_width / 20.0,
            courant_limit: limit,
            ..Default::default()
        };
        on_threads(threads, || {
            let params = params.check().unwrap();
            let mut sim = Simulation::new(case.scenario(&params).unwrap(), params).unwrap();
            sim.run_until(case.end_time, |_| true).unwrap();
            (sim.stats(), sim.particles().clone())
        })
    };
    let (free, _) = run(None, 1);
    let (limited, state) = run(Some(0.2), 1);
    println!(
        "without a limit: largest Courant number {:.4} in {} steps; with 0.2: {:.4} in {} steps, {} redone",
        free.max_courant, free.steps, limited.max_courant, limited.steps, limited.redone_steps
    );
    assert!(free.max_courant > 0.2 && free.redone_steps == 0);
    assert!(limited.max_courant <= 0.2, "{}", limited.max_courant);
    assert!(limited.redone_steps > 0);
    let (_, two) = run(Some(0.2), 2);
    assert_eq!(bits(&state.x), bits(&two.x));
    assert_eq!(bits(&state.vy), bits(&two.vy));
}

/// The absorbing paddle steers from a gauge read between steps, and the per-wave measurement
/// cuts the run by the entries' phase: both serial, so an absorbing, wave-by-wave flume run is
/// bit-identical on one and two threads too (6.6 s of a 3 m flume at l0 = 0.025 m).
#[test]
fn an_absorbing_flume_is_bit_identical_on_one_and_two_threads() {
    use overtop_mps::flume::{FlumeCase, FlumeRun};
    let case: FlumeCase = serde_json::from_str(
        r#"{"wave": {"amplitude": 0.05, "period": 1.2, "absorption": true},
            "flume": {"length": 3, "breakwater_x": 1.5},
            "breakwater": {"kind": "reflective", "crest_height": 0.02, "toe_depth": 0.05, "slope_length": 0.4},
            "solver": {"particle_spacing": 0.025, "end_time": 6.6},
            "measurement": {"waves": 2}}"#,
    )
    .unwrap();
    let run = |threads| {
        on_threads(threads, || {
            let mut run = FlumeRun::new(&case.clone().check().unwrap()).unwrap();
            run.run(|_| true).unwrap();
            let mut result = serde_json::to_value(run.result()).unwrap();
            for volatile in [
                "wall_seconds",
                "particle_steps_per_second",
                "stage_seconds",
                "threads",
            ] {
                result["run"][volatile] = serde_json::Value::Null;
            }
            (
                bits(&run.series().paddle),
                bits(&run.simulation().particles().x),
                result,
            )
        })
    };
    let (one, two) = (run(1), run(2));
    assert_eq!(one.0, two.0, "the paddle's motion");
    assert_eq!(one.1, two.1, "the particles");
    assert_eq!(one.2, two.2, "the results");
    let absorption = &one.2["waves"]["absorption"];
    assert!(
        absorption["largest_correction"].as_f64().unwrap() > 0.0,
        "{absorption}"
    );
}

/// One particle cap, named one way (issue 19, item 1): a flume spec too fine for the cap is
/// refused on its estimate before anything is sampled, and the error names the RunSpec's
/// dotted path, as the same guard in `Simulation::new` names the bare setting.
#[test]
fn the_particle_cap_names_the_spacing_as_the_spec_does() {
    use overtop_mps::flume::FlumeCase;
    let mut case: FlumeCase =
        serde_json::from_str(r#"{"wave": {"case": 8}, "solver": {"particle_spacing": 0.02}}"#)
            .unwrap();
    case.solver.params.particle_spacing = 0.0007;
    let refused = |e: MpsError| match e {
        MpsError::InvalidParameter { name, message } => (name, message),
        other => panic!("expected the particle cap, got {other:?}"),
    };
    // The case's check refuses it, before any particle is sampled: no flume can be built.
    let (name, message) = match case.check() {
        Ok(_) => panic!("a flume over the particle cap passed its check"),
        Err(e) => refused(e),
    };
    assert_eq!(name, "solver.particle_spacing");
    assert!(message.contains("cap of 2000000"), "{message}");
    let (name, message) =
        refused(overtop_mps::params::check_particle_count(2.5e6, 0.0007).unwrap_err());
    assert_eq!(name, "particle_spacing");
    assert!(message.contains("2500000 particles"), "{message}");
}
