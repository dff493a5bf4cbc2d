//! The wave flume: geometry, wave maker, waves against theory, and the study's case 8.

use overtop_mps::flume::{FlumeCase, FlumeRun, gauges, geometry, wavemaker};
use overtop_mps::{ParticleKind, Particles};

fn case(json: &str) -> FlumeCase {
    serde_json::from_str(json).unwrap()
}

fn reflective() -> FlumeCase {
    case(
        r#"{"wave": {"case": 8},
            "breakwater": {"kind": "reflective", "slope_length": 0.6, "toe_depth": 0.05, "crest_height": 0.04},
            "solver": {"particle_spacing": 0.02, "end_time": 8.0}}"#,
    )
}

fn transmissive(toe_depth: f64) -> FlumeCase {
    case(&format!(
        r#"{{"wave": {{"case": 8}},
            "breakwater": {{"kind": "transmissive", "slope_length": 0.6, "toe_depth": {toe_depth}, "crest_height": 0.08}},
            "solver": {{"particle_spacing": 0.02, "end_time": 8.0}}}}"#
    ))
}

/// Closest pair distance but for the particles `skip`, by brute force over a sort on x.
fn closest_pair(p: &Particles, skip: &[usize]) -> f64 {
    let mut order: Vec<usize> = (0..p.len()).filter(|i| !skip.contains(i)).collect();
    order.sort_by(|&a, &b| p.x[a].total_cmp(&p.x[b]));
    let mut best = f64::INFINITY;
    for (k, &i) in order.iter().enumerate() {
        for &j in &order[k + 1..] {
            if p.x[j] - p.x[i] >= best {
                break;
            }
            best = best.min(((p.x[i] - p.x[j]).powi(2) + (p.y[i] - p.y[j]).powi(2)).sqrt());
        }
    }
    best
}

/// Checks that every fluid particle below the surface layers sees a complete lattice neighbourhood
/// (12 particles within 2.1 l0, besides the particles `skip`) and that its 8 nearest lattice neighbours are fluid or wall, never
/// dummy or missing: wall layers complete, no gaps at corners, slopes closed.
fn check_supports(p: &Particles, skip: &[usize], l0: f64, depth: f64) -> usize {
    let mut checked = 0;
    for i in 0..p.len() {
        if p.kind[i] != ParticleKind::Fluid || p.y[i] > depth - 2.5 * l0 {
            continue;
        }
        let mut within = 0;
        for j in 0..p.len() {
            let r = ((p.x[i] - p.x[j]).powi(2) + (p.y[i] - p.y[j]).powi(2)).sqrt();
            if j != i && !skip.contains(&j) && r < 2.1 * l0 {
                within += 1;
                if r < 1.5 * l0 {
                    assert_ne!(
                        p.kind[j],
                        ParticleKind::Dummy,
                        "fluid at ({}, {}) touches a dummy at ({}, {})",
                        p.x[i],
                        p.y[i],
                        p.x[j],
                        p.y[j]
                    );
                }
            }
        }
        assert_eq!(
            within, 12,
            "fluid particle at ({:.3}, {:.3}) sees {within} neighbours instead of 12",
            p.x[i], p.y[i]
        );
        checked += 1;
    }
    checked
}

#[test]
fn geometry_is_complete_and_free_of_overlaps() {
    for (name, c) in [
        ("reflective h'=0.05", reflective()),
        ("transmissive h'=0.05", transmissive(0.05)),
        ("transmissive h'=0.20", transmissive(0.20)),
        ("transmissive h'=0", transmissive(0.0)),
        ("reflective h'=0.05 without the paddle's foot", {
            let mut c = reflective();
            c.flume.paddle_foot = false;
            c
        }),
    ] {
        c.validate().unwrap();
        let g = geometry::build(&c.clone().check().unwrap()).unwrap();
        let p = &g.particles;
        let counts = p.counts();
        let l0 = g.spacing;
        // The paddle's foot, where asked for, sits half a spacing over the bottom; every other
        // pair is a lattice spacing apart at least.
        let foot: Vec<usize> = (0..p.len())
            .filter(|&i| p.group[i] == geometry::PADDLE && p.y[i] < 0.75 * l0)
            .collect();
        if c.flume.paddle_foot {
            assert_eq!(foot.len(), 1, "{name}");
            let f = foot[0];
            assert_eq!(
                (p.x[f], p.y[f], p.kind[f]),
                (0.0, geometry::PADDLE_FOOT * l0, ParticleKind::Wall)
            );
        } else {
            assert!(foot.is_empty(), "{name}: a foot nobody asked for");
        }
        let closest = closest_pair(p, &foot);
        let checked = check_supports(p, &foot, l0, c.flume.depth);
        println!(
            "{name}: {} particles ({} fluid, {} wall, {} dummy), closest pair {:.4} l0, {checked} supports complete, \
             V/n_w = {:.4} l0²",
            counts.total(),
            counts.fluid,
            counts.wall,
            counts.dummy,
            closest / l0,
            g.area_per_particle() / (l0 * l0)
        );
        assert!(closest >= 0.99 * l0, "{name}: closest pair {closest}");
        assert!(checked > 1000, "{name}");
        assert!(
            (g.area_per_particle() / (l0 * l0) - 1.0).abs() < 0.03,
            "{name}"
        );
        // The reservoir starts empty.
        let r = g.reservoir.unwrap();
        assert!(
            (0..p.len()).all(|i| p.kind[i] != ParticleKind::Fluid || !r.contains(p.x[i], p.y[i])),
            "{name}: water in the reservoir at the start"
        );
    }
}

#[test]
fn structure_slope_is_derived_from_its_dimensions() {
    let c = reflective();
    assert!((c.breakwater.tan_theta() - (0.04 + 0.05) / 0.6).abs() < 1e-15);
    // The sampled slope: the highest solid particle of each column over the slope follows
    // y = h − h' + (x − x_t) tanθ to within one spacing.
    let g = geometry::build(&c.clone().check().unwrap()).unwrap();
    let p = &g.particles;
    let (l0, tan) = (g.spacing, c.breakwater.tan_theta());
    for k in 1..30 {
        let x = 5.0 + k as f64 * l0;
        let top = (0..p.len())
            .filter(|&i| {
                p.kind[i] == ParticleKind::Wall && (p.x[i] - x).abs() < 0.25 * l0 && p.y[i] < 0.3
            })
            .map(|i| p.y[i])
            .fold(f64::MIN, f64::max);
        let surface = 0.15 + (x - 5.0) * tan;
        assert!(
            (top - surface).abs() <= l0,
            "x = {x}: top wall {top}, slope {surface}"
        );
    }
}

#[test]
fn the_paddle_follows_its_motion() {
    let mut c = reflective();
    c.solver.end_time = 0.6;
    let mut run = FlumeRun::new(&c.clone().check().unwrap()).unwrap();
    let face: Vec<usize> = {
        let p = run.simulation().particles();
        (0..p.len())
            .filter(|&i| p.group[i] == 1 && p.kind[i] == ParticleKind::Wall)
            .collect()
    };
    assert!(!face.is_empty());
    run.run(|_| true).unwrap();
    let paddle = wavemaker::PistonWaveMaker {
        amplitude: 0.2,
        period: 3.0,
        ramp_periods: 1.0,
        periods: None,
    };
    let t = run.simulation().time();
    let p = run.simulation().particles();
    for &i in &face {
        assert!(
            (p.x[i] - paddle.position(t)).abs() < 1e-9,
            "{} vs {}",
            p.x[i],
            paddle.position(t)
        );
        assert!((p.vx[i] - paddle.speed(t)).abs() < 1e-9);
    }
    assert!(paddle.position(t) > 0.01);
}

/// A gentle wave in a flume without structure, long enough that the end wall's reflection reaches
/// the gauges only after the measured crests: H against Biesel's piston theory, L against linear
/// theory, at l0 = 0.01 m.
#[test]
fn gentle_wave_matches_piston_and_linear_theory() {
    let c = case(
        r#"{"wave": {"amplitude": 0.03, "period": 1.5},
            "breakwater": {"kind": "none"},
            "flume": {"length": 6.0, "breakwater_x": 5.0},
            "solver": {"particle_spacing": 0.01, "end_time": 6.0}}"#,
    );
    let mut run = FlumeRun::new(&c.clone().check().unwrap()).unwrap();
    run.run(|_| true).unwrap();
    let r = run.result();
    let w = &r.waves;
    println!(
        "gentle wave A = 0.03 m, T = 1.5 s, l0 = 0.01 m: H = {:.4} m (piston theory {:.4}, {:+.1} %), \
         L = {:.3} m (linear {:.3}, {:+.1} %), C = {:.3} m/s, from {} heights, gauges {:?}, wall {:.1} s",
        w.h,
        w.h_piston_theory,
        100.0 * (w.h / w.h_piston_theory - 1.0),
        w.l,
        w.l_linear,
        100.0 * (w.l / w.l_linear - 1.0),
        w.c,
        w.heights.len(),
        w.gauges
            .iter()
            .map(|g| (g.name.clone(), g.x, g.window_end, g.crests.len()))
            .collect::<Vec<_>>(),
        r.run.wall_seconds
    );
    assert!(w.h_measured && w.c_measured);
    assert!((w.h / w.h_piston_theory - 1.0).abs() < 0.2);
    assert!((w.l / w.l_linear - 1.0).abs() < 0.1);
}

/// The study's case 8 on the reflective breakwater, the full 8 s at the study's resolution.
#[test]
fn study_case_8_reflective_overtops() {
    let c = reflective();
    let mut run = FlumeRun::new(&c.clone().check().unwrap()).unwrap();
    run.run(|_| true).unwrap();
    let r = run.result();
    let o = &r.overtopping;
    println!(
        "case 8 reflective l = 0.6, h' = 0.05, hc = 0.04, l0 = 0.02: B = {}, d = {}, Q = {:.5} m²/wave, Q/HL = {:.5} \
         (quantum {:.5}), H = {:.4} m, L = {:.3} m, C = {:.3} m/s, {} particles, {} steps, wall {:.2} s, \
         {:.0} particle-steps/s, {} left the domain",
        o.b,
        o.d,
        o.q,
        o.q_over_hl,
        o.quantum_q_over_hl,
        r.waves.h,
        r.waves.l,
        r.waves.c,
        r.particles.total,
        r.run.steps,
        r.run.wall_seconds,
        r.run.particle_steps_per_second,
        r.particles.left_domain
    );
    assert!((r.run.end_time - 8.0).abs() < 1e-9);
    assert!(o.b > 0 && o.d > 0 && o.overtopped && o.waves_hit);
    let json = serde_json::to_value(&r).unwrap();
    for path in [
        "/overtopping/B",
        "/overtopping/d",
        "/overtopping/Q",
        "/overtopping/Q_over_HL",
        "/overtopping/area_per_particle",
        "/overtopping/quantum_Q_over_HL",
        "/waves/H",
        "/waves/L",
        "/waves/C",
        "/waves/L_linear",
        "/waves/H_piston_theory",
        "/structure/tan_theta",
        "/particles/fluid",
        "/particles/wall",
        "/particles/dummy",
        "/particles/left_domain",
        "/run/steps",
        "/run/dt_min",
        "/run/dt_max",
        "/run/wall_seconds",
        "/run/particle_steps_per_second",
    ] {
        let v = json
            .pointer(path)
            .unwrap_or_else(|| panic!("{path} missing"));
        assert!(v.as_f64().is_some_and(f64::is_finite), "{path} = {v}");
    }
    assert_eq!(json.pointer("/structure/kind").unwrap(), "reflective");
    assert!(json.pointer("/run/solver_version").unwrap().is_string());
}

/// Regression: in an empty flume (A = 0.01 m, T = 1.5 s, l0 = 0.01 m) the toe gauge at 4.9 m
/// counted a 6 mm bump at 1.62 s as the first wave (d = 1): it would have travelled 3 m/s, twice
/// as fast as any wave in 0.2 m of water. The recorded gauges of that run, through the flume's
/// crest rule: the bump is early, and no counted crest arrives before x / √(g (h + H)).
#[test]
fn start_up_disturbance_is_not_a_wave() {
    let text = include_str!("data/empty_flume_a0.01_t1.5_l0_0.01_gauges.csv");
    let rows: Vec<Vec<f64>> = text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("time"))
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    let time: Vec<f64> = rows.iter().map(|r| r[0]).collect();
    let (g, h, period, amplitude, l0) = (9.81, 0.2, 1.5, 0.01, 0.01);
    let h_piston = wavemaker::piston_wave_height(amplitude, period, h, g);
    let c_linear = wavemaker::linear_wavelength(period, h, g) / period;
    let rule = gauges::CrestRule::for_wave(period, h_piston, h, l0, (g, c_linear, 0.01));
    // What the counter alone made of the toe gauge (the old d).
    let toe: Vec<f64> = rows.iter().map(|r| r[3]).collect();
    let unfiltered = gauges::crests(&time, &gauges::smooth(&toe, rule.window), rule.threshold);
    let (kept, early) = rule.crests(&time, &toe, 4.9);
    let show = |c: &[gauges::Crest]| -> Vec<(f64, f64)> {
        c.iter().map(|c| (c.arrival, c.elevation)).collect()
    };
    println!(
        "toe gauge: counter alone {:?}; early {:?}; counted {:?}; first possible arrival {:.2} s",
        show(&unfiltered),
        show(&early),
        show(&kept),
        4.9 / rule.c_fast
    );
    assert!(
        unfiltered
            .first()
            .is_some_and(|c| (c.arrival - 1.6).abs() < 0.1 && c.elevation > 0.005),
        "the recorded bump: {unfiltered:?}"
    );
    assert!(
        early.iter().any(|c| (c.arrival - 1.6).abs() < 0.1),
        "{early:?}"
    );
    assert!(kept.iter().all(|c| c.arrival > 3.0), "{kept:?}");
    // The wave gauges at 1 and 2 m see the wave train itself: the rule leaves all of it.
    // (Only 4 and 2 crests in 8 s of a 1.5 s wave: the wave decays and the smoothed surface
    // often stays above still water between crests, so the counter does not re-arm — the
    // damping and the gauge noise of issues 15 and 22.4.)
    for (k, x) in [(1, 1.0), (2, 2.0)] {
        let eta: Vec<f64> = rows.iter().map(|r| r[k]).collect();
        let (kept, early) = rule.crests(&time, &eta, x);
        println!("g{k}: counted {:?}; early {:?}", show(&kept), show(&early));
        assert!(early.is_empty() && !kept.is_empty(), "g{k}: {early:?}");
    }
}

/// Still water 0.2 m deep on the lattice of spacing `l0` for x in [x0, x1] (a particle at the
/// centre of each cell), moved by a progressive linear wave of amplitude `amplitude` (m), wave
/// number `k` (1/m) and phase `phase` = ω t: each particle is displaced by the wave's orbit,
/// ξ = −a cosh(k y)/sinh(k h) sin(k x − ω t), ζ = a sinh(k y)/sinh(k h) cos(k x − ω t), so the
/// surface is η = a cos(k x − ω t) and the water conserves its area to first order, as the
/// solver's particles do; then jittered by up to `jitter` l0 in x and y (particles at rest are
/// never on their lattice).
fn water_in_a_wave(
    (x0, x1): (f64, f64),
    l0: f64,
    jitter: f64,
    (amplitude, k, phase): (f64, f64, f64),
) -> Particles {
    let depth = 0.2;
    let mut p = Particles::new();
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0 * jitter * l0
    };
    let columns = ((x1 - x0) / l0).round() as i64;
    let rows = (depth / l0).round() as i64;
    let sinh_kh = (k * depth).sinh();
    for i in 0..=columns {
        let x = x0 + i as f64 * l0;
        let (s, c) = (k * x - phase).sin_cos();
        for j in 0..rows {
            let y = (j as f64 + 0.5) * l0;
            let xi = -amplitude * (k * y).cosh() / sinh_kh * s;
            let zeta = amplitude * (k * y).sinh() / sinh_kh * c;
            let (dx, dy) = (next(), next());
            p.push(x + xi + dx, y + zeta + dy, ParticleKind::Fluid, 0);
        }
    }
    p
}

/// The strip gauges against a known surface: still water with a lattice jitter, and a prescribed
/// progressive wave (H = 16 mm, L = 1.9 m, T = 1.5 s, carried by the particles' orbits) read over
/// four periods, through the crest counter and the harmonic fit, by the box (|x − x_g| < w/2, the
/// gauge of `numerics.4`) and the hat (weight 1 − |x − x_g|/w, the flume's gauge from
/// `numerics.5`), w = 5 l0. Prints each one's noise floor per l0, the error that comes from the
/// particles alone:
///
/// | l0 | box: still / residual / crest-to-trough | hat: still / residual / fit H |
/// |---|---|---|
/// | 0.02 | 2.71 / 5.69 / 20.1 mm | 0.38 / 0.22 / 15.75 mm |
/// | 0.01 | 3.76 / 6.23 / 20.8 mm | 0.60 / 0.21 / 15.89 mm |
/// | 0.005 | 1.72 / 5.93 / 18.4 mm | 0.22 / 0.24 / 15.99 mm |
#[test]
fn strip_gauge_reads_a_known_surface() {
    let (x_gauge, period, amplitude) = (1.0, 1.5, 0.008);
    for l0 in [0.02, 0.01, 0.005] {
        let width = 5.0 * l0;
        let area = l0 * l0;
        let mut out = Vec::new();
        // Still water, jittered by ±0.2 l0, the lattice at 50 offsets from the gauge: the reading
        // is the depth to within one particle.
        let mut errors = Vec::new();
        let mut hat_errors = Vec::new();
        for k in 0..50 {
            let shift = (0.137 * k as f64).fract() * l0;
            let still = (0.0, 1.0, 0.0);
            let p = water_in_a_wave((x_gauge - 0.2 + shift, x_gauge + 0.3), l0, 0.2, still);
            gauges::strip_elevations(&p, &[x_gauge], width, area, 0.2, &mut out);
            errors.push(out[0]);
            gauges::hat_elevations(&p, &[x_gauge], width, area, 0.2, &mut out);
            hat_errors.push(out[0]);
        }
        let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
        // A wave of length 1.9 m travelling past the gauge, sampled every 0.01 s for 4 periods.
        let k = 2.0 * std::f64::consts::PI / 1.9;
        let omega = 2.0 * std::f64::consts::PI / period;
        let times: Vec<f64> = (0..600).map(|n| n as f64 * 0.01).collect();
        let mut hat = Vec::new();
        let eta: Vec<f64> = times
            .iter()
            .map(|&t| {
                let wave = (amplitude, k, omega * t);
                let p = water_in_a_wave((x_gauge - 0.3, x_gauge + 0.3), l0, 0.2, wave);
                gauges::hat_elevations(&p, &[x_gauge], width, area, 0.2, &mut out);
                hat.push(out[0]);
                gauges::strip_elevations(&p, &[x_gauge], width, area, 0.2, &mut out);
                out[0]
            })
            .collect();
        let hat_fit = gauges::harmonic_fit(&times, &hat, period, 0.0, 6.0).unwrap();
        let hat_rms = (hat_errors.iter().map(|e| e * e).sum::<f64>() / 50.0).sqrt();
        println!(
            "l0 = {l0} hat: still water rms {:.2} mm; fit {:.2} mm (residual {:.2} mm rms, 2nd harmonic {:.2})",
            hat_rms * 1e3,
            hat_fit.height * 1e3,
            hat_fit.residual_rms * 1e3,
            hat_fit.second_harmonic_ratio
        );
        let fit = gauges::harmonic_fit(&times, &eta, period, 0.0, 6.0).unwrap();
        // The strip averages the surface over its width: the wave it sees is a sinc(k w / 2)
        // smaller (0.1 % at 0.1 m width).
        let seen = 2.0 * amplitude * (k * width / 2.0).sin() / (k * width / 2.0);
        let ctt: Vec<f64> = gauges::crests(&times, &gauges::smooth(&eta, 19), 0.5 * amplitude)
            .iter()
            .filter(|c| c.has_trough)
            .map(|c| c.elevation - c.trough_before)
            .collect();
        let mean_ctt = ctt.iter().sum::<f64>() / ctt.len() as f64;
        println!(
            "l0 = {l0}: still water rms {:.2} mm ({:.2} l0); wave H = {:.1} mm: fit {:.2} mm \
             (residual {:.2} mm rms, 2nd harmonic {:.2}), crest-to-trough {:.2} mm ({} waves)",
            rms * 1e3,
            rms / l0,
            seen * 1e3,
            fit.height * 1e3,
            fit.residual_rms * 1e3,
            fit.second_harmonic_ratio,
            mean_ctt * 1e3,
            ctt.len()
        );
        // One particle in the strip is l0² / w = l0 / 5 of elevation: the still-water reading is
        // within about one of them.
        // Box: within about half a particle column of still water; the hat, a tenth of l0.
        assert!(rms < 0.5 * l0, "l0 = {l0}: box still-water rms {rms}");
        assert!(
            hat_rms < 0.1 * l0,
            "l0 = {l0}: hat still-water rms {hat_rms}"
        );
        // The hat reads the wave's height to 3 % and leaves a residual under a tenth of its
        // amplitude at every l0; the box leaves ten times more, whatever l0, and its
        // crest-to-trough height reads its noise peaks as crests (over 10 % high).
        assert!(
            (hat_fit.height - seen).abs() < 0.03 * seen,
            "l0 = {l0}: {hat_fit:?}"
        );
        assert!(
            hat_fit.residual_rms < 0.1 * amplitude,
            "l0 = {l0}: {hat_fit:?}"
        );
        assert!(
            fit.residual_rms > 10.0 * hat_fit.residual_rms,
            "l0 = {l0}: {fit:?}"
        );
        assert!(
            ctt.len() >= 3 && mean_ctt > 1.1 * seen,
            "l0 = {l0}: {ctt:?}"
        );
    }
}

/// Regression: case 8 on the transmissive plate at h' = 0.15 m, l0 = 0.02 m (figure 10): one
/// step at t = 6.89 s ended at Courant 0.605 and threw a particle out through the top of the
/// flume at 7.7 m/s (left_domain = 1). Under the default Courant limit that step is taken again
/// with half the Δt: nothing leaves and no step ends above the limit. The spike is that of
/// `numerics.6`'s scheme (the `minimum` gradient at full weight, the guard at 0.5 l0, the paddle
/// without its foot), which the test therefore asks for; with the corrective matrix, or with the
/// foot, or with `numerics.9`'s weak minimum, this run has no step to redo.
#[test]
fn a_pressure_spike_does_not_throw_water_out_of_the_flume() {
    let mut c = transmissive(0.15);
    c.breakwater.crest_height = 0.04;
    c.solver.params = c.solver.params.with_numerics_8();
    c.solver.params.numerics.pressure_gradient = overtop_mps::PressureGradient::Minimum;
    c.flume.paddle_foot = false;
    let limit = c.solver.params.courant_limit.expect("on by default");
    let mut run = FlumeRun::new(&c.clone().check().unwrap()).unwrap();
    run.run(|_| true).unwrap();
    let r = run.result();
    println!(
        "B = {}, left the domain {}, largest Courant number {:.3}, {} of {} steps redone",
        r.overtopping.b,
        r.particles.left_domain,
        r.run.max_courant,
        r.run.redone_steps,
        r.run.steps
    );
    assert_eq!(r.particles.left_domain, 0, "{:?}", r.particles.departures);
    assert!(r.run.max_courant <= limit);
    assert!(
        r.run.redone_steps >= 1,
        "the spike is no longer there to test"
    );
}

/// Regression: the study's case 2 (T = 1 s, Biesel H = 0.41 m in 0.2 m of water) breaks at the
/// paddle and throws spray above the 0.6 m side walls near x = 1–1.6 m; with the domain's top at
/// the walls' height five particles counted as lost in the first 2.7 s (at 1.81–2.65 s). Spray over
/// the flume falls back in (3 of the 4 particles that rise above the walls by 2.7 s). One particle, thrown up at 7.7 m/s by a pressure kick at the surface
/// (the mechanism of issue 22.3, which the Courant limit does not remove here), still leaves,
/// through the domain's top at four times the walls' height at 2.62 s. That spray is
/// `numerics.8`'s, whose scheme the test therefore asks for: with `numerics.9`'s no particle
/// rises above the walls in these 2.7 s, and none is lost.
#[test]
fn spray_above_the_walls_falls_back_into_the_flume() {
    let mut c = reflective();
    c.wave.case = Some(2);
    c.breakwater.toe_depth = 0.0;
    c.solver.params = c.solver.params.with_numerics_8();
    c.solver.end_time = 2.7;
    let wall_height = c.flume.wall_height;
    let mut run = FlumeRun::new(&c.clone().check().unwrap()).unwrap();
    let mut above = std::collections::BTreeSet::new();
    run.run(|run| {
        let p = run.simulation().particles();
        for i in 0..p.len() {
            if p.kind[i] == ParticleKind::Fluid && p.y[i] > wall_height {
                above.insert(p.id[i]);
            }
        }
        true
    })
    .unwrap();
    let r = run.result();
    let p = run.simulation().particles();
    let back = (0..p.len())
        .filter(|&i| above.contains(&p.id[i]) && p.kind[i] == ParticleKind::Fluid)
        .count();
    println!(
        "{} particles rose above the {wall_height} m walls, {back} fell back; left the domain {}: {:?}",
        above.len(),
        r.particles.left_domain,
        r.particles.departures
    );
    // Before, a particle above the walls was lost in the same step: none could fall back. Today
    // 3 of the 4 that rose do, and the fourth is the ejected one.
    assert!(back >= 1, "{back} of {} fell back", above.len());
    let ceiling = overtop_mps::flume::geometry::SPRAY_CEILING * wall_height;
    for d in &r.particles.departures {
        assert!(d.y >= ceiling, "{d:?} left below the ceiling");
    }
    assert!(r.particles.left_domain <= 1, "{:?}", r.particles.departures);
}

/// Issue 16, item 2: overtopping measured wave by wave. A short flume (toe at 2.5 m, T = 1.5 s,
/// A = 0.08 m, crest 0.04 m, l0 = 0.025 m) overtops at every wave; six periods after one skipped
/// are measured. Measured here (`numerics.7`): B = 10, 11, 6, 6, 7, 7 per wave, where the
/// study's single window (B over the run over the crests the toe gauge counted) says 58 / 7. The
/// crest was 0.02 m until `numerics.6` (B = 4, 4, 4, 3, 3, 4); with the corrective matrix that
/// crest lets 14, 12, 9, 7, 3, 1 through: the 46 particles (0.029 m²) leave 2.5 m of flume
/// 11.5 mm lower, most of the 20 mm freeboard — a short flume drains itself into the reservoir.
#[test]
fn overtopping_is_measured_wave_by_wave() {
    let mut c = case(
        r#"{"wave": {"amplitude": 0.08, "period": 1.5},
            "flume": {"length": 4, "breakwater_x": 2.5},
            "breakwater": {"kind": "reflective", "crest_height": 0.04, "toe_depth": 0.05, "slope_length": 0.4},
            "solver": {"particle_spacing": 0.025},
            "measurement": {"waves": 6}}"#,
    );
    c.solver.end_time = c.measurement_end_time().unwrap();
    let mut run = FlumeRun::new(&c.clone().check().unwrap()).unwrap();
    run.run(|_| true).unwrap();
    let r = run.result();
    let o = &r.overtopping;
    let w = o.per_wave.as_ref().expect("waves were measured");
    let single = o.single_window.as_ref().expect("beside the measured waves");
    println!(
        "per wave B {:?} from {:.3} s ({}), Q/HL {:?}; single window B {} d {}",
        w.b, w.first_window_start, w.anchor, w.q_over_hl, single.b, single.d
    );
    assert_eq!((w.waves_requested, w.skip_waves, w.waves), (6, 1, 6));
    assert_eq!(w.anchor, "overtopping phase");
    // The headline figures are the measured waves': d their number, Q the mean volume.
    assert_eq!((o.d, o.b), (6, w.b.iter().sum::<usize>()));
    let q = w.q.as_ref().unwrap();
    assert!(
        (q.mean - o.q).abs() < 1e-15
            && (o.q - o.b as f64 / 6.0 * o.area_per_particle).abs() < 1e-15
    );
    let hl = r.waves.h * r.waves.l;
    assert!((w.q_over_hl.as_ref().unwrap().mean - o.q / hl).abs() < 1e-12);
    assert!(o.b <= single.b, "the measured windows are part of the run");
    // A regular wave train spills at every wave, and about the same each time.
    assert!(w.b.iter().all(|&b| b >= 1), "{:?}", w.b);
    let std = q.std.unwrap();
    assert!(std < 0.5 * q.mean, "{:?}", w.b);
    let [lo, hi] = q.ci95.unwrap();
    assert!(lo > 0.0 && lo < q.mean && q.mean < hi);
    // The windows' edges fall between spills: few entries within T/10 of an edge.
    let t = w.period;
    let last = w.first_window_start + w.waves as f64 * t;
    let mut entries = Vec::new();
    let mut before = 0.0;
    for &[time, count] in &o.b_series {
        if time >= w.first_window_start && time < last {
            entries.extend(std::iter::repeat_n(time, (count - before) as usize));
        }
        before = count;
    }
    let near_edge = entries
        .iter()
        .filter(|&&time| {
            let phase = (time - w.first_window_start).rem_euclid(t);
            phase < 0.1 * t || phase > 0.9 * t
        })
        .count();
    assert!(
        near_edge * 10 <= entries.len(),
        "{near_edge} of {entries:?}"
    );
}

/// Case 8 at l0 = 0.01 m for 3 s, and every fluid particle that is ever behind the paddle's face.
fn water_behind_the_paddle(paddle_foot: bool) -> Vec<(f64, u32, f64, f64)> {
    let mut c = reflective();
    c.solver.params.particle_spacing = 0.01;
    c.solver.end_time = 3.0;
    c.flume.paddle_foot = paddle_foot;
    let mut run = FlumeRun::new(&c.clone().check().unwrap()).unwrap();
    let face: Vec<usize> = {
        let p = run.simulation().particles();
        (0..p.len())
            .filter(|&i| p.group[i] == geometry::PADDLE && p.kind[i] == ParticleKind::Wall)
            .collect()
    };
    let mut behind = Vec::new();
    let outcome = run.run(|r| {
        let p = r.simulation().particles();
        let x_face = p.x[face[0]];
        behind.extend(
            (0..p.len())
                .filter(|&i| p.kind[i] == ParticleKind::Fluid && p.x[i] < x_face)
                .map(|i| (r.simulation().time(), p.id[i], p.x[i] - x_face, p.y[i])),
        );
        behind.is_empty()
    });
    let r = run.result();
    println!(
        "paddle foot {paddle_foot}: {} steps to {:.3} s, largest Courant number {:.3}, {} redone, \
         {} left the domain; behind the face: {behind:?}",
        r.run.steps, r.run.end_time, r.run.max_courant, r.run.redone_steps, r.particles.left_domain
    );
    assert!(outcome.is_ok() || !behind.is_empty(), "{outcome:?}");
    behind
}

/// Issue 15, item 3, on the default paddle (with its foot, `numerics.8`): at l0 = 0.01 m no
/// fluid particle of case 8 ever gets behind the paddle's face (without the foot one does at
/// 2.85 s, below).
#[test]
fn no_water_slips_under_the_default_paddle_at_l0_0_01() {
    assert_eq!(water_behind_the_paddle(true), []);
}

/// What the foot prevents, on the paddle without it (`flume.paddle_foot = false`, `numerics.7`'s
/// paddle): at l0 = 0.01 m case 8's water slips under it. A fluid particle sinks into the corner
/// under the face's lowest particle (one spacing over the bottom) while the paddle retreats and
/// is crushed there when it advances: particle 1572 goes behind the face at t = 2.847 s (0.06 l0
/// behind it, 0.64 l0 over the bottom) and leaves the flume at 5.15 s; every 0.01 m run of the
/// resolution ladder lost one or two particles this way until `numerics.8`.
#[test]
#[ignore = "slow (3 s at l0 = 0.01 m): shows the particle that slips under the paddle without its foot"]
fn water_slips_under_the_paddle_without_its_foot() {
    let behind = water_behind_the_paddle(false);
    assert!(!behind.is_empty());
    assert!(behind[0].0 < 3.0, "{behind:?}");
}
