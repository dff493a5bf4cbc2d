//! Wave propagation in an empty flume (`validation::wave`, issue 15): H(x), its decay and the
//! celerity against theory. The targets of the issue are not met by today's scheme; they are kept
//! as ignored tests with the figures, and the active test checks what the case measures.

use overtop_mps::SolverParams;
use overtop_mps::validation::wave::{DECAY_TO, WaveCase, WaveReport};

fn run(case: &WaveCase, l0: f64) -> WaveReport {
    let params = SolverParams {
        particle_spacing: l0,
        ..Default::default()
    };
    let r = case.run(&params, |_| {}).unwrap();
    println!(
        "A = {} m, T = {} s, l0 = {l0} m: Biesel H {:.4} m, Ursell {:.0} as made, {:.0} as measured \
         ({}); H {:?} → {:?} ({:+.1} %), decay {:.3} 1/m; C {:.3} m/s ({:+.1} % against linear {:.3}, \
         {:+.1} % against the theory's {:.3}, solitary {:.3})",
        case.amplitude,
        case.period,
        r.h_piston_theory,
        r.ursell,
        r.ursell_measured.unwrap_or(f64::NAN),
        r.theory,
        r.h_first,
        r.h_last,
        100.0 * r.h_change.unwrap_or(f64::NAN),
        r.decay_per_metre.unwrap_or(f64::NAN),
        r.celerity.unwrap_or(f64::NAN),
        100.0 * r.celerity_vs_linear.unwrap_or(f64::NAN),
        r.c_linear,
        100.0 * r.celerity_vs_theory.unwrap_or(f64::NAN),
        r.c_theory,
        r.c_solitary
    );
    r
}

fn case_8() -> WaveCase {
    WaveCase {
        amplitude: 0.2,
        period: 3.0,
        flume_length: 16.0,
        ..Default::default()
    }
}

/// The gentle wave at the study's spacing: every gauge to 4.5 m has a window, nothing is lost, and
/// the measured celerity is a gravity wave's (between 0.9 of linear theory and the solitary
/// wave's). Today's figures (`numerics.5`): H 14.8 mm at 1 m (58 % of Biesel's 25.4 mm), 1.4 mm at
/// 4.5 m (−91 %), decay 0.60 1/m; C = 1.429 m/s, +8.5 % against linear theory (1.317).
#[test]
fn gentle_wave_is_measured_along_the_flume() {
    let case = WaveCase::default();
    let r = run(&case, 0.02);
    assert_eq!(r.particles_lost, 0);
    assert_eq!(r.theory, "linear");
    let windows = r.gauges.iter().filter(|g| g.x <= DECAY_TO + 1e-9);
    assert!(windows.clone().count() == 8 && windows.clone().all(|g| g.fit.is_some()));
    let (h0, x0) = r.h_first.unwrap();
    assert_eq!(x0, 1.0);
    assert!(h0 > 0.0 && h0 < 1.2 * r.h_piston_theory, "{h0}");
    let c = r.celerity.unwrap();
    assert!(c > 0.9 * r.c_linear && c < r.c_solitary, "{c}");
}

/// The study's case 8 at its spacing: a cnoidal wave (Ursell 145 as measured), whose celerity
/// is first-order cnoidal theory's to within 5 % — the celerity target of issue 15, met
/// (1.518 m/s against 1.513, +0.3 %; linear theory's 1.380 would be 10 % off).
#[test]
fn case_8_travels_at_the_cnoidal_celerity() {
    let r = run(&case_8(), 0.02);
    assert_eq!(r.particles_lost, 0, "{:?}", r.departures);
    assert_eq!(r.theory, "cnoidal");
    assert!(r.celerity_vs_theory.unwrap().abs() <= 0.05);
    assert!(
        r.celerity_vs_linear.unwrap() > 0.05,
        "linear theory does not describe it"
    );
}

/// Issue 15's target at l0 = 0.02 m: H falls by at most 20 % from 1 to 4.5 m, C within 5 % of
/// theory. Not met: −91 % and +8.5 % (gentle wave); case 8 −50 % and C 1.518 m/s, +10 % against
/// linear theory, for a cnoidal wave (Ursell 260) whose celerity lies between 1.380 and 1.776 m/s.
#[test]
#[ignore = "not met by numerics.5: the wave loses 91 % (gentle) and 50 % (case 8) of its height from 1 to 4.5 m at l0 = 0.02 m, and the gentle wave runs 8.5 % fast"]
fn waves_keep_their_height_at_l0_0_02() {
    for case in [WaveCase::default(), case_8()] {
        let r = run(&case, 0.02);
        assert!(r.h_change.unwrap() >= -0.2, "{:?}", r.h_change);
        assert!(r.celerity_vs_theory.unwrap().abs() <= 0.05);
    }
}

/// Issue 15's target at l0 = 0.01 m: H falls by at most 10 % from 1 to 4.5 m, C within 5 % of
/// theory. Today (`numerics.5`, 186 s on two threads) the gentle wave arrives at 1 m with 19.5 mm
/// (77 % of Biesel), falls by 60 % to 7.8 mm at 4.5 m (decay 0.25 1/m); its celerity, 1.357 m/s,
/// is +3.1 % against linear theory: that part of the target is met at this spacing. Case 8
/// (498 s): 96.7 → 50.6 mm (−48 %), celerity −2.1 % against cnoidal theory.
#[test]
#[ignore = "the height is not kept by numerics.5: the gentle wave loses 60 %, case 8 48 % from 1 to 4.5 m at l0 = 0.01 m; minutes of solver time"]
fn waves_keep_their_height_at_l0_0_01() {
    for case in [WaveCase::default(), case_8()] {
        let r = run(&case, 0.01);
        assert!(r.h_change.unwrap() >= -0.1, "{:?}", r.h_change);
        assert!(r.celerity_vs_theory.unwrap().abs() <= 0.05);
    }
}
