//! The selectable schemes of `solver.numerics` (issue 15) and replicates (`solver.replicate`):
//! the defaults stay out of the serialised settings, a replicate moves the fluid by round-off
//! only, and the options pass still water and the dam break.

use overtop_mps::params::REPLICATE_PERTURBATION;
use overtop_mps::validation::dam_break::DamBreakCase;
use overtop_mps::validation::still_water::StillWaterCase;
use overtop_mps::{
    Divergence, Laplacian, Numerics, ParticleKind, PressureGradient, Shifting, Simulation,
    SolverParams,
};

/// `numerics.8`'s scheme with `numerics` changed (its guard, 0.5 l0, and its minimum at full
/// weight unless `numerics` sets them): the options measured before `numerics.9`, as they were.
fn before_numerics_9(numerics: Numerics) -> SolverParams {
    SolverParams {
        numerics,
        ..SolverParams::numerics_8()
    }
}

/// `numerics.8`'s scheme.
fn numerics_8() -> Numerics {
    SolverParams::numerics_8().numerics
}

/// Fickian shifting (A = 0.2) on `numerics.6`'s gradient, as it was measured.
fn shifting() -> Numerics {
    Numerics {
        pressure_gradient: PressureGradient::Minimum,
        shifting: Shifting::Fickian,
        shifting_coefficient: 0.2,
        ..numerics_8()
    }
}

/// The default scheme and replicate 0 are left out of the serialised settings, so a spec that
/// leaves them out keeps its canonical JSON; any other value is written and read back.
#[test]
fn default_numerics_and_replicate_leave_the_settings_as_they_were() {
    let json = serde_json::to_value(SolverParams::default()).unwrap();
    let keys = json.as_object().unwrap();
    assert!(!keys.contains_key("numerics") && !keys.contains_key("replicate"));
    let chosen = SolverParams {
        numerics: shifting(),
        replicate: 3,
        ..Default::default()
    };
    let text = serde_json::to_string(&chosen).unwrap();
    assert!(text.contains("\"shifting\":\"fickian\"") && text.contains("\"replicate\":3"));
    assert_eq!(serde_json::from_str::<SolverParams>(&text).unwrap(), chosen);
    // The Laplacian, added later, is left out while standard, so the schemes stored before it
    // keep their canonical JSON; the higher-order one is written.
    assert!(!text.contains(r#""laplacian""#), "{text}");
    let higher = SolverParams {
        numerics: Numerics {
            laplacian: Laplacian::HigherOrder,
            ..Default::default()
        },
        ..Default::default()
    };
    let text = serde_json::to_string(&higher).unwrap();
    assert!(text.contains(r#""laplacian":"higher_order""#), "{text}");
    assert_eq!(serde_json::from_str::<SolverParams>(&text).unwrap(), higher);
    // As is the divergence, added after it; the corrective matrix's is written, and refused
    // with the `pnd` source, which has no divergence.
    assert!(!text.contains(r#""divergence""#), "{text}");
    let corrected = SolverParams {
        numerics: Numerics {
            divergence: Divergence::CorrectiveMatrix,
            ..Default::default()
        },
        ..Default::default()
    };
    let text = serde_json::to_string(&corrected).unwrap();
    assert!(
        text.contains(r#""divergence":"corrective_matrix""#),
        "{text}"
    );
    assert_eq!(
        serde_json::from_str::<SolverParams>(&text).unwrap(),
        corrected
    );
    corrected.validate().unwrap();
    let pnd = SolverParams {
        source: overtop_mps::SourceTerm::Pnd,
        ..corrected
    };
    let err = pnd.validate().unwrap_err().to_string();
    assert!(
        err.contains("numerics.divergence") && err.contains("mixed"),
        "{err}"
    );
    // And the minimum pressure's weight, 0.3 from `numerics.9`: another blend is written, as are
    // `numerics.8`'s full weight and its θ everywhere, so that they round-trip; θ is refused
    // outside [0, 1], and the CMPS gradient, whose pair term has its own reference, ignores it.
    assert!(!default_text_of_numerics().contains("minimum_weight"));
    assert!(!default_text_of_numerics().contains("full_minimum_at_walls"));
    let blended = SolverParams {
        numerics: Numerics {
            minimum_weight: 0.5,
            ..Default::default()
        },
        ..Default::default()
    };
    let text = serde_json::to_string(&blended).unwrap();
    assert!(text.contains(r#""minimum_weight":0.5"#), "{text}");
    assert_eq!(
        serde_json::from_str::<SolverParams>(&text).unwrap(),
        blended
    );
    blended.validate().unwrap();
    assert!(!text.contains("full_minimum_at_walls"), "{text}");
    let old = SolverParams::numerics_8();
    let text = serde_json::to_string(&old).unwrap();
    assert!(
        text.contains(r#""minimum_weight":1.0"#)
            && text.contains(r#""full_minimum_at_walls":false"#)
            && text.contains(r#""collision_distance":0.5"#),
        "{text}"
    );
    assert_eq!(serde_json::from_str::<SolverParams>(&text).unwrap(), old);
    let written = r#"{"collision_distance": 0.5,
        "numerics": {"minimum_weight": 1, "full_minimum_at_walls": false}}"#;
    assert_eq!(serde_json::from_str::<SolverParams>(written).unwrap(), old);
    for (weight, gradient) in [
        (1.5, PressureGradient::CorrectiveMatrix),
        (-0.1, PressureGradient::Minimum),
        (f64::NAN, PressureGradient::Corrected),
    ] {
        let bad = SolverParams {
            numerics: Numerics {
                minimum_weight: weight,
                pressure_gradient: gradient,
                ..Default::default()
            },
            ..Default::default()
        };
        let err = bad.validate().unwrap_err().to_string();
        assert!(err.contains("numerics.minimum_weight"), "{err}");
    }
    let cmps = SolverParams {
        numerics: Numerics {
            pressure_gradient: PressureGradient::Corrected,
            ..Default::default()
        },
        ..Default::default()
    };
    cmps.validate().unwrap();
    // The weak minimum needs the wide guard: `numerics.8`'s guard with `numerics.9`'s θ (what a
    // canonical spec stored by `numerics.8` would get) is refused, naming the field and the
    // bound, where `numerics.8`'s scheme and θ = 0.5 with that guard are not.
    let narrow = SolverParams {
        collision_distance: 0.5,
        ..Default::default()
    };
    let err = narrow.validate().unwrap_err().to_string();
    assert!(
        err.contains("collision_distance") && err.contains("at least 0.8"),
        "{err}"
    );
    old.validate().unwrap();
    SolverParams {
        numerics: Numerics {
            minimum_weight: 0.5,
            ..Default::default()
        },
        ..narrow
    }
    .validate()
    .unwrap();
    // So is the multigrid's pairing interval at 1, every step (what every stored run did).
    let default_text = serde_json::to_string(&SolverParams::default()).unwrap();
    assert!(
        !default_text.contains("multigrid_pairing_steps"),
        "{default_text}"
    );
    let carried = SolverParams {
        multigrid_pairing_steps: 10,
        ..Default::default()
    };
    let text = serde_json::to_string(&carried).unwrap();
    assert!(text.contains(r#""multigrid_pairing_steps":10"#), "{text}");
    assert_eq!(
        serde_json::from_str::<SolverParams>(&text).unwrap(),
        carried
    );
    // And the pairing order in index order; Notay's is written and read back, and an unknown
    // order is refused.
    assert!(
        !default_text.contains("multigrid_pairing\""),
        "{default_text}"
    );
    let notay = SolverParams {
        multigrid_pairing: overtop_mps::linear::MultigridPairing::FewestOptions,
        ..Default::default()
    };
    let text = serde_json::to_string(&notay).unwrap();
    assert!(
        text.contains(r#""multigrid_pairing":"fewest_options""#),
        "{text}"
    );
    assert_eq!(serde_json::from_str::<SolverParams>(&text).unwrap(), notay);
    let unknown_order = serde_json::from_str::<SolverParams>(r#"{"multigrid_pairing": "random"}"#);
    assert!(
        unknown_order
            .unwrap_err()
            .to_string()
            .contains("unknown variant `random`")
    );
    // And the storage's order as built (no sorting by place); a sorting interval is written and
    // read back.
    assert!(!default_text.contains("reorder_steps"), "{default_text}");
    let sorted = SolverParams {
        reorder_steps: 100,
        ..Default::default()
    };
    let text = serde_json::to_string(&sorted).unwrap();
    assert!(text.contains(r#""reorder_steps":100"#), "{text}");
    assert_eq!(serde_json::from_str::<SolverParams>(&text).unwrap(), sorted);
    let bad = SolverParams {
        numerics: Numerics {
            shifting_coefficient: -1.0,
            ..Default::default()
        },
        ..Default::default()
    };
    let err = bad.validate().unwrap_err().to_string();
    assert!(err.contains("numerics.shifting_coefficient"), "{err}");
    let unknown = serde_json::from_str::<SolverParams>(r#"{"numerics": {"shift": "fickian"}}"#);
    assert!(unknown.unwrap_err().to_string().contains("shift"));
}

/// The default scheme written out on its own (every field, as a `numerics` object would be).
fn default_text_of_numerics() -> String {
    serde_json::to_string(&Numerics::default()).unwrap()
}

/// A replicate moves every fluid particle by at most 10⁻⁶ l0 in x and y, the same way every
/// time, and no wall particle; replicate 0 is the sampled state.
#[test]
fn a_replicate_moves_the_fluid_by_round_off_only() {
    let case = StillWaterCase::default();
    let start = |replicate: u32| {
        let params = SolverParams {
            replicate,
            ..Default::default()
        }
        .check()
        .unwrap();
        let scenario = case.scenario(&params).unwrap();
        Simulation::new(scenario, params)
            .unwrap()
            .particles()
            .clone()
    };
    let (sampled, one, again, two) = (start(0), start(1), start(1), start(2));
    let bound = REPLICATE_PERTURBATION * 0.02;
    let mut moved = 0;
    for i in 0..sampled.len() {
        let (dx, dy) = (one.x[i] - sampled.x[i], one.y[i] - sampled.y[i]);
        if sampled.kind[i] == ParticleKind::Fluid {
            assert!(
                dx.abs() <= bound && dy.abs() <= bound,
                "particle {i}: {dx}, {dy}"
            );
            moved += usize::from(dx != 0.0 && dy != 0.0);
            assert!(one.x[i] != two.x[i] || one.y[i] != two.y[i]);
        } else {
            assert_eq!((dx, dy), (0.0, 0.0));
        }
        assert_eq!((one.x[i], one.y[i]), (again.x[i], again.y[i]));
    }
    let fluid = sampled.count(ParticleKind::Fluid);
    assert!(
        moved * 100 >= fluid * 99,
        "{moved} of {fluid} fluid particles moved"
    );
}

/// Fickian shifting (A = 0.2) keeps still water hydrostatic and loses nothing. Measured
/// (l0 = 0.02 m, 3 s): bottom pressure +2.49 % (default +2.24 %), gauge std 362 Pa (306).
#[test]
fn shifting_keeps_still_water_still() {
    still_water_stays_still(shifting(), "shifting");
}

/// Runs still water with `numerics` on `numerics.8`'s guard and checks it stays hydrostatic
/// (within 5 % of ρgh), flat (within one spacing) and whole.
fn still_water_stays_still(numerics: Numerics, label: &str) {
    still_water_stays_still_with(before_numerics_9(numerics), label);
}

/// [`still_water_stays_still`] with every setting given.
fn still_water_stays_still_with(params: SolverParams, label: &str) {
    let r = StillWaterCase::default().run(&params, |_| {}).unwrap();
    println!(
        "still water with {label}: bottom p {:+.2} %, std {:.1} Pa, surface {:.3} l0, lost {}",
        100.0 * r.bottom_pressure_relative_error,
        r.bottom_pressure_std,
        r.surface_max_deviation_over_l0,
        r.particles_lost
    );
    assert!(r.bottom_pressure_relative_error.abs() <= 0.05);
    assert!(r.surface_max_deviation_over_l0 <= 1.0);
    assert_eq!(r.particles_lost, 0);
}

/// With Fickian shifting the dam-break front follows Martin & Moyce within 5 % with the
/// conventional lag of 0.175 (no fitted lag): measured 3.76 % at a/45 (default scheme 4.94 %).
#[test]
fn shifting_dam_break_follows_martin_and_moyce_without_a_fitted_lag() {
    let case = DamBreakCase::default();
    let params = SolverParams {
        particle_spacing: case.column_width / 45.0,
        ..before_numerics_9(shifting())
    };
    let r = case.run(&params, |_| {}).unwrap();
    println!(
        "dam break with shifting: deviation {:.2} % (shift {}), fitted {:.2} % at {:.3}, lost {}",
        100.0 * r.mean_relative_deviation,
        r.time_shift,
        100.0 * r.deviation_at_fitted_shift,
        r.fitted_time_shift,
        r.particles_lost
    );
    assert!(r.mean_relative_deviation <= 0.05);
    assert_eq!(r.particles_lost, 0);
}

/// `numerics.6`'s gradient, the default until then, still keeps still water hydrostatic.
/// Measured (l0 = 0.02 m, 3 s, replicates 0–4): bottom pressure +2.81 ± 0.33 %, gauge std
/// 331 ± 28 Pa (the default corrective matrix: −2.86 ± 0.09 %, 259 ± 63 Pa).
#[test]
fn the_minimum_gradient_keeps_still_water_still() {
    let minimum = Numerics {
        pressure_gradient: PressureGradient::Minimum,
        ..numerics_8()
    };
    still_water_stays_still(minimum, "the minimum gradient");
}

/// The first candidate of session 23 (`validation::wave`): the minimum pressure at a weight of
/// 0.3 in the gradient's reference everywhere, with the collision guard at 0.8 l0 instead of
/// 0.5, which keeps the particles apart where the weaker push no longer does. (The default
/// from `numerics.9` keeps the full minimum next to walls, `full_minimum_at_walls`, where this
/// one lets the bottom row slip under the paddle at l0 = 0.005 m.)
fn weak_minimum_everywhere() -> SolverParams {
    SolverParams {
        numerics: Numerics {
            full_minimum_at_walls: false,
            ..Default::default()
        },
        ..Default::default()
    }
}

/// `numerics.8`'s scheme, the default until `numerics.9`, still keeps still water hydrostatic.
/// Measured (l0 = 0.02 m, 3 s, replicates 0–2): bottom pressure −2.93, −2.81, −2.81 %, gauge
/// std 356, 204, 270 Pa (`numerics.9`: −2.73, −2.62, −2.65 %; 438, 207, 236 Pa).
#[test]
fn numerics_8_keeps_still_water_still() {
    still_water_stays_still_with(SolverParams::numerics_8(), "numerics.8");
}

/// θ = 0.3 everywhere keeps still water hydrostatic. Measured (l0 = 0.02 m, 3 s, replicates
/// 0–2): bottom pressure −1.66, −1.69, −1.68 % (`numerics.8` −2.93, −2.81, −2.81 %), gauge std
/// 509, 413, 435 Pa (356, 204, 270).
#[test]
fn a_weak_minimum_everywhere_keeps_still_water_still() {
    still_water_stays_still_with(
        weak_minimum_everywhere(),
        "θ = 0.3 everywhere, guard 0.8 l0",
    );
}

/// The default's dam-break front, and that of θ = 0.3 everywhere, follow Martin & Moyce closer
/// than `numerics.8`'s at the conventional lag: measured 7.21, 7.44, 7.37 % and 7.07, 6.58,
/// 6.58 % against 7.50, 7.29, 7.49 % (replicates 0–2, a/45; this test runs replicate 0);
/// issue 15's 5 % is met by none.
#[test]
fn the_weak_minimum_follows_the_dam_break_closer() {
    let case = DamBreakCase::default();
    let run = |params: SolverParams| {
        let params = SolverParams {
            particle_spacing: case.column_width / 45.0,
            ..params
        };
        case.run(&params, |_| {}).unwrap()
    };
    let old = run(SolverParams::numerics_8());
    for (label, params) in [
        ("the default", SolverParams::default()),
        ("θ = 0.3 everywhere", weak_minimum_everywhere()),
    ] {
        let r = run(params);
        println!(
            "dam break: numerics.8 {:.2} %, {label} {:.2} % (fitted {:.2} % at {:.3}), lost {}",
            100.0 * old.mean_relative_deviation,
            100.0 * r.mean_relative_deviation,
            100.0 * r.deviation_at_fitted_shift,
            r.fitted_time_shift,
            r.particles_lost
        );
        assert!(r.mean_relative_deviation < old.mean_relative_deviation);
        assert_eq!(r.particles_lost, 0);
    }
}
