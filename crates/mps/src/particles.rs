//! Particle storage: a structure of arrays that only its owner reorders or changes in length.

/// What a particle is. Only [`ParticleKind::Fluid`] particles move by the equations of motion.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Hash,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[repr(u8)]
pub enum ParticleKind {
    /// Water.
    Fluid,
    /// Wall particle on a wetted face: takes part in the pressure Poisson equation.
    Wall,
    /// Dummy particle behind a wall: fills the kernel support for the number density only.
    Dummy,
    /// A fluid particle that left the computational domain: kept (and counted), never used again.
    Outside,
}

impl ParticleKind {
    /// Particles whose pressure is an unknown of the PPE (fluid and wall).
    #[inline(always)]
    pub fn has_pressure(self) -> bool {
        matches!(self, Self::Fluid | Self::Wall)
    }
    /// Particles that take part in neighbour sums at all.
    #[inline(always)]
    pub fn is_active(self) -> bool {
        !matches!(self, Self::Outside)
    }
    /// Particles whose own neighbour sums are ever taken (fluid and wall): a dummy only fills the
    /// kernel support of others, so it gets no neighbour list and no number density of its own.
    #[inline(always)]
    pub fn has_neighbour_list(self) -> bool {
        matches!(self, Self::Fluid | Self::Wall)
    }
}

/// Identifier of a rigid boundary motion; [`STATIC`] for walls that never move.
pub type MotionGroup = u16;
/// The motion group of fixed walls (and of fluid).
pub const STATIC: MotionGroup = 0;

/// Particles as a structure of arrays. All arrays have the same length; index `i` is one particle.
/// Positions in m, velocities in m/s, pressure in Pa.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Particles {
    /// x coordinate (m).
    pub x: Vec<f64>,
    /// y coordinate (m), up.
    pub y: Vec<f64>,
    /// Velocity, x component (m/s).
    pub vx: Vec<f64>,
    /// Velocity, y component (m/s).
    pub vy: Vec<f64>,
    /// Pressure (Pa) of the last step.
    pub pressure: Vec<f64>,
    /// Particle number density of the last step (dimensionless); 0 for dummy particles, which
    /// need none.
    pub number_density: Vec<f64>,
    /// Kind of each particle.
    pub kind: Vec<ParticleKind>,
    /// Rigid-motion group of wall and dummy particles ([`STATIC`] for fixed ones and for fluid).
    pub group: Vec<MotionGroup>,
    /// Stable identifier, assigned at creation (its index then).
    pub id: Vec<u32>,
}

impl Particles {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of particles of every kind.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Adds one particle at rest and returns its index.
    pub fn push(&mut self, x: f64, y: f64, kind: ParticleKind, group: MotionGroup) -> usize {
        let index = self.x.len();
        self.x.push(x);
        self.y.push(y);
        self.vx.push(0.0);
        self.vy.push(0.0);
        self.pressure.push(0.0);
        self.number_density.push(0.0);
        self.kind.push(kind);
        self.group.push(group);
        self.id.push(index as u32);
        index
    }

    /// Puts particle `order[a]` at index `a` in every array: `order` is a permutation of
    /// `0..len()`. The ids go with their particles, so that whoever follows a particle over a run
    /// follows its [`Particles::id`], not its index.
    pub fn permute(&mut self, order: &[u32]) {
        debug_assert_eq!(order.len(), self.len());
        fn gather<T: Copy>(values: &mut Vec<T>, order: &[u32]) {
            let moved: Vec<T> = order.iter().map(|&o| values[o as usize]).collect();
            *values = moved;
        }
        for values in [
            &mut self.x,
            &mut self.y,
            &mut self.vx,
            &mut self.vy,
            &mut self.pressure,
            &mut self.number_density,
        ] {
            gather(values, order);
        }
        gather(&mut self.kind, order);
        gather(&mut self.group, order);
        gather(&mut self.id, order);
    }

    /// Number of particles of `kind`.
    pub fn count(&self, kind: ParticleKind) -> usize {
        self.kind.iter().filter(|&&k| k == kind).count()
    }

    /// Counts by kind.
    pub fn counts(&self) -> ParticleCounts {
        let mut counts = ParticleCounts::default();
        for kind in &self.kind {
            match kind {
                ParticleKind::Fluid => counts.fluid += 1,
                ParticleKind::Wall => counts.wall += 1,
                ParticleKind::Dummy => counts.dummy += 1,
                ParticleKind::Outside => counts.outside += 1,
            }
        }
        counts
    }
}

/// Particle numbers by kind.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
pub struct ParticleCounts {
    /// Fluid particles inside the domain.
    pub fluid: usize,
    /// Wall particles.
    pub wall: usize,
    /// Dummy particles.
    pub dummy: usize,
    /// Fluid particles that left the domain.
    pub outside: usize,
}

impl ParticleCounts {
    /// All particles, of every kind.
    pub fn total(&self) -> usize {
        self.fluid + self.wall + self.dummy + self.outside
    }
}
