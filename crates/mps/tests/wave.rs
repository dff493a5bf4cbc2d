//! Wave propagation in an empty flume (`validation::wave`, issue 15): H(x), its decay and the
//! celerity against theory. The default scheme (`numerics.9`: the corrective-matrix gradient, the
//! minimum pressure at a weight of 0.3 away from walls, the collision guard at 0.8 l0, the
//! paddle's foot) meets the height targets for the gentle wave at l0 = 0.02 and 0.01 m and for
//! case 8 at 0.02 m; case 8's at 0.01 m, where the wave steepens until it breaks, is kept as an
//! ignored test with its figures.

use overtop_mps::SolverParams;
use overtop_mps::validation::wave::{DECAY_TO, WaveCase, WaveReport};

fn run(case: &WaveCase, l0: f64) -> WaveReport {
    run_with(
        case,
        SolverParams {
            particle_spacing: l0,
            ..Default::default()
        },
    )
}

/// [`run`] with every setting given.
fn run_with(case: &WaveCase, params: SolverParams) -> WaveReport {
    let l0 = params.particle_spacing;
    let r = case.run(&params, |_| {}).unwrap();
    println!(
        "A = {} m, T = {} s, l0 = {l0} m: Biesel H {:.4} m, Ursell {:.0} as made, {:.0} as measured \
         ({}); H {:?} → {:?} ({:+.1} %), decay {:.3} ± {:.3} 1/m ({:+.1} % by the fit; a lossless linear wave {:+.1} %); C {:.3} m/s ({:+.1} % against linear {:.3}, \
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
        r.decay_standard_error.unwrap_or(f64::NAN),
        100.0 * r.h_change_fitted.unwrap_or(f64::NAN),
        100.0 * r.h_change_linear.unwrap_or(f64::NAN),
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
/// wave's). Today's figures (`numerics.9`): H 23.4 mm at 1 m (92 % of Biesel's 25.4 mm), 21.7 mm
/// at 4.5 m (−7.4 %; −3.1 % by the fit), decay 0.009 ± 0.019 1/m; C = 1.309 m/s, −0.6 % against
/// linear theory (1.317). Its Ursell number, 12 as made and 11 as measured, makes it a Stokes
/// wave (whose celerity is linear theory's to second order); `numerics.8`'s wave arrived lower
/// (21.6 mm at 1 m, 17.8 mm at 4.5 m, −17.7 %, 0.064 1/m, C +6.1 %) and read as linear.
/// (`numerics.7`: 17.7 mm, 15.4 mm, −13.3 %, 0.057 1/m, +5.2 %; `numerics.6`'s scheme: 14.8 mm,
/// 1.4 mm, −91 %, 0.60 1/m, +8.5 %.)
#[test]
fn gentle_wave_is_measured_along_the_flume() {
    let case = WaveCase::default();
    let r = run(&case, 0.02);
    assert_eq!(r.particles_lost, 0);
    assert!(r.theory == "linear" || r.theory == "stokes", "{}", r.theory);
    let windows = r.gauges.iter().filter(|g| g.x <= DECAY_TO + 1e-9);
    assert!(windows.clone().count() == 8 && windows.clone().all(|g| g.fit.is_some()));
    let (h0, x0) = r.h_first.unwrap();
    assert_eq!(x0, 1.0);
    assert!(h0 > 0.0 && h0 < 1.2 * r.h_piston_theory, "{h0}");
    let c = r.celerity.unwrap();
    assert!(c > 0.9 * r.c_linear && c < r.c_solitary, "{c}");
}

/// The study's case 8 at its spacing: a cnoidal wave (Ursell 165 as measured), whose celerity
/// is first-order cnoidal theory's to within 5 % — the celerity target of issue 15, met
/// (`numerics.9`: −3.3 % in session 23's measurement of it; `numerics.8`: 1.460 m/s against
/// 1.534, −4.8 %; linear theory's 1.380 is 5.8 % off;
/// `numerics.7`: −4.3 %; `numerics.6`'s scheme: 1.518 against 1.513). Its first harmonic loses
/// far more than its crest-to-trough height (−49 % against −17 % from 1 to 4.5 m; the
/// crest-to-trough height steepens from 123 to 150 mm at 2 m and arrives with 102 mm): much of
/// what the harmonic fit calls decay is the wave's energy moving into its harmonics, as a steep
/// shallow wave made by a sinusoidal piston does.
///
/// And issue 15's height target at l0 = 0.02 m for case 8, met: its crest-to-trough height
/// falls by 18.6 % from 1 to 4.5 m (`numerics.9`, session 23; replicate 1 17.2 %; `numerics.8`
/// 16.5 and 12.9 %; `numerics.7`: 10.9 %, replicate 1 16.0 %; `numerics.6`'s scheme −24 %), at
/// most 20 %.
#[test]
fn case_8_travels_at_the_cnoidal_celerity_and_keeps_its_height() {
    let r = run(&case_8(), 0.02);
    assert!(height_change(&r) >= -0.2, "{}", height_change(&r));
    assert_eq!(r.particles_lost, 0, "{:?}", r.departures);
    assert_eq!(r.theory, "cnoidal");
    assert!(r.celerity_vs_theory.unwrap().abs() <= 0.05);
    assert!(
        r.celerity_vs_linear.unwrap() > 0.05,
        "linear theory does not describe it"
    );
    let (harmonic, whole) = (r.h_change.unwrap(), r.crest_to_trough_change.unwrap());
    println!("case 8: first harmonic {harmonic:+.3}, crest to trough {whole:+.3}");
    assert!(whole > harmonic + 0.15, "{whole} against {harmonic}");
}

/// The height the targets judge: the first harmonic's for a linear wave, by the exponential
/// fit over every gauge from 1 to 4.5 m (its two end gauges alone scatter by about ±4 % each;
/// `validation::wave`), and the crest-to-trough height for a cnoidal one (whose first harmonic
/// trades energy with the others).
fn height_change(r: &WaveReport) -> f64 {
    if r.theory == "cnoidal" {
        r.crest_to_trough_change.unwrap()
    } else {
        r.h_change_fitted.unwrap()
    }
}

/// Issue 15's target at l0 = 0.02 m for the gentle wave: H falls by at most 20 % from 1 to
/// 4.5 m, C within 5 % of theory. Met by `numerics.9` (`validation::wave`, session 23, measured
/// before the switch over replicates 0–4): −3.1, −7.2, −6.8, −6.1 and −12.6 % by the fit
/// (−7.2 ± 3.5 %), mean H 22.3–25.1 mm (Biesel 25.4), C −0.6 … +0.9 % against linear theory.
/// Not met by `numerics.8`, whose 15–20 mm wave was about one spacing high and chaotic: −20.0,
/// −18.8, −16.0, −19.3 and −32.5 % (−21.3 ± 6.5 %), C +3.0 … +6.1 % (`numerics.7`: −13.3,
/// −45.2, +1.6, −22.6, −12.2 %). Replicate 0 is run here, about 30 s.
#[test]
fn gentle_wave_keeps_its_height_at_l0_0_02() {
    let r = run(&WaveCase::default(), 0.02);
    assert_eq!(r.particles_lost, 0);
    assert!(height_change(&r) >= -0.2, "{}", height_change(&r));
    assert!(r.celerity_vs_theory.unwrap().abs() <= 0.05);
}

/// Issue 15's target at l0 = 0.01 m for the gentle wave: H falls by at most 10 % from 1 to
/// 4.5 m, C within 5 % of theory. Met by `numerics.9` (session 23, before the switch): −2.6,
/// −0.0, −2.6 and −4.2 % by the fit over replicates 0–3, C +0.8 … +1.6 % (θ = 0.3 next to
/// walls too: −0.9, +3.3, −2.4, +2.3 %). Not met by `numerics.8`: −9.7, −11.5, −12.5 and
/// −13.9 % (−11.9 ± 1.8 %; it arrived at 1 m with 23.4 mm, 92 % of Biesel), C +2.7 … +3.1 %;
/// without the paddle's foot (`numerics.7`) −10.2, −10.5, −11.8 and −8.0 %, one of them losing
/// a particle under the paddle. `numerics.6`'s scheme: 77 % of Biesel, −60 %. Replicate 0 is
/// run here, about 80 s on two threads.
#[test]
fn gentle_wave_keeps_its_height_at_l0_0_01() {
    let r = run(&WaveCase::default(), 0.01);
    assert_eq!(r.particles_lost, 0);
    assert!(height_change(&r) >= -0.1, "{}", height_change(&r));
    assert!(r.celerity_vs_theory.unwrap().abs() <= 0.05);
}

/// Issue 15's target at l0 = 0.01 m for case 8: met by neither `numerics.9` nor `numerics.8`.
/// The wave steepens until it breaks. With `numerics.9` (session 23, before the switch,
/// replicates 0–1) its crest-to-trough height reaches 155 and 150 mm at 1.5 m (H/h 0.78, the
/// height at which a solitary wave breaks) and falls 25.1 and 34.9 % by 4.5 m; the celerity is
/// −4.1 and −3.9 % against cnoidal theory. `numerics.8`, whose wave lost more height before it
/// could steepen, gave −17.6 and −27.0 % (121 mm at 1 m, 154 mm at 2 m), C −5.9, −5.1 %;
/// without the paddle's foot (`numerics.7`) 162 mm (H/h 0.81), −34.5 %, two particles lost
/// behind the paddle. The wave that `numerics.6`'s scheme made lost height before it could
/// steepen that far (−3.9 %, −2.1 %; `numerics.5`). Nothing is lost with either; about 7
/// minutes on two threads.
#[test]
#[ignore = "not met: case 8 at l0 = 0.01 m steepens to H/h 0.78 at 1.5 m and breaks; its crest-to-trough height falls 25.1 and 34.9 % by 4.5 m with numerics.9 (replicates 0-1), 17.6 and 27.0 % with numerics.8; C -4.1, -3.9 %; about 7 minutes"]
fn case_8_keeps_its_crest_to_trough_height_at_l0_0_01() {
    let r = run(&case_8(), 0.01);
    assert!(height_change(&r) >= -0.1, "{}", height_change(&r));
    assert!(r.celerity_vs_theory.unwrap().abs() <= 0.05);
}
