//! The MPS differential operators for one particle i over its neighbour list (d = 2):
//!
//! * number density n_i = Σ_{j≠i} w(r_ij);
//! * gradient ⟨∇φ⟩_i = (d/n0) Σ (φ_j − φ_i)/r_ij² · r_ij · w(r_ij);
//! * divergence ⟨∇·u⟩_i = (d/n0) Σ (u_j − u_i)·r_ij / r_ij² · w(r_ij);
//! * Laplacian ⟨∇²φ⟩_i = (2d/(λ n0)) Σ (φ_j − φ_i) w(r_ij)
//!
//! (Koshizuka & Oka 1996), each with its own [`LatticeConstants`]. `include(j)` selects the neighbours
//! that take part (e.g. only particles that carry a pressure).

use crate::kernel::{LatticeConstants, weight};

/// Space dimension d.
pub const DIM: f64 = 2.0;

/// Read-only view of positions for the operators.
#[derive(Debug, Clone, Copy)]
pub struct Positions<'a> {
    /// x (m).
    pub x: &'a [f64],
    /// y (m).
    pub y: &'a [f64],
}

impl Positions<'_> {
    /// Offset r_j − r_i and its squared length.
    #[inline(always)]
    pub fn offset(&self, i: usize, j: usize) -> (f64, f64, f64) {
        let (dx, dy) = (self.x[j] - self.x[i], self.y[j] - self.y[i]);
        (dx, dy, dx * dx + dy * dy)
    }
}

/// Where an operator takes the weight w(r_ij) of each entry of particle i's neighbour list from:
/// computed from the distance, or read from the weights that [`number_density_and_weights`] stored
/// at the same positions for the same radius (bit-identical, without a square root and a division
/// per pair).
#[derive(Debug, Clone, Copy)]
pub struct Weights<'a> {
    re: f64,
    cached: Option<&'a [f64]>,
}

impl<'a> Weights<'a> {
    /// w(r) for effective radius `re` (m), computed for each pair.
    pub fn computed(re: f64) -> Self {
        Self { re, cached: None }
    }

    /// The weights for effective radius `re`: `cached` when they were stored for that radius (`cached`
    /// holds one entry per neighbour of the list that the operator receives), else computed.
    pub fn cached_or_computed(re: f64, cached_re: f64, cached: &'a [f64]) -> Self {
        Self {
            re,
            cached: (re == cached_re).then_some(cached),
        }
    }

    /// The weight of the k-th neighbour, at squared distance `r2`.
    #[inline(always)]
    pub fn at(&self, k: usize, r2: f64) -> f64 {
        match self.cached {
            Some(w) => w[k],
            None => weight(r2.sqrt(), self.re),
        }
    }
}

/// n_i and the number of neighbours with w > 0, storing w(r_ij) of each neighbour in `weights`
/// (one entry per neighbour, 0 beyond re) for later operators at the same positions.
#[inline]
pub fn number_density_and_weights(
    at: Positions<'_>,
    i: usize,
    neighbours: &[u32],
    c: &LatticeConstants,
    weights: &mut [f64],
) -> (f64, usize) {
    let (mut sum, mut count) = (0.0, 0);
    for (&j, stored) in neighbours.iter().zip(weights) {
        let (_, _, r2) = at.offset(i, j as usize);
        let w = weight(r2.sqrt(), c.re);
        *stored = w;
        if w > 0.0 {
            sum += w;
            count += 1;
        }
    }
    (sum, count)
}

/// ⟨∇φ⟩_i with φ_i replaced by `reference` (φ_i itself for the plain gradient, the minimum
/// neighbourhood value for the Koshizuka–Nobe–Oka pressure gradient).
#[inline]
pub fn gradient(
    at: Positions<'_>,
    i: usize,
    neighbours: &[u32],
    c: &LatticeConstants,
    phi: &[f64],
    reference: f64,
    include: impl Fn(usize) -> bool,
) -> [f64; 2] {
    let weights = Weights::computed(c.re);
    gradient_with(at, i, neighbours, weights, c, phi, reference, include)
}

/// [`gradient`] with the weights taken from `weights`.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn gradient_with(
    at: Positions<'_>,
    i: usize,
    neighbours: &[u32],
    weights: Weights<'_>,
    c: &LatticeConstants,
    phi: &[f64],
    reference: f64,
    include: impl Fn(usize) -> bool,
) -> [f64; 2] {
    pair_gradient(at, i, neighbours, weights, c, include, |j| {
        phi[j] - reference
    })
}

/// The corrected (antisymmetric) gradient of Khayyer & Gotoh (2008):
/// (d/n0) Σ ((φ_i + φ_j) − (m_i + m_j)) r_ij / r² w, `minimum` holding each particle's
/// neighbourhood minimum m (see [`neighbourhood_minimum`]).
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn corrected_gradient_with(
    at: Positions<'_>,
    i: usize,
    neighbours: &[u32],
    weights: Weights<'_>,
    c: &LatticeConstants,
    phi: &[f64],
    minimum: &[f64],
    include: impl Fn(usize) -> bool,
) -> [f64; 2] {
    let own = phi[i] - minimum[i];
    pair_gradient(at, i, neighbours, weights, c, include, |j| {
        own + phi[j] - minimum[j]
    })
}

/// The minimum-pressure gradient with the corrective matrix of Khayyer & Gotoh (2011,
/// J. Comput. Phys. 230, 3093): C_i Σ (φ_j − reference) r_ij / r² w with
/// C_i = (Σ w r_ij ⊗ r_ij / r²)⁻¹ over the same neighbours, exact for a linear field on any
/// neighbourhood, truncated ones (the free surface) included. On a full lattice C_i = (d/n0) I,
/// the plain gradient's factor. Where the moment matrix is near singular (its determinant below
/// [`MOMENT_DETERMINANT_FLOOR`] of the full lattice's, a particle with few or aligned
/// neighbours), the plain d/n0 is used.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn matrix_gradient_with(
    at: Positions<'_>,
    i: usize,
    neighbours: &[u32],
    weights: Weights<'_>,
    c: &LatticeConstants,
    phi: &[f64],
    reference: f64,
    include: impl Fn(usize) -> bool,
) -> [f64; 2] {
    let ([gx, gy], [axx, axy, ayy]) =
        pair_sums::<true>(at, i, neighbours, weights, include, |j| phi[j] - reference);
    let det = axx * ayy - axy * axy;
    if invertible_moment(det, c) {
        [(ayy * gx - axy * gy) / det, (axx * gy - axy * gx) / det]
    } else {
        [DIM / c.n0 * gx, DIM / c.n0 * gy]
    }
}

/// Whether a moment matrix with determinant `det` is far enough from singular for the corrective
/// matrix ([`MOMENT_DETERMINANT_FLOOR`]).
#[inline(always)]
fn invertible_moment(det: f64, c: &LatticeConstants) -> bool {
    let full = c.n0 / DIM;
    det > MOMENT_DETERMINANT_FLOOR * full * full
}

/// The velocity divergence with the corrective matrix, tr(C_i D_i), from the sums
/// D_i = Σ w/r² (u_j − u_i) ⊗ r_ij (`strain`, as [xx, xy, yx, yy]: the velocity's component
/// first) and M_i = Σ w/r² r_ij ⊗ r_ij (`moment`, [xx, xy, yy]) over the same neighbours,
/// C_i = M_i⁻¹: exact for a linear velocity field on any neighbourhood, tr(G M C) = tr(G). Where
/// the moment matrix is near singular, the plain (d/n0) tr(D_i).
#[inline(always)]
pub fn corrected_divergence(strain: [f64; 4], moment: [f64; 3], c: &LatticeConstants) -> f64 {
    let [dxx, dxy, dyx, dyy] = strain;
    let [axx, axy, ayy] = moment;
    let det = axx * ayy - axy * axy;
    if invertible_moment(det, c) {
        (ayy * dxx - axy * (dxy + dyx) + axx * dyy) / det
    } else {
        DIM / c.n0 * (dxx + dyy)
    }
}

/// Where [`matrix_gradient_with`] falls back to the plain gradient: a moment matrix whose
/// determinant is below this fraction of the full lattice's (n0/d)². A particle with half its
/// neighbourhood (a flat free surface) has 1/4, one in a right-angled corner of the fluid 1/16.
pub const MOMENT_DETERMINANT_FLOOR: f64 = 0.01;

/// (d/n0) Σ f(j) r_ij / r² w over the included neighbours: the sum of both gradients, `f(j)`
/// the pair's difference.
#[inline(always)]
fn pair_gradient(
    at: Positions<'_>,
    i: usize,
    neighbours: &[u32],
    weights: Weights<'_>,
    c: &LatticeConstants,
    include: impl Fn(usize) -> bool,
    difference: impl Fn(usize) -> f64,
) -> [f64; 2] {
    let ([gx, gy], _) = pair_sums::<false>(at, i, neighbours, weights, include, difference);
    [DIM / c.n0 * gx, DIM / c.n0 * gy]
}

/// Σ f(j) r_ij / r² w over the included neighbours and, with `MOMENT`, the moment matrix
/// Σ w r_ij ⊗ r_ij / r² as [xx, xy, yy] (zero without: the plain gradient does not pay for it).
#[inline(always)]
fn pair_sums<const MOMENT: bool>(
    at: Positions<'_>,
    i: usize,
    neighbours: &[u32],
    weights: Weights<'_>,
    include: impl Fn(usize) -> bool,
    difference: impl Fn(usize) -> f64,
) -> ([f64; 2], [f64; 3]) {
    let (mut gx, mut gy) = (0.0, 0.0);
    let mut moment = [0.0; 3];
    for (k, &j) in neighbours.iter().enumerate() {
        let j = j as usize;
        if include(j) {
            let (dx, dy, r2) = at.offset(i, j);
            let s = if MOMENT {
                let w = weights.at(k, r2) / r2;
                moment[0] += w * dx * dx;
                moment[1] += w * dx * dy;
                moment[2] += w * dy * dy;
                difference(j) * w
            } else {
                difference(j) / r2 * weights.at(k, r2)
            };
            gx += s * dx;
            gy += s * dy;
        }
    }
    ([gx, gy], moment)
}

/// The smallest φ over i and its included neighbours within re (the minimum pressure p̂_i).
#[inline]
pub fn neighbourhood_minimum(
    at: Positions<'_>,
    i: usize,
    neighbours: &[u32],
    c: &LatticeConstants,
    phi: &[f64],
    include: impl Fn(usize) -> bool,
) -> f64 {
    neighbourhood_minimum_and_any(at, i, neighbours, c, phi, include, |_| false).0
}

/// [`neighbourhood_minimum`], and in the same pass whether any neighbour within re (included
/// or not) is `marked`.
#[inline]
pub fn neighbourhood_minimum_and_any(
    at: Positions<'_>,
    i: usize,
    neighbours: &[u32],
    c: &LatticeConstants,
    phi: &[f64],
    include: impl Fn(usize) -> bool,
    marked: impl Fn(usize) -> bool,
) -> (f64, bool) {
    let re2 = c.re * c.re;
    let (mut minimum, mut any) = (phi[i], false);
    for &j in neighbours {
        let j = j as usize;
        if at.offset(i, j).2 < re2 {
            if include(j) {
                minimum = minimum.min(phi[j]);
            }
            any |= marked(j);
        }
    }
    (minimum, any)
}

/// ⟨∇·u⟩_i.
#[inline]
pub fn divergence(
    at: Positions<'_>,
    i: usize,
    neighbours: &[u32],
    c: &LatticeConstants,
    (ux, uy): (&[f64], &[f64]),
    include: impl Fn(usize) -> bool,
) -> f64 {
    let mut sum = 0.0;
    for &j in neighbours {
        let j = j as usize;
        if include(j) {
            let (dx, dy, r2) = at.offset(i, j);
            let w = weight(r2.sqrt(), c.re);
            sum += ((ux[j] - ux[i]) * dx + (uy[j] - uy[i]) * dy) / r2 * w;
        }
    }
    DIM / c.n0 * sum
}

/// ⟨∇·u⟩_i with the corrective matrix ([`corrected_divergence`]), the operator of
/// [`crate::Divergence::CorrectiveMatrix`] (the PPE's assembly sums the same terms fused with its
/// Laplacian).
#[inline]
pub fn matrix_divergence(
    at: Positions<'_>,
    i: usize,
    neighbours: &[u32],
    weights: Weights<'_>,
    c: &LatticeConstants,
    (ux, uy): (&[f64], &[f64]),
    include: impl Fn(usize) -> bool,
) -> f64 {
    let mut strain = [0.0; 4];
    let mut moment = [0.0; 3];
    for (k, &j) in neighbours.iter().enumerate() {
        let j = j as usize;
        if include(j) {
            let (dx, dy, r2) = at.offset(i, j);
            let w = weights.at(k, r2) / r2;
            let difference = (ux[j] - ux[i], uy[j] - uy[i]);
            add_strain_pair(&mut strain, &mut moment, w, difference, (dx, dy));
        }
    }
    corrected_divergence(strain, moment, c)
}

/// Adds one pair to the sums of [`corrected_divergence`]: `w` the pair's weight over r², `du`
/// the velocity difference u_j − u_i and `d` the offset r_ij.
#[inline(always)]
pub fn add_strain_pair(
    strain: &mut [f64; 4],
    moment: &mut [f64; 3],
    w: f64,
    (du, dv): (f64, f64),
    (dx, dy): (f64, f64),
) {
    let (du, dv) = (w * du, w * dv);
    strain[0] += du * dx;
    strain[1] += du * dy;
    strain[2] += dv * dx;
    strain[3] += dv * dy;
    moment[0] += w * dx * dx;
    moment[1] += w * dx * dy;
    moment[2] += w * dy * dy;
}

/// ⟨∇²φ⟩_i for a scalar field.
#[inline]
pub fn laplacian(
    at: Positions<'_>,
    i: usize,
    neighbours: &[u32],
    c: &LatticeConstants,
    phi: &[f64],
    include: impl Fn(usize) -> bool,
) -> f64 {
    let mut sum = 0.0;
    for &j in neighbours {
        let j = j as usize;
        if include(j) {
            let w = weight(at.offset(i, j).2.sqrt(), c.re);
            sum += (phi[j] - phi[i]) * w;
        }
    }
    2.0 * DIM / (c.lambda * c.n0) * sum
}

/// ⟨∇²u⟩_i for a vector field, both components in one pass.
#[inline]
pub fn laplacian_vector(
    at: Positions<'_>,
    i: usize,
    neighbours: &[u32],
    c: &LatticeConstants,
    (ux, uy): (&[f64], &[f64]),
    include: impl Fn(usize) -> bool,
) -> [f64; 2] {
    let (mut sx, mut sy) = (0.0, 0.0);
    for &j in neighbours {
        let j = j as usize;
        if include(j) {
            let w = weight(at.offset(i, j).2.sqrt(), c.re);
            sx += (ux[j] - ux[i]) * w;
            sy += (uy[j] - uy[i]) * w;
        }
    }
    let k = 2.0 * DIM / (c.lambda * c.n0);
    [k * sx, k * sy]
}
