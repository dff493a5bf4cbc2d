//! The MPS weight function and the lattice constants n0 and λ (Koshizuka & Oka 1996).

/// MPS weight w(r) = re/r − 1 for 0 < r < re, else 0 (Koshizuka & Oka 1996, eq. 3).
///
/// `r` and `re` in the same length unit. The weight is singular at r → 0; the collision guard keeps
/// particles apart, and r = 0 (coincident particles) yields 0 rather than infinity so that a
/// degenerate input cannot poison the sums.
#[inline(always)]
pub fn weight(r: f64, re: f64) -> f64 {
    if r < re && r > 0.0 { re / r - 1.0 } else { 0.0 }
}

/// Constants of the MPS operators for one effective radius, from a perfect square lattice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatticeConstants {
    /// Effective radius re in metres.
    pub re: f64,
    /// Reference particle number density n0 = Σ_{j≠i} w(|r_j − r_i|) on the lattice (dimensionless).
    pub n0: f64,
    /// Laplacian coefficient λ = Σ w r² / Σ w on the lattice, in m².
    pub lambda: f64,
    /// Number of lattice neighbours with 0 < r < re.
    pub neighbours: usize,
}

impl LatticeConstants {
    /// Sums over a square lattice of spacing `l0` (m) around one particle, for effective radius `re` (m).
    pub fn square_lattice(l0: f64, re: f64) -> Self {
        let reach = (re / l0).ceil() as i64 + 1;
        let (mut n0, mut moment, mut neighbours) = (0.0, 0.0, 0usize);
        for i in -reach..=reach {
            for j in -reach..=reach {
                if i == 0 && j == 0 {
                    continue;
                }
                let r = l0 * ((i * i + j * j) as f64).sqrt();
                let w = weight(r, re);
                if w > 0.0 {
                    n0 += w;
                    moment += w * r * r;
                    neighbours += 1;
                }
            }
        }
        let lambda = if n0 > 0.0 { moment / n0 } else { 0.0 };
        Self {
            re,
            n0,
            lambda,
            neighbours,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weight_vanishes_at_and_beyond_re() {
        assert_eq!(weight(1.0, 1.0), 0.0);
        assert_eq!(weight(2.0, 1.0), 0.0);
        assert_eq!(weight(0.0, 1.0), 0.0);
        assert!((weight(0.5, 1.0) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn lattice_constants_scale_with_spacing() {
        let a = LatticeConstants::square_lattice(1.0, 2.1);
        let b = LatticeConstants::square_lattice(0.02, 0.042);
        assert!((a.n0 - b.n0).abs() < 1e-9);
        assert!((a.lambda * 0.02 * 0.02 - b.lambda).abs() < 1e-12);
        assert_eq!(a.neighbours, b.neighbours);
    }
}
