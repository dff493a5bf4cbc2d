//! The Laplacians of the pressure Poisson equation, one unit each ([`Laplacian`] selects one):
//! a pair's coefficient in its row from the pair's weight. The assembly is generic over them,
//! like the source terms ([`super::source`]), so the choice costs nothing per pair.
//!
//! [`Laplacian`]: crate::params::Laplacian

use crate::kernel::LatticeConstants;
use crate::operators::DIM;

/// A discrete Laplacian: the coefficient a pair at weight w = re/r − 1 > 0 (the Laplacian's
/// radius) adds to its row's diagonal and, negated, to its off-diagonal, scaled by 1/ρ.
pub(super) trait PairLaplacian: Sync {
    fn coefficient(&self, w: f64) -> f64;
}

/// Koshizuka & Oka (1996): (2d / (λ n0 ρ)) w.
pub(super) struct StandardLaplacian(f64);

impl StandardLaplacian {
    pub(super) fn new(lattice: &LatticeConstants, density: f64) -> Self {
        Self(2.0 * DIM / (lattice.lambda * lattice.n0 * density))
    }
}

impl PairLaplacian for StandardLaplacian {
    #[inline(always)]
    fn coefficient(&self, w: f64) -> f64 {
        self.0 * w
    }
}

/// Khayyer & Gotoh's (2010) higher-order Laplacian, re / r³ = (w + 1)³ / re² with the lattice
/// scale of [`LatticeConstants::higher_order_scale`], over ρ.
pub(super) struct HigherOrderLaplacian(f64);

impl HigherOrderLaplacian {
    pub(super) fn new(lattice: &LatticeConstants, density: f64) -> Self {
        Self(lattice.higher_order_scale(density))
    }
}

impl PairLaplacian for HigherOrderLaplacian {
    #[inline(always)]
    fn coefficient(&self, w: f64) -> f64 {
        let q = w + 1.0;
        self.0 * q * q * q
    }
}
