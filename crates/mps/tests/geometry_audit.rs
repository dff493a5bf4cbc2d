//! The flume's geometry audit (`flume::audit`): holes in the walls are found, and no case a spec
//! may ask for has one.

use overtop_mps::flume::audit::Need;
use overtop_mps::flume::{FlumeCase, geometry};
use overtop_mps::{MpsError, ParticleKind, Particles};

fn case(kind: &str, toe_depth: f64, crest_height: f64, slope_length: f64, l0: f64) -> FlumeCase {
    let plate = (2.0 * l0).max(0.04);
    serde_json::from_str(&format!(
        r#"{{"wave": {{"case": 8}},
            "breakwater": {{"kind": "{kind}", "slope_length": {slope_length}, "toe_depth": {toe_depth},
                            "crest_height": {crest_height}, "plate_thickness": {plate}}},
            "solver": {{"particle_spacing": {l0}, "end_time": 8.0}}}}"#
    ))
    .unwrap()
}

/// Regression: with `toe_depth` 0.15 m at l0 = 0.02 m the lowest dummy row under the transmissive
/// plate's foot lacked x = 5.00 and 5.02 m, and with 0.2 m it lacked 5.06–5.14 m and the row above
/// 5.10 m: the wall particles above them read a low number density (the red patch of the fig. 10
/// snapshot at t = 6.58 s).
#[test]
fn transmissive_plate_foot_has_its_dummies() {
    for (toe_depth, missing) in [
        (0.15, vec![(5.00, -0.04), (5.02, -0.04)]),
        (
            0.2,
            vec![
                (5.06, -0.04),
                (5.08, -0.04),
                (5.10, -0.04),
                (5.12, -0.04),
                (5.14, -0.04),
                (5.10, -0.02),
            ],
        ),
    ] {
        let c = case("transmissive", toe_depth, 0.04, 0.6, 0.02)
            .check()
            .unwrap();
        let g = geometry::build(&c).unwrap();
        println!("h' = {toe_depth}: {}", g.audit.summary());
        assert!(g.audit.passed());
        let p = &g.particles;
        let re = c.solver.params.re_max();
        let mut needed = 0;
        for (x, y) in missing {
            let held = (0..p.len())
                .find(|&i| (p.x[i] - x).abs() < 1e-9 && (p.y[i] - y).abs() < 1e-9)
                .map(|i| p.kind[i]);
            // Where a wall particle has the point in its kernel support, it must be a dummy now;
            // the rest of the reported row lies deep inside plate and bottom, in nobody's support.
            let supports_a_wall = (0..p.len()).any(|i| {
                p.kind[i] == ParticleKind::Wall
                    && ((p.x[i] - x).powi(2) + (p.y[i] - y).powi(2)).sqrt() <= re + 1e-9
            });
            println!("  ({x}, {y}): {held:?}, in a wall particle's support: {supports_a_wall}");
            if supports_a_wall {
                needed += 1;
                assert_eq!(
                    held,
                    Some(ParticleKind::Dummy),
                    "h' = {toe_depth}: ({x}, {y})"
                );
            }
        }
        assert!(needed >= 2, "h' = {toe_depth}: {needed}");
    }
}

/// The audit finds a hole: take out one dummy below the bottom wall and one wall particle of the
/// slope, and it names both points and what needs them.
#[test]
fn the_audit_finds_a_removed_particle() {
    let c = case("reflective", 0.05, 0.04, 0.6, 0.02).check().unwrap();
    let g = geometry::sample(&c).unwrap();
    assert!(g.audit.passed(), "{}", g.audit.summary());
    let at = |p: &Particles, x: f64, y: f64| {
        (0..p.len())
            .find(|&i| (p.x[i] - x).abs() < 1e-9 && (p.y[i] - y).abs() < 1e-9)
            .unwrap()
    };
    // Without the dummy two rows below the bottom at x = 3 m, and with the slope's wall particle
    // at the toe demoted to a dummy.
    let dummy = at(&g.particles, 3.0, -0.04);
    assert_eq!(g.particles.kind[dummy], ParticleKind::Dummy);
    let mut p = Particles::new();
    for i in (0..g.particles.len()).filter(|&i| i != dummy) {
        let q = &g.particles;
        p.push(q.x[i], q.y[i], q.kind[i], q.group[i]);
    }
    let wall = at(&p, 5.0, 0.14);
    assert_eq!(p.kind[wall], ParticleKind::Wall);
    p.kind[wall] = ParticleKind::Dummy;
    let audit = geometry::audit(&c, &p).unwrap();
    println!("{}", audit.summary());
    assert!(!audit.passed());
    let find = |x: f64, y: f64| {
        audit
            .holes
            .iter()
            .find(|h| (h.x - x).abs() < 1e-9 && (h.y - y).abs() < 1e-9)
            .copied()
    };
    let hole = find(3.0, -0.04).expect("the removed dummy");
    assert_eq!((hole.need, hole.found), (Need::Support, None));
    let hole = find(5.0, 0.14).expect("the demoted wall particle");
    assert_eq!(
        (hole.need, hole.found),
        (Need::Wall, Some(ParticleKind::Dummy))
    );
    assert_eq!(audit.defects, 2, "{:?}", audit.holes);
    // A particle moved off the lattice, or fluid put inside a solid, is misplaced.
    let mut moved = p.clone();
    moved.x[wall] += 0.3 * 0.02;
    let fluid = (0..moved.len())
        .find(|&i| moved.kind[i] == ParticleKind::Fluid)
        .unwrap();
    (moved.x[fluid], moved.y[fluid]) = (6.0, 0.1);
    let audit = geometry::audit(&c, &moved).unwrap();
    let misplaced = audit.holes.iter().filter(|h| h.need == Need::Misplaced);
    assert_eq!(misplaced.count(), 2, "{:?}", audit.holes);
    // `build` refuses such a geometry with an error that names the first hole.
    let error = MpsError::Geometry(audit.summary()).to_string();
    assert!(error.contains("(3.0000, -0.0400) m"), "{error}");
}

/// Every combination a lab would sweep: both kinds, toe depths 0 … h (the study's and ones in
/// between), crest heights, slope lengths and spacings from 0.005 to 0.04 m.
#[test]
fn no_case_of_the_sweep_ranges_has_a_hole() {
    let spacings = [0.04, 0.025, 0.02, 0.0125, 0.01, 0.0075, 0.005];
    let toe_depths = [0.0, 0.05, 0.1, 0.13, 0.15, 0.163, 0.17, 0.185, 0.19, 0.2];
    let crests = [0.02, 0.04, 0.08];
    let slopes = [0.2, 0.6, 1.0];
    let mut audited = 0;
    for &l0 in &spacings {
        for kind in ["reflective", "transmissive"] {
            for (k, &toe_depth) in toe_depths.iter().enumerate() {
                for (m, &crest) in crests.iter().enumerate() {
                    for (n, &slope) in slopes.iter().enumerate() {
                        // Finer, the full grid costs minutes: a third of it at 0.0125 m, and
                        // below that every toe depth with a few crest heights and slope lengths.
                        let subset = if l0 < 0.0125 {
                            9
                        } else if l0 < 0.02 {
                            3
                        } else {
                            1
                        };
                        let diagonal = (m, n) == (k % 3, (k / 3) % 3);
                        if (k + m + n) % subset != 0 && !(subset == 9 && diagonal) {
                            continue;
                        }
                        let c = case(kind, toe_depth, crest, slope, l0).check().unwrap();
                        let g = geometry::sample(&c).unwrap();
                        assert!(
                            g.audit.passed(),
                            "{kind} h' = {toe_depth}, hc = {crest}, l = {slope}, l0 = {l0}: {}",
                            g.audit.summary()
                        );
                        audited += 1;
                    }
                }
            }
        }
    }
    println!("{audited} geometries audited");
    assert!(audited > 650);
}

/// An empty flume and the textbook's radii (3.1 l0 for the Laplacian: four layers) pass too.
#[test]
fn empty_flume_and_wide_radii_pass() {
    let mut c: FlumeCase = serde_json::from_str(
        r#"{"wave": {"amplitude": 0.01, "period": 1.5}, "breakwater": {"kind": "none"},
            "solver": {"particle_spacing": 0.01}}"#,
    )
    .unwrap();
    let g = geometry::build(&c.clone().check().unwrap()).unwrap();
    assert!(g.audit.passed() && g.audit.sources > 10_000);
    c.breakwater = case("transmissive", 0.17, 0.04, 0.6, 0.01).breakwater;
    c.solver.params.radius_laplacian = 3.1;
    let g = geometry::build(&c.check().unwrap()).unwrap();
    assert!(g.audit.passed(), "{}", g.audit.summary());
}
