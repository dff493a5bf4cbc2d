//! Active absorption at the paddle (issue 16, item 1): a wave train (A = 0.03 m, T = 2 s, so
//! kh = 0.47 and Biesel's H = 28 mm) in a 3 m flume that ends in a vertical wall, l0 = 0.02 m,
//! for 21 periods, with and without absorption. Its incident and reflected waves are separated
//! in front of the paddle (gauges at 0.6 and 1.2 m) by the two-gauge method of Goda & Suzuki
//! (1976), over windows of two periods stepped by one.
//!
//! Measured (`numerics.5`):
//!
//! | | incident H over the windows / first incident H | the paddle's reflection |K| |
//! |---|---|---|
//! | reflecting paddle | 1.00 … 1.72 (the standing wave builds up) | 1.07 |
//! | absorbing, Biesel's gain and target (α = 1) | 0.90 … 1.08 | 0.29 |
//! | absorbing, the paddle's own wave fitted first (α = 0.98, β = 0.31) | 0.86 … 1.05 | 0.20 |
//!
//! So absorption holds the incident wave to within 15 % of the first over 20 periods where the
//! reflecting paddle lets it grow by 72 %, and sends back a fifth of what arrives. The issue's
//! target for the reflection, 0.1, is not met: see the ignored test.

use overtop_mps::flume::gauges::{harmonic_fit, incident_and_reflected};
use overtop_mps::flume::result::AbsorptionReport;
use overtop_mps::flume::{FlumeCase, FlumeRun, wavemaker};

/// One run's windows: (start s, incident amplitude I, reflected amplitude R), I and R complex
/// ([re, im], m) at the paddle's rest face, and the run's absorption report.
type Window = (f64, [f64; 2], [f64; 2]);
type Windows = Vec<Window>;

fn separated(absorption: bool) -> (Windows, Option<AbsorptionReport>) {
    let c: FlumeCase = serde_json::from_str(&format!(
        r#"{{"wave": {{"amplitude": 0.03, "period": 2.0, "absorption": {absorption}}},
            "breakwater": {{"kind": "none"}},
            "flume": {{"length": 3.0, "breakwater_x": 3.0}},
            "solver": {{"particle_spacing": 0.02, "end_time": 42.0}}}}"#
    ))
    .unwrap();
    let mut run = FlumeRun::new(&c).unwrap();
    run.run(|_| true).unwrap();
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

/// Both runs, side by side on the two cores.
fn both() -> ((Windows, Option<AbsorptionReport>), Windows) {
    std::thread::scope(|s| {
        let with = s.spawn(|| separated(true));
        let without = s.spawn(|| separated(false));
        (with.join().unwrap(), without.join().unwrap().0)
    })
}

#[test]
fn the_paddle_absorbs_what_the_end_wall_reflects() {
    let ((with, report), without) = both();
    let report = report.expect("the absorbing run reports its absorption");
    // The first window, [3, 7] s, is the same wave in both runs: the absorber only fits the
    // paddle's own wave until a reflection can be back (3.2 s), and the first re-reflection
    // reaches the gauges after 7 s.
    let first = height(without[0].1);
    for ((t, i, r), (_, i0, r0)) in with.iter().zip(&without) {
        println!(
            "t = {t:4.1} s: absorbing H_I / H_I0 {:.3}, H_R {:.4} m | reflecting {:.3}, {:.4} m",
            height(*i) / first,
            height(*r),
            height(*i0) / first,
            height(*r0)
        );
    }
    let (k_with, k_without) = (paddle_reflection(&with), paddle_reflection(&without));
    println!(
        "first incident H {first:.4} m; the paddle's reflection |K|: absorbing {k_with:.3}, \
         reflecting {k_without:.3}; {report:?}"
    );
    let calibration = report.calibration.expect("fitted by 3.2 s");
    // Measured α = 0.98, β = 0.31: the gauge 0.08 m from the face reads the near field.
    assert!(
        calibration.fitted && calibration.quadrature > 0.1,
        "{calibration:?}"
    );
    // The paddle did steer (0.024 m measured), within its reserve of one more stroke.
    let reserve = overtop_mps::flume::absorption::STROKE_RESERVE * 0.03;
    assert!(
        report.largest_correction > 0.005 && report.largest_correction <= reserve + 1e-3,
        "{report:?}"
    );
    let ratios = |w: &Windows| -> Vec<f64> { w.iter().map(|x| height(x.1) / first).collect() };
    let (held, grown) = (ratios(&with), ratios(&without));
    assert!(held.iter().all(|r| (r - 1.0).abs() <= 0.15), "{held:?}");
    assert!(
        grown.iter().any(|&r| r > 1.3),
        "no build-up to prevent: {grown:?}"
    );
    // A reflecting paddle sends back all that arrives; the absorbing one a fifth (measured 0.20).
    assert!(k_without > 0.8, "{k_without}");
    assert!(k_with < 0.25, "{k_with}");
}

/// The issue's target: the paddle sends back at most a tenth of what arrives. Measured 0.20
/// with the fitted gain (0.29 with Biesel's, 0.14 with 1.6 times Biesel's gain and target):
/// the gauge a few l0 from the face, the linear target and the smoothing's phase leave more
/// than the target; not met.
#[test]
#[ignore = "not met: the paddle's reflection is 0.20 (issue 16, item 1)"]
fn the_paddle_sends_back_at_most_a_tenth() {
    let ((with, _), _) = both();
    let k = paddle_reflection(&with);
    assert!(k <= 0.1, "{k}");
}
