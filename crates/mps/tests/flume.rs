//! The wave flume: geometry, wave maker, waves against theory, and the study's case 8.

use overtop_mps::flume::{FlumeCase, FlumeRun, geometry, wavemaker};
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

/// Closest pair distance, by brute force over a cell sort on x.
fn closest_pair(p: &Particles) -> f64 {
    let mut order: Vec<usize> = (0..p.len()).collect();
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
/// (12 particles within 2.1 l0) and that its 8 nearest lattice neighbours are fluid or wall, never
/// dummy or missing: wall layers complete, no gaps at corners, slopes closed.
fn check_supports(p: &Particles, l0: f64, depth: f64) -> usize {
    let mut checked = 0;
    for i in 0..p.len() {
        if p.kind[i] != ParticleKind::Fluid || p.y[i] > depth - 2.5 * l0 {
            continue;
        }
        let mut within = 0;
        for j in 0..p.len() {
            let r = ((p.x[i] - p.x[j]).powi(2) + (p.y[i] - p.y[j]).powi(2)).sqrt();
            if j != i && r < 2.1 * l0 {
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
    ] {
        c.validate().unwrap();
        let g = geometry::build(&c).unwrap();
        let p = &g.particles;
        let counts = p.counts();
        let l0 = g.spacing;
        let closest = closest_pair(p);
        let checked = check_supports(p, l0, c.flume.depth);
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
    let g = geometry::build(&c).unwrap();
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
    let mut run = FlumeRun::new(&c).unwrap();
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
    let mut run = FlumeRun::new(&c).unwrap();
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
    let mut run = FlumeRun::new(&c).unwrap();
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
