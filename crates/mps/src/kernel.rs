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

    /// The scale of the higher-order Laplacian (Khayyer & Gotoh 2010) over `divisor`: its pair
    /// coefficient for a pair at weight `w` = re/r − 1 > 0 is this times (w + 1)³, that is
    /// re / r³ scaled by 4 / Σ_lattice (re/r) = 4 / (n0 + neighbours), so that Σ (φ_j − φ_i)
    /// times it is exact for a quadratic φ on the lattice, as (2d / (λ n0)) w is for the
    /// standard one ([`crate::params::Laplacian`]).
    pub fn higher_order_scale(&self, divisor: f64) -> f64 {
        4.0 / ((self.n0 + self.neighbours as f64) * self.re * self.re * divisor)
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
    fn both_laplacians_are_exact_for_a_quadratic_on_the_lattice() {
        for (l0, re) in [(1.0, 2.1), (0.01, 0.031), (0.02, 0.042)] {
            let c = LatticeConstants::square_lattice(l0, re);
            let standard = 2.0 * 2.0 / (c.lambda * c.n0);
            let (mut a, mut b) = (0.0, 0.0);
            for i in -4i32..=4 {
                for j in -4i32..=4 {
                    let (x, y) = (f64::from(i) * l0, f64::from(j) * l0);
                    let w = weight(x.hypot(y), re);
                    if w > 0.0 {
                        // φ = x² around the origin: φ_j − φ_i = x_j², ∇²φ = 2.
                        a += standard * w * x * x;
                        let q = w + 1.0;
                        b += c.higher_order_scale(1.0) * q * q * q * x * x;
                    }
                }
            }
            assert!((a - 2.0).abs() < 1e-9 && (b - 2.0).abs() < 1e-9, "{a} {b}");
        }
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
