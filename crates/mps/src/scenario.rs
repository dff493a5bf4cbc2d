//! What a simulation starts from: particles, the domain, and the prescribed motions of walls.

use crate::particles::{MotionGroup, ParticleKind, Particles};

/// Rigid motion prescribed for a group of wall and dummy particles (a wave paddle, say). The solver only
/// moves the boundary; it never special-cases what drives it.
pub trait BoundaryMotion: Send + Sync + std::fmt::Debug {
    /// Displacement (m) from the rest position at time `t` (s).
    fn displacement(&self, t: f64) -> [f64; 2];
    /// Velocity (m/s) at time `t` (s), the exact derivative of [`BoundaryMotion::displacement`].
    fn velocity(&self, t: f64) -> [f64; 2];
    /// Feedback between steps: from time `t` on the boundary moves with its prescribed motion plus
    /// `extra_velocity` (m/s), which replaces the last call's, its displacement continuous at `t`
    /// (an absorbing wave paddle steers this way). A motion that cannot be steered ignores it.
    fn steer(&mut self, _t: f64, _extra_velocity: [f64; 2]) {}
}

/// Axis-aligned box (m). Fluid that leaves it is marked [`ParticleKind::Outside`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Domain {
    /// Left bound (m).
    pub x_min: f64,
    /// Right bound (m).
    pub x_max: f64,
    /// Bottom bound (m).
    pub y_min: f64,
    /// Top bound (m).
    pub y_max: f64,
}

impl Domain {
    /// True when (x, y) lies inside the box (bounds included).
    #[inline(always)]
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.x_min && x <= self.x_max && y >= self.y_min && y <= self.y_max
    }
}

/// A complete initial state.
#[derive(Debug)]
pub struct Scenario {
    /// Initial particles.
    pub particles: Particles,
    /// Computational domain.
    pub domain: Domain,
    /// Prescribed motions: particles of group `g ≥ 1` follow `motions[g − 1]`.
    pub motions: Vec<Box<dyn BoundaryMotion>>,
}

/// Samples a geometry on the square lattice of spacing `l0` (lattice points (i l0, j l0)).
///
/// `solid_depth(x, y)` is `None` in the open fluid region and, for a solid point, `Some(d)` with `d` the
/// distance (m) to the fluid region (0 on the wall surface). A solid point at depth < l0/2 becomes a wall
/// particle, one at depth ≤ `re_max` a dummy particle: one wall layer plus ceil(re_max/l0) − 1 dummy
/// layers behind a straight wall, and corners filled without gaps or overlaps because every lattice point
/// is classified exactly once.
#[derive(Debug, Clone, Copy)]
pub struct LatticeSampler {
    /// Lattice spacing l0 (m).
    pub l0: f64,
    /// Largest effective radius (m): how deep the dummy layers reach.
    pub re_max: f64,
}

impl LatticeSampler {
    /// Refuses, before anything is allocated, a lattice box of more points than
    /// [`crate::params::check_lattice_points`] allows; the error names `particle_spacing`.
    pub fn check_capacity(&self, (i0, i1): (i64, i64), (j0, j1): (i64, i64)) -> crate::Result<()> {
        let points = (i1 - i0 + 1).max(0) as u128 * (j1 - j0 + 1).max(0) as u128;
        crate::params::check_lattice_points(points, self.l0)
    }

    /// Adds the particles of the lattice points `[i0, i1] × [j0, j1]`: solid ones by `solid_depth`, fluid
    /// ones where `is_fluid` holds (the others stay empty).
    pub fn sample(
        &self,
        particles: &mut Particles,
        (i0, i1): (i64, i64),
        (j0, j1): (i64, i64),
        solid_depth: impl Fn(f64, f64) -> Option<f64>,
        is_fluid: impl Fn(f64, f64) -> bool,
        group: MotionGroup,
    ) {
        for j in j0..=j1 {
            for i in i0..=i1 {
                let (x, y) = (i as f64 * self.l0, j as f64 * self.l0);
                match solid_depth(x, y) {
                    Some(d) if d < 0.5 * self.l0 => {
                        particles.push(x, y, ParticleKind::Wall, group);
                    }
                    Some(d) if d <= self.re_max + 1e-9 * self.l0 => {
                        particles.push(x, y, ParticleKind::Dummy, group);
                    }
                    Some(_) => {}
                    None if is_fluid(x, y) => {
                        particles.push(x, y, ParticleKind::Fluid, crate::particles::STATIC);
                    }
                    None => {}
                }
            }
        }
    }
}

/// Solid depth of an open-topped rectangular tank with wall surfaces at x = `x0`, x = `x1` and y = `y0`
/// (m): `None` strictly inside, else the distance to the open interior (x0, x1) × (y0, ∞).
pub fn tank_solid_depth(x: f64, y: f64, x0: f64, x1: f64, y0: f64, l0: f64) -> Option<f64> {
    let eps = 1e-6 * l0;
    if x > x0 + eps && x < x1 - eps && y > y0 + eps {
        return None;
    }
    let dx = (x0 - x).max(x - x1).max(0.0);
    let dy = (y0 - y).max(0.0);
    Some((dx * dx + dy * dy).sqrt())
}
