//! The envelope Cholesky factorisation in two slabs that two threads factor at once.
//!
//! The unknowns, sorted by x as for [`EnvelopeWorkspace`], are cut at the median into a left and a
//! right half. The right half's unknowns that couple to the left half form the border S (about two
//! columns of particles); the rest of the right half is the right slab B, and the left half is the
//! left slab A. No unknown of A couples to one of B, so in the order [A, B, S]
//!
//! ```text
//!     | A_AA   0     A_AS |          | L_A   0     0   |
//! A = | 0      A_BB  A_BS |,     L = | 0     L_B   0   |,   L_SA = A_SA L_A⁻ᵀ, L_SB = A_SB L_B⁻ᵀ,
//!     | A_SA   A_SB  A_SS |          | L_SA  L_SB  L_C |    L_C L_Cᵀ = A_SS − L_SA L_SAᵀ − L_SB L_SBᵀ.
//! ```
//!
//! L_A and L_B are envelope factors of their own slabs, computed side by side (`rayon::join`), each
//! with its rows of L_SA or L_SB and its part of the Schur complement; the Schur complement of the
//! border (a few dozen unknowns) is then factored densely. B is ordered by decreasing x so that, in
//! both slabs, the rows that couple to the border come last: a border row of L_SA is then non-zero
//! only from its first coupled column to the slab's end (forward substitution fills no further), a
//! few bandwidths. The solve runs the slabs' substitutions side by side the same way.
//!
//! The cut, the orders and every sum are fixed by the matrix and the positions alone, so the result
//! is the same for any number of threads; it is the exact solution up to round-off, like the single
//! envelope's (whose round-off it does not reproduce bit for bit: 2·10⁻¹⁵ of the largest |x| on
//! the flume's and the dam break's matrices). Like every solver here it relies on A being
//! symmetric, pattern included: that no row of A couples to B follows from no row of B coupling
//! to A. Systems under 256 unknowns, and cuts whose border would be large, are factored
//! as one slab.
//!
//! Measured on the flume, case 8 (2583 unknowns: slabs of 1291 and 1272, Σb² 4.5·10⁵ and 4.8·10⁵,
//! a border of 20): on two threads the factor takes 170–270 µs against 430–460 µs for the single
//! envelope, and the solve 0.41 ms per step against 0.67; on one thread both are the same within
//! noise.

use super::LinearError;
use super::SparseSystem;
use super::envelope::{
    EnvelopeWorkspace, SpatialOrder, backward_rows, dot_unrolled, eliminate, finish_pivot,
    forward_rows,
};

/// Systems with fewer unknowns are factored as one slab (the cut would cost more than it saves).
const MIN_SPLIT_UNKNOWNS: usize = 256;

/// A cut whose border has more unknowns than this (or more than an eighth of all) is not made:
/// the border's dense Schur complement grows with its square and its factor with its cube (a tall,
/// narrow column of water cut by x would put half its unknowns in the border).
const MAX_BORDER_UNKNOWNS: usize = 400;

/// Reusable buffers of the two-slab envelope factorisation.
#[derive(Debug, Clone, Default)]
pub struct SplitEnvelopeWorkspace {
    /// Left and right slabs (the right one by decreasing x).
    slabs: [Slab; 2],
    /// Border unknowns, by increasing x.
    border: Vec<u32>,
    /// Border index of each unknown (`u32::MAX` for slab unknowns).
    border_index: Vec<u32>,
    /// A_SS − L_SA L_SAᵀ − L_SB L_SBᵀ, then its Cholesky factor L_C: dense, row-major, lower triangle.
    schur: Vec<f64>,
    /// The border's part of the solution vector.
    border_vector: Vec<f64>,
    /// The unknowns in spatial order, and the buffers that sort them.
    sorter: SpatialOrder,
    sorted: Vec<u32>,
    /// Position of each unknown in `sorted`.
    rank: Vec<u32>,
    /// Each slab's Σ b², from the last analysis.
    slab_work: [f64; 2],
}

/// One slab: its envelope factor, its rows of the border's L_S·, and its part of the solve.
#[derive(Debug, Clone, Default)]
struct Slab {
    factor: EnvelopeWorkspace,
    /// Row s of this slab's L_S· is non-zero in columns `first[s]..` (to the slab's end), stored
    /// in `values[start[s]..start[s + 1]]`.
    first: Vec<usize>,
    start: Vec<usize>,
    values: Vec<f64>,
    /// This slab's L_S· L_S·ᵀ (dense lower triangle of the border's size).
    schur_part: Vec<f64>,
    /// The solve's vector in the slab's order.
    vector: Vec<f64>,
}

impl SplitEnvelopeWorkspace {
    /// Orders and cuts the unknowns by their positions (`key_x`, `key_y`) and sizes the factors;
    /// returns the factorisation's work in the units of [`EnvelopeWorkspace::analyse`] (Σ b_i² of
    /// both slabs and the border's share), so a caller can weigh it against an iterative solve.
    pub fn analyse(&mut self, system: &SparseSystem, key_x: &[f64], key_y: &[f64]) -> f64 {
        let n = system.len();
        // The sort and the cut are serial; the other threads spin through them (see
        // `parallel::serial`), so that they are awake for the slabs' sizing.
        let split = crate::parallel::serial(|| {
            self.sorter.sort(key_x, key_y, &mut self.sorted);
            self.border.clear();
            self.border_index.clear();
            self.border_index.resize(n, u32::MAX);
            if n < MIN_SPLIT_UNKNOWNS {
                return n;
            }
            let half = n / 2;
            self.rank.clear();
            self.rank.resize(n, 0);
            for (r, &u) in self.sorted.iter().enumerate() {
                self.rank[u as usize] = r as u32;
            }
            for &u in &self.sorted[half..] {
                let u = u as usize;
                let row = system.row_offsets[u] as usize..system.row_offsets[u + 1] as usize;
                if system.columns[row]
                    .iter()
                    .any(|&c| (self.rank[c as usize] as usize) < half)
                {
                    self.border_index[u] = self.border.len() as u32;
                    self.border.push(u as u32);
                }
            }
            if self.border.len() > MAX_BORDER_UNKNOWNS.min(n / 8) {
                for &u in &self.border {
                    self.border_index[u as usize] = u32::MAX;
                }
                self.border.clear();
                return n;
            }
            half
        });
        let (border, border_index, sorted) = (&self.border, &self.border_index, &self.sorted);
        let [left, right] = &mut self.slabs;
        let (a, b) = rayon::join(
            || left.analyse(system, sorted[..split].iter().copied(), border),
            || {
                // The right half by decreasing x, without the border.
                let rest = sorted[split..].iter().rev().copied();
                right.analyse(
                    system,
                    rest.filter(|&u| border_index[u as usize] == u32::MAX),
                    border,
                )
            },
        );
        self.slab_work = [a.0, b.0];
        let m = border.len() as f64;
        // Both slabs' Σ b², the border rows' forward substitutions (each about its length
        // squared), their products for the Schur complement (m of about their mean length per
        // row) and its dense factor.
        (a.0 + b.0) + (a.1 + b.1) + m * (a.2 + b.2) + m * m * m / 3.0
    }

    /// Factors the system analysed last. Errors when a pivot is not positive (the matrix is not
    /// positive definite).
    pub fn factor(&mut self, system: &SparseSystem) -> Result<(), LinearError> {
        let border = &self.border;
        let [left, right] = &mut self.slabs;
        let (a, b) = rayon::join(
            || left.factor_with_border(system, border),
            || right.factor_with_border(system, border),
        );
        a?;
        b?;
        let m = border.len();
        self.schur.clear();
        self.schur.resize(m * m, 0.0);
        for (s, &u) in border.iter().enumerate() {
            let u = u as usize;
            self.schur[s * m + s] = system.diagonal[u];
            let row = system.row_offsets[u] as usize..system.row_offsets[u + 1] as usize;
            for (&c, &v) in system.columns[row.clone()].iter().zip(&system.values[row]) {
                let t = self.border_index[c as usize];
                if (t as usize) < s {
                    self.schur[s * m + t as usize] = v;
                }
            }
        }
        for s in 0..m {
            for t in 0..=s {
                let k = s * m + t;
                self.schur[k] = (self.schur[k] - left.schur_part[k]) - right.schur_part[k];
            }
        }
        dense_cholesky(&mut self.schur, m)
    }

    /// Solves `system` (its right-hand side) into `x` (unknown order) with the last factor.
    pub fn solve(&mut self, system: &SparseSystem, x: &mut [f64]) {
        let b = &system.rhs;
        let [left, right] = &mut self.slabs;
        rayon::join(|| left.forward(b), || right.forward(b));
        let m = self.border.len();
        // L_C y_S = b_S − L_SA y_A − L_SB y_B, then L_Cᵀ x_S = y_S.
        let y = &mut self.border_vector;
        y.clear();
        y.extend(
            self.border
                .iter()
                .enumerate()
                .map(|(s, &u)| (b[u as usize] - left.border_product(s)) - right.border_product(s)),
        );
        let l = &self.schur;
        let row = |s: usize| (0, &l[s * m..=s * m + s]);
        forward_rows(y, row);
        backward_rows(y, row);
        let y = &*y;
        rayon::join(|| left.backward(y), || right.backward(y));
        for slab in [&*left, &*right] {
            for (&u, &v) in slab.factor.order().iter().zip(&slab.vector) {
                x[u as usize] = v;
            }
        }
        for (&u, &v) in self.border.iter().zip(y) {
            x[u as usize] = v;
        }
    }

    /// Each slab's factorisation work Σ b² (left, right), from the last analysis.
    pub fn slab_work(&self) -> [f64; 2] {
        self.slab_work
    }

    /// Unknowns in the left slab, the right slab and the border (for the benchmarks' reports).
    pub fn sizes(&self) -> [usize; 3] {
        [
            self.slabs[0].factor.len(),
            self.slabs[1].factor.len(),
            self.border.len(),
        ]
    }
}

impl Slab {
    /// Orders the slab (its unknowns `order`) and sizes its factor and its rows of L_S·. Returns
    /// the factor's Σ b², and the rows' Σ length² and Σ length.
    fn analyse(
        &mut self,
        system: &SparseSystem,
        order: impl Iterator<Item = u32>,
        border: &[u32],
    ) -> (f64, f64, f64) {
        let work = self.factor.analyse_subset(system, order);
        let (squares, total) = self.size_border(system, border);
        (work, squares, total)
    }

    /// Sizes this slab's rows of L_S· (its factor analysed): row s starts at the first slab column
    /// that border unknown s couples to. Returns (Σ length², Σ length).
    fn size_border(&mut self, system: &SparseSystem, border: &[u32]) -> (f64, f64) {
        let len = self.factor.len();
        self.first.clear();
        self.start.clear();
        self.start.push(0);
        let (mut squares, mut total) = (0.0, 0.0);
        for &u in border {
            let u = u as usize;
            let row = system.row_offsets[u] as usize..system.row_offsets[u + 1] as usize;
            let first = system.columns[row]
                .iter()
                .filter_map(|&c| self.factor.position(c))
                .fold(len, usize::min);
            let length = len - first;
            self.first.push(first);
            self.start.push(self.start.last().unwrap() + length);
            squares += (length * length) as f64;
            total += length as f64;
        }
        (squares, total)
    }

    /// The slab's factor, its rows of L_S· (L_slab l_s = a_s by forward substitution from the
    /// row's first column) and its part L_S· L_S·ᵀ of the Schur complement.
    fn factor_with_border(
        &mut self,
        system: &SparseSystem,
        border: &[u32],
    ) -> Result<(), LinearError> {
        self.factor.factor(system)?;
        let len = self.factor.len();
        self.values.clear();
        self.values.resize(*self.start.last().unwrap_or(&0), 0.0);
        for (s, &u) in border.iter().enumerate() {
            let (first, l_s) = (
                self.first[s],
                &mut self.values[self.start[s]..self.start[s + 1]],
            );
            let u = u as usize;
            let row = system.row_offsets[u] as usize..system.row_offsets[u + 1] as usize;
            for (&c, &v) in system.columns[row.clone()].iter().zip(&system.values[row]) {
                if let Some(p) = self.factor.position(c) {
                    l_s[p - first] = v;
                }
            }
            for k in first..len {
                let (fk, row_k) = self.factor.row(k);
                let j0 = fk.max(first);
                let sum = dot_unrolled(&row_k[j0 - fk..k - fk], &l_s[j0 - first..k - first]);
                l_s[k - first] = (l_s[k - first] - sum) / row_k[k - fk];
            }
        }
        let m = border.len();
        self.schur_part.clear();
        self.schur_part.resize(m * m, 0.0);
        for s in 0..m {
            for t in 0..=s {
                let j0 = self.first[s].max(self.first[t]);
                let l_s = &self.values[self.start[s] + (j0 - self.first[s])..self.start[s + 1]];
                let l_t = &self.values[self.start[t] + (j0 - self.first[t])..self.start[t + 1]];
                self.schur_part[s * m + t] = dot_unrolled(l_s, l_t);
            }
        }
        Ok(())
    }

    /// y = L_slab⁻¹ b_slab.
    fn forward(&mut self, b: &[f64]) {
        self.vector.clear();
        self.vector
            .extend(self.factor.order().iter().map(|&u| b[u as usize]));
        self.factor.forward(&mut self.vector);
    }

    /// (L_S· y)_s for the slab's y of the forward substitution.
    fn border_product(&self, s: usize) -> f64 {
        let l_s = &self.values[self.start[s]..self.start[s + 1]];
        dot_unrolled(l_s, &self.vector[self.first[s]..])
    }

    /// x = L_slab⁻ᵀ (y − L_S·ᵀ x_S) for the border's solution `x_border`.
    fn backward(&mut self, x_border: &[f64]) {
        for (s, &xs) in x_border.iter().enumerate() {
            let l_s = &self.values[self.start[s]..self.start[s + 1]];
            for (y, &l) in self.vector[self.first[s]..].iter_mut().zip(l_s) {
                *y -= l * xs;
            }
        }
        self.factor.backward(&mut self.vector);
    }
}

/// Dense Cholesky in place of the m × m lower triangle of `a` (row-major): the envelope's row
/// steps with every row starting at column 0. Errors when a pivot is not positive.
fn dense_cholesky(a: &mut [f64], m: usize) -> Result<(), LinearError> {
    for i in 0..m {
        let (done, rest) = a.split_at_mut(i * m);
        let row_i = &mut rest[..=i];
        for j in 0..i {
            eliminate(row_i, 0, j, &done[j * m..=j * m + j], 0);
        }
        finish_pivot(row_i, 0, i).map_err(|e| LinearError::In {
            part: "the border of the two-slab factor",
            source: Box::new(e),
        })?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::test_systems::{laplacian_2d, max_difference, residual};
    use super::super::*;
    use super::*;

    #[test]
    fn split_envelope_solves_exactly_in_two_slabs_and_a_border() {
        let (s, kx, ky) = laplacian_2d(300, 12);
        let mut split = SplitEnvelopeWorkspace::default();
        let work = split.analyse(&s, &kx, &ky);
        let mut env = EnvelopeWorkspace::default();
        let whole = env.analyse(&s, &kx, &ky);
        // Cut at x = 150: the border is the column of 12 unknowns there.
        println!(
            "sizes {:?}, work {work} against {whole} whole",
            split.sizes()
        );
        assert_eq!(split.sizes(), [1800, 1788, 12]);
        assert!(work < 1.1 * whole, "split work {work} against {whole}");
        let mut x_split = vec![0.0; s.len()];
        split.factor(&s).unwrap();
        split.solve(&s, &mut x_split);
        let norm_b = dot(&s.rhs, &s.rhs).sqrt();
        assert!(residual(&s, &x_split) < 1e-12 * norm_b);
        let mut x_env = vec![0.0; s.len()];
        env.factor_and_solve(&s, &mut x_env).unwrap();
        let max_diff = max_difference(&x_split, &x_env);
        assert!(max_diff < 1e-10, "max difference {max_diff:e}");
        // Reusable; a small system, and a tall column whose cut by x would put half of it in the
        // border, are one slab with no border.
        for (nx, ny) in [(7, 5), (2, 600)] {
            let (s2, kx2, ky2) = laplacian_2d(nx, ny);
            split.analyse(&s2, &kx2, &ky2);
            assert_eq!(split.sizes(), [nx * ny, 0, 0], "{nx} × {ny}");
            let mut x2 = vec![0.0; s2.len()];
            split.factor(&s2).unwrap();
            split.solve(&s2, &mut x2);
            assert!(residual(&s2, &x2) < 1e-12 * dot(&s2.rhs, &s2.rhs).sqrt());
        }
    }

    #[test]
    fn split_envelope_gives_the_same_bits_on_any_pool() {
        let (s, kx, ky) = laplacian_2d(120, 20);
        let solutions: Vec<Vec<f64>> = (1..=3)
            .map(|threads| {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                let mut split = SplitEnvelopeWorkspace::default();
                let mut x = vec![0.0; s.len()];
                pool.install(|| {
                    split.analyse(&s, &kx, &ky);
                    split.factor(&s).unwrap();
                    split.solve(&s, &mut x);
                });
                x
            })
            .collect();
        for x in &solutions[1..] {
            assert!(
                x.iter()
                    .zip(&solutions[0])
                    .all(|(a, b)| a.to_bits() == b.to_bits())
            );
        }
    }

    #[test]
    fn split_envelope_refuses_an_indefinite_slab_or_border() {
        let (s, kx, ky) = laplacian_2d(40, 8);
        // Unknown k = j·40 + i: i = 5 lies in the left slab, i = 20 (the cut) in the border.
        for (k, part) in [(3 * 40 + 5, "slab"), (3 * 40 + 20, "border")] {
            let mut bad = s.clone();
            bad.diagonal[k] = -3.0;
            let mut split = SplitEnvelopeWorkspace::default();
            split.analyse(&bad, &kx, &ky);
            let err = split.factor(&bad).unwrap_err();
            assert!(
                err.to_string().contains("not positive definite"),
                "{part}: {err}"
            );
            match (&err, part) {
                (LinearError::Pivot { pivot, .. }, "slab") => assert!(*pivot <= 0.0),
                (
                    LinearError::In {
                        part: where_,
                        source,
                    },
                    "border",
                ) => {
                    assert_eq!(*where_, "the border of the two-slab factor");
                    assert!(matches!(**source, LinearError::Pivot { .. }), "{err}");
                }
                _ => panic!("{part}: {err:?}"),
            }
        }
    }
}
