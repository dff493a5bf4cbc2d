//! The geometry audit: does every place a fluid particle can reach have its full wall and dummy
//! support?
//!
//! The audit reads the sampled particles, not the sampler's bookkeeping, so it catches a sampler
//! that leaves a hole (as it once did under the transmissive plate's foot, where the plate meets
//! the bottom: two dummies missing below a wall particle, which then read a low number density and
//! a wrong pressure). On the lattice of spacing l0 it takes as *sources*
//! * every wettable lattice point that fluid can reach (right of the paddle's farthest retreat −A),
//! * every wall particle (it takes part in the pressure equation, so its number density matters),
//!
//! below `wall_height − re_max − l0` (above that, fluid is leaving over the side walls). For every
//! source and every lattice point q within re_max of it:
//! * a solid q (outside the wettable region) must hold a static wall or dummy particle, and a wall
//!   particle where q is one of the 8 lattice neighbours of a wettable source (so fluid never
//!   touches a dummy, which carries no pressure);
//! * a q in the paddle's columns (x = 0 … −(layers − 1) l0 above the bottom) must hold a paddle
//!   particle, its wall particle on the face x = 0.
//!
//! It also checks that every particle but the paddle's foot ([`super::geometry::PADDLE_FOOT`])
//! sits on the lattice, that no two share a lattice point and that no fluid particle starts
//! inside a solid.

use serde::{Deserialize, Serialize};

use super::geometry::{Layout, PADDLE, PADDLE_FOOT};
use crate::particles::{ParticleKind, Particles, STATIC};

/// What a lattice point is missing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Need {
    /// A solid point next to the wettable region holds no wall particle (none, or a dummy).
    Wall,
    /// A solid point within re_max of a source holds no particle.
    Support,
    /// A point of the paddle's columns holds no paddle particle (or not a wall on the face).
    Paddle,
    /// Two or more particles on one lattice point.
    Overlap,
    /// A particle off the lattice, or a fluid particle inside a solid.
    Misplaced,
}

/// One defect the audit found.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Hole {
    /// Where (m).
    pub x: f64,
    /// Where (m).
    pub y: f64,
    /// What is missing.
    pub need: Need,
    /// What the point holds instead (`None`: nothing).
    pub found: Option<ParticleKind>,
    /// The source whose support needs the point (m).
    pub needed_by: [f64; 2],
}

/// The audit's findings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct GeometryAudit {
    /// Sources checked (wettable lattice points and wall particles).
    pub sources: usize,
    /// Lattice points checked against a source (with repetition).
    pub checks: usize,
    /// Defective lattice points (each counted once).
    pub defects: usize,
    /// The first defects found, in lattice order (at most [`GeometryAudit::EXAMPLES`]).
    pub holes: Vec<Hole>,
}

impl GeometryAudit {
    /// How many defects are listed in [`GeometryAudit::holes`].
    pub const EXAMPLES: usize = 20;

    /// True when no defect was found.
    pub fn passed(&self) -> bool {
        self.defects == 0
    }

    /// One line for users: the verdict, and the first defects with what needs them.
    pub fn summary(&self) -> String {
        if self.passed() {
            return format!(
                "geometry audit passed: every one of {} sources (wettable lattice points and wall particles) has full wall and dummy support within re_max",
                self.sources
            );
        }
        let listed: Vec<String> = self
            .holes
            .iter()
            .take(5)
            .map(|h| {
                let need = match h.need {
                    Need::Wall => "no wall particle",
                    Need::Support => "no wall or dummy particle",
                    Need::Paddle => "no paddle particle",
                    Need::Overlap => "two particles",
                    Need::Misplaced => "a misplaced particle",
                };
                format!(
                    "({:.4}, {:.4}) m has {need}, needed by ({:.4}, {:.4}) m",
                    h.x, h.y, h.needed_by[0], h.needed_by[1]
                )
            })
            .collect();
        format!(
            "geometry audit failed: {} lattice points lack the particles the wetted surfaces need: {}{}",
            self.defects,
            listed.join("; "),
            if self.defects > listed.len() {
                "; …"
            } else {
                ""
            }
        )
    }
}

/// The lattice box of the audit and what each point holds.
struct Lattice {
    i0: i64,
    j0: i64,
    ni: usize,
    nj: usize,
    /// (kind, group) of the particle on each point, `None` for an empty point.
    held: Vec<Option<(ParticleKind, u16)>>,
    /// How many particles sit on each point.
    count: Vec<u8>,
    /// Whether each point lies in the wettable region.
    wettable: Vec<bool>,
}

impl Lattice {
    fn index(&self, i: i64, j: i64) -> Option<usize> {
        let (a, b) = (i - self.i0, j - self.j0);
        (a >= 0 && b >= 0 && (a as usize) < self.ni && (b as usize) < self.nj)
            .then(|| b as usize * self.ni + a as usize)
    }
}

/// Audits `particles` (a freshly sampled flume, at rest) against the layout they were sampled from.
pub(super) fn audit(
    layout: &Layout,
    particles: &Particles,
    re_max: f64,
    wall_height: f64,
) -> GeometryAudit {
    let l0 = layout.l0;
    let layers = (re_max / l0 - 1e-9).ceil() as i64;
    let to_lattice = |v: f64| (v / l0).round() as i64;
    let mut defects: Vec<(usize, Hole)> = Vec::new();
    // The sampler's lattice box and a margin: a particle outside it is misplaced.
    let margin = layers + 2;
    let (i0, i1) = (
        to_lattice(layout.x_left) - margin,
        to_lattice(layout.length) + margin,
    );
    let (j0, j1) = (-margin, to_lattice(wall_height) + margin);
    let (ni, nj) = ((i1 - i0 + 1) as usize, (j1 - j0 + 1) as usize);
    let mut lattice = Lattice {
        i0,
        j0,
        ni,
        nj,
        held: vec![None; ni * nj],
        count: vec![0; ni * nj],
        wettable: (0..nj as i64)
            .flat_map(|b| (0..ni as i64).map(move |a| (a, b)))
            .map(|(a, b)| layout.wettable((i0 + a) as f64 * l0, (j0 + b) as f64 * l0))
            .collect(),
    };
    for k in 0..particles.len() {
        let (x, y) = (particles.x[k], particles.y[k]);
        if particles.group[k] == PADDLE && x == 0.0 && y == PADDLE_FOOT * l0 {
            // The paddle's foot, off the lattice by design.
            continue;
        }
        let (i, j) = (to_lattice(x), to_lattice(y));
        let kind = particles.kind[k];
        let Some(c) = lattice.index(i, j) else {
            let c = usize::MAX - k;
            let hole = Hole {
                x,
                y,
                need: Need::Misplaced,
                found: Some(kind),
                needed_by: [x, y],
            };
            defects.push((c, hole));
            continue;
        };
        let off = (x - i as f64 * l0).abs().max((y - j as f64 * l0).abs()) > 1e-6 * l0;
        let wet_solid = kind == ParticleKind::Fluid && !lattice.wettable[c];
        if off || wet_solid {
            defects.push((
                c,
                Hole {
                    x,
                    y,
                    need: Need::Misplaced,
                    found: Some(kind),
                    needed_by: [x, y],
                },
            ));
        }
        lattice.count[c] = lattice.count[c].saturating_add(1);
        if lattice.count[c] == 2 {
            defects.push((
                c,
                Hole {
                    x,
                    y,
                    need: Need::Overlap,
                    found: Some(kind),
                    needed_by: [x, y],
                },
            ));
        }
        lattice.held[c] = Some((kind, particles.group[k]));
    }
    let point = |i: i64, j: i64| (i as f64 * l0, j as f64 * l0);
    let y_top = wall_height - re_max - l0;
    let reach = re_max / l0 + 1e-9;
    let span = reach.floor() as i64;
    let offsets: Vec<(i64, i64)> = (-span..=span)
        .flat_map(|dj| (-span..=span).map(move |di| (di, dj)))
        .filter(|&(di, dj)| ((di * di + dj * dj) as f64) <= reach * reach && (di, dj) != (0, 0))
        .collect();
    let paddle_column = |x: f64| x < 0.5 * l0 && x > -(layers as f64 - 0.5) * l0;
    let (mut sources, mut checks) = (0usize, 0usize);
    for j in j0..=j1 {
        for i in i0..=i1 {
            let (x, y) = point(i, j);
            if y > y_top {
                continue;
            }
            let Some(own) = lattice.index(i, j) else {
                continue;
            };
            let held = lattice.held[own];
            let wettable = lattice.wettable[own];
            let fluid_reaches = wettable && x > -layout.retreat - 1e-6 * l0;
            let is_wall = matches!(held, Some((ParticleKind::Wall, _)));
            if !fluid_reaches && !is_wall {
                continue;
            }
            sources += 1;
            for &(di, dj) in &offsets {
                let (a, b) = (i + di, j + dj);
                let (qx, qy) = point(a, b);
                let Some(c) = lattice.index(a, b) else {
                    continue;
                };
                checks += 1;
                let found = lattice.held[c].map(|h| h.0);
                let group = lattice.held[c].map(|h| h.1);
                let need = if layout.in_paddle_block(qx, qy) {
                    if !paddle_column(qx) {
                        continue;
                    }
                    let face = qx.abs() < 0.5 * l0;
                    let ok = group == Some(PADDLE) && (!face || found == Some(ParticleKind::Wall));
                    if ok {
                        continue;
                    }
                    Need::Paddle
                } else if lattice.wettable[c] {
                    continue;
                } else {
                    let adjacent = fluid_reaches && di.abs() <= 1 && dj.abs() <= 1;
                    let static_solid = group == Some(STATIC)
                        && matches!(found, Some(ParticleKind::Wall | ParticleKind::Dummy));
                    if static_solid && (!adjacent || found == Some(ParticleKind::Wall)) {
                        continue;
                    }
                    if static_solid {
                        Need::Wall
                    } else {
                        Need::Support
                    }
                };
                defects.push((
                    c,
                    Hole {
                        x: qx,
                        y: qy,
                        need,
                        found,
                        needed_by: [x, y],
                    },
                ));
            }
        }
    }
    // Each defective point once, in lattice order.
    defects.sort_by_key(|d| d.0);
    defects.dedup_by_key(|d| d.0);
    GeometryAudit {
        sources,
        checks,
        defects: defects.len(),
        holes: defects
            .into_iter()
            .take(GeometryAudit::EXAMPLES)
            .map(|d| d.1)
            .collect(),
    }
}
