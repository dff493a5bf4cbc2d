//! Active absorption at the paddle (issue 16, item 1): a wave train (A = 0.03 m, T = 2 s, so
//! kh = 0.47 and Biesel's H = 28 mm) in a 3 m flume that ends in a vertical wall, l0 = 0.02 m,
//! for 21 periods, with and without absorption. Its incident and reflected waves are separated
//! in front of the paddle (gauges at 0.6 and 1.2 m) by the two-gauge method of Goda & Suzuki
//! (1976), over windows of two periods stepped by one.
//!
//! One run's reflection coefficient is ruled by chaos (replicates, `solver.replicate`, differ by
//! a factor of two), so the absorbing paddle is judged on four replicates. Measured
//! (`numerics.7`, the corrective-matrix gradient; `numerics.6`'s `minimum` gradient beside it):
//!
//! | | incident H over the windows / the run's first | the paddle's reflection |K| |
//! |---|---|---|
//! | reflecting paddle (replicate 0) | 1.00 … 1.65 (the standing wave builds up) | 0.93 (`minimum`: 1.07) |
//! | absorbing, replicates 0–3 | 0.86 … 1.10 | 0.454, 0.191, 0.212, 0.231: 0.27 ± 0.12 |
//! | absorbing, `minimum` gradient, replicates 0–3 | 0.80 … 1.22 | 0.204, 0.091, 0.295, 0.197: 0.20 ± 0.08 |
//! | absorbing, with the paddle's foot (`numerics.8`), replicates 0–3 | (the test's 15 % holds) | 0.247, 0.296, 0.107, 0.157: 0.20 ± 0.09 |
//! | the same paddle, measured on a returning finite train (below) | — | 0.061, 0.124, 0.140, 0.033: 0.09 ± 0.05; mean K 0.033 |
//! | absorbing, `numerics.9` (the wave keeps its height), stroke reserve 1 A | 0.89 … 1.09 | 0.101, 0.448, … (replicate 1 sends back more than half of the reflecting paddle's 0.818: the correction sat at its bound, 0.030 m) |
//! | the same, on a returning finite train | — | 0.107, 0.053, 0.152, 0.134: 0.11 ± 0.04; mean K 0.100 |
//! | absorbing, `numerics.9`, stroke reserve 2 A (its default) | 0.96 … 1.13 | 0.129, 0.088, 0.104, 0.197: 0.13 ± 0.05 (largest correction 1.4–1.7 A) |
//! | the same, on a returning finite train | — | 0.023, 0.036, 0.025, 0.033: 0.029 ± 0.006; mean K 0.006 |
//!
//! The calibration of the paddle's own wave (α, β) moves with the replicate too (α 0.82–0.90,
//! β −0.16 … −0.06; `minimum`: 0.89–1.05, 0.13–0.31), and fitting it only after the start-up
//! ramp was tried and dropped (K 0.27 ± 0.05 with the corrective matrix, 0.33 ± 0.25 with
//! `minimum`: no better). So absorption holds the incident wave to within 15 % of the first
//! over 20 periods where the reflecting paddle lets it grow by 65 %.
//!
//! The fit I = G + K R over the windows of a running paddle takes the made wave G as constant,
//! but it is not: before any reflection is back, in a 10 m flume, I moves by 1.4–10 % of itself
//! from window to window (replicates 0 and 1), and with R at 0.3–0.7 I such scatter alone reads
//! as |K| ≈ 0.05–0.3. So the paddle's reflection is measured where it makes nothing: a finite
//! train (`wave.periods`) goes out to the end wall and comes back to a resting, absorbing paddle
//! (`finite_train`). There it sends back 0.09 ± 0.05 of the returning wave per replicate, 0.03
//! in the replicates' mean K, against 0.89 for a reflecting paddle: the issue's 0.1 holds.
//!
//! With `numerics.9` the returning wave arrives with its full height (|R| 14–15 mm against
//! 6–7.5 mm), and taking it in needs a full stroke more: with the reserve of one amplitude
//! (`numerics.8`'s) the correction sat at its bound and the paddle sent back 0.11 ± 0.04 of the
//! returning train, beyond the issue's 0.1. With two (`wave.stroke_reserve`, the default from
//! `numerics.9`) it sends back 0.029 ± 0.006, 0.006 in the mean K.

use overtop_mps::flume::gauges::{harmonic_fit, incident_and_reflected};
use overtop_mps::flume::result::AbsorptionReport;
use overtop_mps::flume::{FlumeCase, FlumeRun, wavemaker};
use overtop_mps::stats::Spread;

/// One run's windows: (start s, incident amplitude I, reflected amplitude R), I and R complex
/// ([re, im], m) at the paddle's rest face, and the run's absorption report.
type Window = (f64, [f64; 2], [f64; 2]);
type Windows = Vec<Window>;

/// The case of `json`, run to its end.
fn ran(json: &str) -> (FlumeCase, FlumeRun) {
    let c: FlumeCase = serde_json::from_str(json).unwrap();
    let mut run = FlumeRun::new(&c.clone().check().unwrap()).unwrap();
    run.run(|_| true).unwrap();
    (c, run)
}

fn separated(absorption: bool, replicate: u32) -> (Windows, Option<AbsorptionReport>) {
    let (c, run) = ran(&format!(
        r#"{{"wave": {{"amplitude": 0.03, "period": 2.0, "absorption": {absorption}}},
            "breakwater": {{"kind": "none"}},
            "flume": {{"length": 3.0, "breakwater_x": 3.0}},
            "solver": {{"particle_spacing": 0.02, "end_time": 42.0, "replicate": {replicate}}}}}"#
    ));
    let s = run.series();
    let (x1, x2) = (run.gauges()[0].x, run.gauges()[1].x);
    let k = wavemaker::linear_wavenumber(2.0, 0.2, 9.81);
    let mut windows = Vec::new();
    let mut from = 3.0;
    while from + 4.0 <= c.solver.end_time + 1e-9 {
        let f1 = harmonic_fit(&s.time, &s.strip[0], 2.0, from, from + 4.0).unwrap();
        let f2 = harmonic_fit(&s.time, &s.strip[1], 2.0, from, from + 4.0).unwrap();
        let (i, r) = incident_and_reflected((&f1, x1), (&f2, x2), k).unwrap();
        windows.push((from, i, r));
        from += 2.0;
    }
    (windows, run.result().waves.absorption)
}

fn height(z: [f64; 2]) -> f64 {
    2.0 * z[0].hypot(z[1])
}

/// The paddle's reflection coefficient |K|: the complex least-squares fit I = G + K R over the
/// windows after the first (G the wave the paddle makes, K R the part of the arriving wave R it
/// sends back; I and R both referred to the paddle's rest face).
fn paddle_reflection(windows: &Windows) -> f64 {
    let w = &windows[1..];
    let n = w.len() as f64;
    let sum = |f: &dyn Fn(&Window) -> [f64; 2]| {
        let s = w
            .iter()
            .map(f)
            .fold([0.0, 0.0], |a, v| [a[0] + v[0], a[1] + v[1]]);
        [s[0] / n, s[1] / n]
    };
    let (mi, mr) = (sum(&|w| w.1), sum(&|w| w.2));
    // K = Σ (I − Ī) conj(R − R̄) / Σ |R − R̄|².
    let (mut num, mut den) = ([0.0, 0.0], 0.0);
    for (_, i, r) in w {
        let (di, dr) = ([i[0] - mi[0], i[1] - mi[1]], [r[0] - mr[0], r[1] - mr[1]]);
        num[0] += di[0] * dr[0] + di[1] * dr[1];
        num[1] += di[1] * dr[0] - di[0] * dr[1];
        den += dr[0] * dr[0] + dr[1] * dr[1];
    }
    num[0].hypot(num[1]) / den
}

/// The replicates of the absorbing paddle.
const REPLICATES: u32 = 4;

/// The reflecting paddle's run and the absorbing paddle's replicates, all at once on the cores.
fn runs() -> (Windows, Vec<(Windows, AbsorptionReport)>) {
    std::thread::scope(|s| {
        let without = s.spawn(|| separated(false, 0));
        let with: Vec<_> = (0..REPLICATES)
            .map(|k| s.spawn(move || separated(true, k)))
            .collect();
        let with = with
            .into_iter()
            .map(|h| {
                let (w, report) = h.join().unwrap();
                (w, report.expect("an absorbing run reports its absorption"))
            })
            .collect();
        (without.join().unwrap().0, with)
    })
}

#[test]
fn the_paddle_absorbs_what_the_end_wall_reflects() {
    let (without, with) = runs();
    let ratios = |w: &Windows| -> Vec<f64> {
        let first = height(w[0].1);
        w.iter().map(|x| height(x.1) / first).collect()
    };
    let k_without = paddle_reflection(&without);
    let grown = ratios(&without);
    println!("reflecting: |K| {k_without:.3}, incident H / first {grown:.3?}");
    let mut k_with = Vec::new();
    for (k, (windows, report)) in with.iter().enumerate() {
        let held = ratios(windows);
        let reflection = paddle_reflection(windows);
        println!(
            "replicate {k}: |K| {reflection:.3}, first incident H {:.4} m, incident H / first {held:.3?}; {report:?}",
            height(windows[0].1)
        );
        let calibration = report.calibration.expect("fitted by 3.2 s");
        assert!(calibration.fitted, "{calibration:?}");
        // The paddle did steer, within its reserve of one more stroke.
        let reserve = overtop_mps::flume::absorption::STROKE_RESERVE * 0.03;
        assert!(
            report.largest_correction > 0.005 && report.largest_correction <= reserve + 1e-3,
            "{report:?}"
        );
        assert!(held.iter().all(|r| (r - 1.0).abs() <= 0.15), "{held:?}");
        // Every replicate sends back less than half of what a reflecting paddle does.
        assert!(
            reflection < 0.5 * k_without,
            "{reflection} against {k_without}"
        );
        k_with.push(reflection);
    }
    assert!(
        grown.iter().any(|&r| r > 1.3),
        "no build-up to prevent: {grown:?}"
    );
    // A reflecting paddle sends back all that arrives; the absorbing one about a quarter or
    // less (measured 0.27 over the replicates with `numerics.7`, 0.13 with `numerics.9`).
    assert!(k_without > 0.8, "{k_without}");
    let spread = Spread::of(&k_with).unwrap();
    println!("the absorbing paddle's |K| over the replicates: {spread:?}");
    assert!(spread.mean < 0.35, "{k_with:?}");
}

/// The paddle's reflection measured when it makes nothing: a finite train (`wave.periods`) goes
/// out, the end wall sends it back, and once the train's tail has passed the gauges the only
/// wave travelling away from the paddle is what the paddle sends back of the returning one. So
/// K = I / R over that window, with I and R separated at the paddle by Goda & Suzuki's two
/// gauges, and no wave of the paddle's own to tell apart (which the fit I = G + K R over a
/// running paddle must: its replicates' 0.20 ± 0.09 is mostly the made wave's own scatter
/// from window to window taken as reflection).
mod finite_train {
    use super::*;

    /// Flume length (m): the window between the train's tail and the end of its returning
    /// full-height part is (2 L − x₁ − x₂) / c − T_ramp − T/2 long (4.4 s here).
    const LENGTH: f64 = 6.0;
    /// Periods made, ramps included.
    const PERIODS: f64 = 6.0;
    const PERIOD: f64 = 2.0;
    const RAMP: f64 = 1.0;

    /// One run: the window (s) and the complex K = I conj(R) / |R|² over it, with |R| (m).
    pub(super) fn reflection(absorption: bool, replicate: u32) -> ((f64, f64), [f64; 2], f64) {
        let (c, run) = ran(&format!(
            r#"{{"wave": {{"amplitude": 0.03, "period": {PERIOD}, "ramp_periods": {RAMP},
                          "periods": {PERIODS}, "absorption": {absorption}}},
                "breakwater": {{"kind": "none"}},
                "flume": {{"length": {LENGTH}, "breakwater_x": 3.0}},
                "solver": {{"particle_spacing": 0.02, "end_time": 19.0, "replicate": {replicate}}}}}"#
        ));
        let s = run.series();
        let (x1, x2) = (run.gauges()[0].x, run.gauges()[1].x);
        let (h, g) = (0.2, 9.81);
        let k = wavemaker::linear_wavenumber(PERIOD, h, g);
        let (celerity, group) = (
            wavemaker::linear_wavelength(PERIOD, h, g) / PERIOD,
            wavemaker::linear_group_velocity(PERIOD, h, g),
        );
        // From the train's end past the far gauge (its energy moves at the group velocity, and
        // half a period to spare) to the end of its full-height part back at the near one.
        let from = PERIODS * PERIOD + x2 / group + 0.5 * PERIOD;
        let to = (PERIODS - RAMP) * PERIOD + (2.0 * LENGTH - x1) / celerity;
        assert!(to - from >= 2.0 * PERIOD, "window {from}..{to}");
        assert!(to <= c.solver.end_time);
        let f1 = harmonic_fit(&s.time, &s.strip[0], PERIOD, from, to).unwrap();
        let f2 = harmonic_fit(&s.time, &s.strip[1], PERIOD, from, to).unwrap();
        let (i, r) = incident_and_reflected((&f1, x1), (&f2, x2), k).unwrap();
        let r2 = r[0] * r[0] + r[1] * r[1];
        let ratio = [
            (i[0] * r[0] + i[1] * r[1]) / r2,
            (i[1] * r[0] - i[0] * r[1]) / r2,
        ];
        ((from, to), ratio, r2.sqrt())
    }
}

/// Measured (`numerics.9`, l0 = 0.02 m, window 13.95–18.42 s): the reflecting paddle sends
/// back |K| = 0.895 of the returning wave (|R| 15.1 mm). The absorbing one sends back 0.023,
/// 0.036, 0.025, 0.033 over replicates 0–3 (0.029 ± 0.006), and 0.006 as the modulus of their
/// mean K: the part of what comes back that keeps its phase to the arriving wave. The rest is
/// noise at the gauges. (`numerics.8`: 0.886; 0.061, 0.124, 0.140, 0.033, 0.090 ± 0.051, mean K
/// 0.033, with |R| = 6–7.5 mm; `numerics.9` with `numerics.8`'s stroke reserve of one
/// amplitude: 0.11 ± 0.04, mean K 0.100.)
#[test]
fn the_paddle_sends_back_a_tenth_or_less_of_a_returning_train() {
    let (without, with) = std::thread::scope(|s| {
        let without = s.spawn(|| finite_train::reflection(false, 0));
        let with: Vec<_> = (0..REPLICATES)
            .map(|k| s.spawn(move || finite_train::reflection(true, k)))
            .collect();
        let with: Vec<_> = with.into_iter().map(|h| h.join().unwrap()).collect();
        (without.join().unwrap(), with)
    });
    let modulus = |z: [f64; 2]| z[0].hypot(z[1]);
    let (window, k_rigid, r_rigid) = without;
    println!(
        "window {window:.2?}: reflecting paddle |K| {:.3} (|R| {r_rigid:.4} m)",
        modulus(k_rigid)
    );
    let mut sum = [0.0, 0.0];
    for (k, (_, z, r)) in with.iter().enumerate() {
        println!(
            "absorbing, replicate {k}: |K| {:.3} (|R| {r:.4} m)",
            modulus(*z)
        );
        sum = [sum[0] + z[0], sum[1] + z[1]];
    }
    let n = with.len() as f64;
    let coherent = modulus([sum[0] / n, sum[1] / n]);
    let each: Vec<f64> = with.iter().map(|(_, z, _)| modulus(*z)).collect();
    let spread = Spread::of(&each).unwrap();
    println!("absorbing: |K| per replicate {spread:?}, |mean K| {coherent:.3}");
    // The method sees a reflection where there is one: a rigid paddle sends it all back (less
    // what the particles dissipate over the few centimetres in front of it).
    assert!(modulus(k_rigid) > 0.8, "{k_rigid:?}");
    // The target (issue 16, item 1), on the replicates' mean K and on the mean of their |K|
    // (noise included).
    assert!(coherent <= 0.1, "{coherent} from {each:?}");
    assert!(spread.mean <= 0.1, "{each:?}");
}
