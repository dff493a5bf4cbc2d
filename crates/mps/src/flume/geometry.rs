//! The flume's particles: tank, piston paddle and breakwater sampled on one square lattice.
//!
//! Solids are described as closed polygons; the *wettable region* F is the open tank (x between the
//! paddle's farthest retreat and the end wall, y above the bottom) minus the solids. Every lattice
//! point is classified once, by its distance to the nearest lattice point of F:
//! * a point of F below the still-water level (and right of the paddle) is fluid;
//! * a solid point that is one of the 8 lattice neighbours of an F point is a wall particle, so every
//!   wetted face — slopes and corners included — is closed by an 8-connected wall layer;
//! * a solid point within re_max + l0 of F is a dummy particle (behind a straight wall that gives
//!   ceil(re_max / l0) layers in all, as DESIGN §3.1 asks), deeper ones are left out.
//!
//! Because every point is visited once there are neither overlaps nor gaps. The paddle is sampled
//! apart (one wall column and its dummy columns, moving as motion group 1) and the static walls
//! leave the region it sweeps free. The paddle slides over the bottom's wall row, so its lowest
//! lattice particle is one spacing above it; with `flume.paddle_foot` a [`PADDLE_FOOT`] particle,
//! the flume's one point off the lattice, closes the gap between them.

use super::audit::GeometryAudit;
use super::spec::{BreakwaterKind, CheckedCase, FlumeCase};
use crate::error::{MpsError, Result};
use crate::params::check_lattice_points;
use crate::particles::{MotionGroup, ParticleKind, Particles, STATIC};
use crate::scenario::Domain;

/// Top of the computational domain over the side walls' height: a fluid particle must be thrown
/// to four times the walls' height (2.4 m for the default 0.6 m walls, at 6 m/s or more from their
/// top) before it counts as lost.
pub const SPRAY_CEILING: f64 = 4.0;

/// Motion group of the paddle's particles.
pub const PADDLE: MotionGroup = 1;

/// Height of the paddle's foot over the bottom, in spacings (`flume.paddle_foot`, the default
/// from `numerics.8`): a wall particle on the face at (0, l0/2), between the face's lowest lattice
/// particle (0, l0) and the bottom's wall row (y = 0), which the paddle slides over. Without it the
/// corner under the face is open: a fluid particle at about l0/2 above the bottom is half a spacing
/// from both, where the collision guard (α_c = 0.5) does not reach it and the pressure, clipped at
/// 0 while the paddle retreats, does not hold it; the advancing face then crushes it against the
/// bottom. At l0 = 0.01 m, case 8 (reflective, l = 0.6, h' = 0.05, hc = 0.04 m, 8 s), every run
/// of the resolution ladder lost one or two particles this way (one at t = 2.85 s: 0.06 l0 in
/// front of the face at 0.64 l0, at 95 kPa and then 39 MPa within a step, thrown through the
/// bottom); at 0.005 m the first went at 0.43 s. Measured without and with the foot (replicates,
/// mean ± standard deviation), first with `numerics.6`'s `minimum` gradient:
/// * case 8 at 0.01 m (3 replicates): lost 1, 1, 1 particles without it, 0, 0, 0 with it;
///   B 102 ± 6 against 99 ± 1, H at the toe 0.099 ± 0.002 against 0.101 ± 0.002 m;
/// * case 8 at 0.005 m, 1 s: lost 1 without, 0 with;
/// * case 8 at 0.02 m (4 replicates): B 10.8 ± 2.9 against 11.0 ± 2.2, H 0.097 ± 0.005 against
///   0.097 ± 0.002 m; the largest Courant number 0.21–0.28 against 0.27–0.40;
/// * but a short flume (toe at 2.5 m, A = 0.08 m, T = 1.5 s, l0 = 0.025 m, six waves measured; 3
///   replicates) made a lower wave with it: H 0.089 ± 0.004 against 0.081 ± 0.002 m, B 22.3 ±
///   0.6 against 17.0 ± 3.6 (the foot's number density and pressure stay high, and it pushed the
///   water off the paddle's foot; a dummy foot did the same), so it stayed an option.
///
/// With the corrective-matrix gradient (`numerics.7`) that price is gone, and the foot became the
/// default (`numerics.8`):
/// * the short flume: H 0.092 ± 0.006 m without and 0.097 ± 0.006 m with it, B 52.0 ± 2.6 and
///   52.3 ± 2.1, nothing lost (3 replicates each, crest 0.02 m);
/// * figures 7 and 10 at 0.02 and 0.01 m (20 runs): nothing lost with it, 2–3 particles in every
///   0.01 m run without; B moves within the replicates' spread (−3 … +2 at 0.02 m, −15 … +10 at
///   0.01 m);
/// * case 8 at 0.005 m for 8 s: nothing lost with it (5 and 8 without, `numerics.5` and `.6`);
/// * the wave case at 0.02 m: the gentle wave's decay 0.069 ± 0.025 against 0.074 ± 0.045 1/m (5
///   replicates), case 8's crest-to-trough change −17.0 ± 4.3 % against −13.5 ± 3.6 %, the
///   celerities within 1 %, and case 8's largest Courant number 0.25–0.27 against 0.37–0.49 (the
///   paddle's open corner was where it peaked).
///
/// Measured after the switch, the gentle wave at l0 = 0.01 m falls −15.1 ± 3.2 % from 1 to
/// 4.5 m between the end gauges with it against −8.5 ± 3.5 % without it (four replicates each;
/// `validation::wave`), but by the exponential fit over all eight gauges −11.9 ± 1.8 % against
/// −10.1 ± 1.6 %: the foot costs that wave 1.8 ± 1.2 points. The foot's neighbours are half a
/// spacing away, so its number density, and the pressure the PPE gives it, stay high.
pub const PADDLE_FOOT: f64 = 0.5;

/// A closed polygon (vertices in order, m).
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon(pub Vec<[f64; 2]>);

impl Polygon {
    fn rect(x0: f64, x1: f64, y0: f64, y1: f64) -> Self {
        Self(vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    }

    /// True inside or within `eps` of the boundary.
    pub fn contains(&self, x: f64, y: f64, eps: f64) -> bool {
        let v = &self.0;
        // Outside the bounding box (widened by eps) nothing below can be true: the quick answer
        // for most of the flume.
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &[vx, vy] in v {
            (x0, x1, y0, y1) = (x0.min(vx), x1.max(vx), y0.min(vy), y1.max(vy));
        }
        if x < x0 - eps || x > x1 + eps || y < y0 - eps || y > y1 + eps {
            return false;
        }
        let mut inside = false;
        for k in 0..v.len() {
            let [ax, ay] = v[k];
            let [bx, by] = v[(k + 1) % v.len()];
            if segment_distance(x, y, ax, ay, bx, by) <= eps {
                return true;
            }
            if (ay > y) != (by > y) && x < ax + (y - ay) / (by - ay) * (bx - ax) {
                inside = !inside;
            }
        }
        inside
    }
}

fn segment_distance(x: f64, y: f64, ax: f64, ay: f64, bx: f64, by: f64) -> f64 {
    let (dx, dy) = (bx - ax, by - ay);
    let len2 = dx * dx + dy * dy;
    let s = if len2 > 0.0 {
        (((x - ax) * dx + (y - ay) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (px, py) = (ax + s * dx - x, ay + s * dy - y);
    (px * px + py * py).sqrt()
}

/// Axis-aligned region (m) whose fluid particles count as overtopped.
#[derive(
    Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema,
)]
pub struct Region {
    /// Left bound (m).
    pub x_min: f64,
    /// Right bound (m).
    pub x_max: f64,
    /// Bottom bound (m).
    pub y_min: f64,
}

impl Region {
    /// True when (x, y) lies in the region (open bounds).
    #[inline(always)]
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x > self.x_min && x < self.x_max && y > self.y_min
    }
}

/// The sampled flume.
#[derive(Debug, Clone)]
pub struct FlumeGeometry {
    /// All particles: fluid, static walls and dummies, the paddle (group [`PADDLE`]).
    pub particles: Particles,
    /// Computational domain.
    pub domain: Domain,
    /// The solids besides the tank.
    pub bodies: Vec<Polygon>,
    /// Where overtopped water lands (`None` without a breakwater).
    pub reservoir: Option<Region>,
    /// Water area per unit width of the initial state (m²), integrated on a lattice ten times finer.
    pub water_area: f64,
    /// Initial fluid particles n_w.
    pub fluid_particles: usize,
    /// Spacing l0 (m).
    pub spacing: f64,
    /// The audit of the sampled particles ([`super::audit`]).
    pub audit: GeometryAudit,
}

impl FlumeGeometry {
    /// V / n_w (m²): the water area each particle stands for.
    pub fn area_per_particle(&self) -> f64 {
        self.water_area / self.fluid_particles as f64
    }
}

/// What one lattice point holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Class {
    Empty,
    Fluid,
    Wall,
    Dummy,
}

/// The pieces of a flume before sampling.
#[derive(Debug)]
pub(super) struct Layout {
    pub(super) l0: f64,
    depth: f64,
    pub(super) length: f64,
    /// The paddle's farthest retreat (m, ≥ 0): its face travels over [−retreat, A] (A, or more
    /// with absorption, [`super::WaveSpec::retreat`]).
    pub(super) retreat: f64,
    /// Farthest paddle retreat (m, ≤ 0; A, or (1 + `STROKE_RESERVE`) A with absorption) minus one
    /// l0: the wettable region starts right of it.
    pub(super) x_left: f64,
    bodies: Vec<Polygon>,
}

impl Layout {
    pub(super) fn new(case: &FlumeCase) -> Result<Self> {
        let l0 = case.solver.params.particle_spacing;
        let retreat = case.wave.retreat()?;
        let f = &case.flume;
        let b = &case.breakwater;
        let (h, x_t, big) = (f.depth, f.breakwater_x, 10.0 * f.length);
        let (toe_y, crest_x, crest_y) = (h - b.toe_depth, x_t + b.slope_length, h + b.crest_height);
        let bodies = match b.kind {
            BreakwaterKind::None => Vec::new(),
            BreakwaterKind::Reflective => vec![Polygon(vec![
                [x_t, -big],
                [x_t, toe_y],
                [crest_x, crest_y],
                [crest_x, h],
                [big, h],
                [big, -big],
            ])],
            BreakwaterKind::Transmissive => {
                let t = b.plate_thickness;
                let back = crest_x + b.reservoir_length;
                let top = crest_y + 0.1;
                vec![
                    Polygon(vec![
                        [x_t, toe_y],
                        [crest_x, crest_y],
                        [crest_x, crest_y - t],
                        [x_t, toe_y - t],
                    ]),
                    Polygon::rect(crest_x, crest_x + t, h - t, crest_y),
                    Polygon::rect(crest_x, back, h - t, h),
                    Polygon::rect(back - t, back, h - t, top),
                ]
            }
        };
        Ok(Self {
            l0,
            depth: h,
            length: f.length,
            retreat,
            x_left: -retreat - l0,
            bodies,
        })
    }

    /// The wettable region F (open tank minus the closed bodies).
    pub(super) fn wettable(&self, x: f64, y: f64) -> bool {
        let eps = 1e-6 * self.l0;
        x > self.x_left + eps
            && x < self.length - eps
            && y > eps
            && !self.bodies.iter().any(|b| b.contains(x, y, eps))
    }

    /// The paddle's columns and the space behind them, above the bottom: sampled by the paddle
    /// alone, never by the static walls.
    pub(super) fn in_paddle_block(&self, x: f64, y: f64) -> bool {
        x < 0.5 * self.l0 && y > 0.5 * self.l0
    }

    /// Initial water: F, right of the paddle's rest face, at or below still water.
    fn is_water(&self, x: f64, y: f64) -> bool {
        let eps = 1e-6 * self.l0;
        x > eps && y <= self.depth + eps && self.wettable(x, y)
    }
}

/// Samples the checked `case` and audits the particles
/// ([`super::audit`]): a failed audit is an [`MpsError::Geometry`] error naming the first holes.
pub fn build(case: &CheckedCase) -> Result<FlumeGeometry> {
    let geometry = sample(case)?;
    if !geometry.audit.passed() {
        return Err(MpsError::Geometry(geometry.audit.summary()));
    }
    Ok(geometry)
}

/// Audits `particles` (a flume at rest, as sampled) against `case`'s layout ([`super::audit`]).
pub fn audit(case: &FlumeCase, particles: &Particles) -> Result<GeometryAudit> {
    let layout = Layout::new(case)?;
    let re_max = case.solver.params.re_max();
    Ok(super::audit::audit(
        &layout,
        particles,
        re_max,
        case.flume.wall_height,
    ))
}

/// Samples the checked `case` and audits it, but returns the
/// geometry whatever the audit found (for `overtop geometry`, which draws the holes).
pub fn sample(case: &CheckedCase) -> Result<FlumeGeometry> {
    let layout = Layout::new(case)?;
    let params = &case.solver.params;
    let l0 = layout.l0;
    let re_max = params.re_max();
    let layers = (re_max / l0 - 1e-9).ceil() as i64;
    let f = &case.flume;
    let index = |v: f64| (v / l0).round() as i64;
    let (i0, i1) = (
        index(layout.x_left) - layers - 1,
        index(f.length) + layers + 1,
    );
    let (j0, j1) = (-layers - 1, index(f.wall_height));
    let (ni, nj) = ((i1 - i0 + 1) as usize, (j1 - j0 + 1) as usize);
    // The box is bounded before anything is allocated for it.
    check_lattice_points(ni as u128 * nj as u128, l0).map_err(super::spec::in_solver_section)?;
    let wettable: Vec<bool> = (0..nj)
        .flat_map(|jj| (0..ni).map(move |ii| (ii, jj)))
        .map(|(ii, jj)| layout.wettable((i0 + ii as i64) as f64 * l0, (j0 + jj as i64) as f64 * l0))
        .collect();
    let at = |i: i64, j: i64| -> bool {
        i >= i0
            && i <= i1
            && j >= j0
            && j <= j1
            && wettable[(j - j0) as usize * ni + (i - i0) as usize]
    };
    let reach = re_max / l0 + 1.0 + 1e-9;
    let search = reach.ceil() as i64;
    // Squared distance, in units of l0², to the nearest wettable lattice point within `search`.
    let nearest = |i: i64, j: i64| -> i64 {
        let mut best = i64::MAX;
        for dj in -search..=search {
            for di in -search..=search {
                let d2 = di * di + dj * dj;
                if d2 < best && at(i + di, j + dj) {
                    best = d2;
                }
            }
        }
        best
    };
    // Classify every lattice point once, then push in row order (the order the solver sees).
    let cell = |i: i64, j: i64| (j - j0) as usize * ni + (i - i0) as usize;
    let mut class = vec![Class::Empty; ni * nj];
    for j in j0..=j1 {
        for i in i0..=i1 {
            let (x, y) = (i as f64 * l0, j as f64 * l0);
            if at(i, j) {
                if layout.is_water(x, y) {
                    class[cell(i, j)] = Class::Fluid;
                }
                continue;
            }
            // The paddle's columns above the bottom belong to the paddle alone.
            if layout.in_paddle_block(x, y) {
                continue;
            }
            let d2 = nearest(i, j);
            if d2 <= 2 {
                class[cell(i, j)] = Class::Wall;
            } else if (d2 as f64) <= reach * reach {
                class[cell(i, j)] = Class::Dummy;
            }
        }
    }
    // A wall particle takes part in the pressure equation, so its own kernel support must be full
    // too: a solid point within re_max of a wall particle is a dummy even where the wettable region
    // is farther than re_max + l0 (under the transmissive plate's foot, where plate and bottom
    // meet, it was left out and the wall particle above it read a low number density).
    let support = re_max / l0 + 1e-9;
    let span = support.floor() as i64;
    let mut extra = Vec::new();
    for j in j0..=j1 {
        for i in i0..=i1 {
            if class[cell(i, j)] != Class::Empty
                || at(i, j)
                || layout.in_paddle_block(i as f64 * l0, j as f64 * l0)
            {
                continue;
            }
            let near_wall = (-span..=span).any(|dj| {
                (-span..=span).any(|di| {
                    let (a, b) = (i + di, j + dj);
                    ((di * di + dj * dj) as f64) <= support * support
                        && a >= i0
                        && a <= i1
                        && b >= j0
                        && b <= j1
                        && class[cell(a, b)] == Class::Wall
                })
            });
            if near_wall {
                extra.push(cell(i, j));
            }
        }
    }
    for k in extra {
        class[k] = Class::Dummy;
    }
    let mut particles = Particles::new();
    let mut fluid = 0usize;
    for j in j0..=j1 {
        for i in i0..=i1 {
            let kind = match class[cell(i, j)] {
                Class::Empty => continue,
                Class::Fluid => {
                    fluid += 1;
                    ParticleKind::Fluid
                }
                Class::Wall => ParticleKind::Wall,
                Class::Dummy => ParticleKind::Dummy,
            };
            particles.push(i as f64 * l0, j as f64 * l0, kind, STATIC);
        }
    }
    // The paddle: its face at x = 0 and dummy columns behind it, from the first row above the bottom.
    for j in 1..=j1 {
        for c in 0..layers {
            let kind = if c == 0 {
                ParticleKind::Wall
            } else {
                ParticleKind::Dummy
            };
            particles.push(-(c as f64) * l0, j as f64 * l0, kind, PADDLE);
        }
    }
    if case.flume.paddle_foot {
        particles.push(0.0, PADDLE_FOOT * l0, ParticleKind::Wall, PADDLE);
    }
    let audit = super::audit::audit(&layout, &particles, re_max, f.wall_height);
    let water_area = fine_water_area(&layout);
    let b = &case.breakwater;
    let crest_x = f.breakwater_x + b.slope_length;
    let reservoir = match b.kind {
        BreakwaterKind::None => None,
        BreakwaterKind::Reflective => Some(Region {
            x_min: crest_x,
            x_max: f.length,
            y_min: f.depth,
        }),
        BreakwaterKind::Transmissive => Some(Region {
            x_min: crest_x,
            x_max: crest_x + b.reservoir_length,
            y_min: f.depth,
        }),
    };
    let margin = (layers + 2) as f64 * l0;
    Ok(FlumeGeometry {
        particles,
        domain: Domain {
            x_min: layout.x_left - margin,
            x_max: f.length + margin,
            y_min: -margin,
            // Spray above the side walls' top is still over the flume (in 2D nothing bounds it
            // but the paddle and the end wall) and falls back in: it leaves only far above them.
            // With the top at the walls' height, the breaking waves of the study's cases 1 and 2
            // (T = 1 s) lost 3–7 particles each at l0 = 0.02 m, all thrown up near x = 1 m.
            y_max: SPRAY_CEILING * f.wall_height,
        },
        bodies: layout.bodies,
        reservoir,
        water_area,
        fluid_particles: fluid,
        spacing: l0,
        audit,
    })
}

/// Water area (m² per m width) at rest: the part of F right of the paddle and below still water,
/// counted on a lattice of spacing l0/10 with each point standing for its cell.
fn fine_water_area(layout: &Layout) -> f64 {
    let s = layout.l0 / 10.0;
    let (nx, ny) = (
        (layout.length / s).ceil() as usize,
        (layout.depth / s).ceil() as usize,
    );
    let mut cells = 0usize;
    for a in 0..nx {
        let x = (a as f64 + 0.5) * s;
        for b in 0..ny {
            let y = (b as f64 + 0.5) * s;
            if y <= layout.depth && layout.wettable(x, y) {
                cells += 1;
            }
        }
    }
    cells as f64 * s * s
}
