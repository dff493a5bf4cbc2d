//! Envelope (skyline) Cholesky factorisation for the pressure Poisson system.
//!
//! The unknowns are reordered by a spatial key (x, then y): in a long, shallow flume every particle's
//! neighbours then lie within a few columns of it, so row i of A has its first non-zero in column
//! f_i = i − b_i with a small b_i (≈ re/l0 × particles per column). Cholesky fill stays inside that
//! envelope, so the factorisation costs Σ b_i² / 2 multiply-adds and the solves 2 Σ b_i — for a flume
//! at l0 = 0.02 m a fraction of one conjugate-gradient solve, and exact. The rows of L are stored
//! contiguously from f_i to i, so every inner product runs over two contiguous slices. Serial and
//! in a fixed order, so the result never depends on the thread count. The pressure solve uses it
//! through [`super::split_envelope`], which cuts the unknowns into two slabs that two threads
//! factor at once; the multigrid's coarsest level uses it whole, in its own order.
//!
//! Its cost on the flume and the variants tried and dropped are in `docs/performance.md` (section
//! "The envelope factor").

use super::LinearError;
use super::SparseSystem;

/// Reusable buffers of the envelope factorisation.
#[derive(Debug, Clone, Default)]
pub struct EnvelopeWorkspace {
    /// New position → unknown.
    order: Vec<u32>,
    /// Unknown → new position.
    position: Vec<u32>,
    /// First column of each (reordered) row.
    first: Vec<u32>,
    /// Start of each row in `values`, length n + 1.
    start: Vec<usize>,
    /// Row i of L: columns first[i] ..= i.
    values: Vec<f64>,
    /// Right-hand side, then solution, in the new order.
    rhs: Vec<f64>,
    /// Buffers of the ordering.
    sorter: SpatialOrder,
}

impl EnvelopeWorkspace {
    /// Orders the unknowns by `(key_x, key_y)` and sizes the envelope; returns Σ b_i², the
    /// factorisation's work, so a caller can compare it with an iterative solve before factoring.
    pub fn analyse(&mut self, system: &SparseSystem, key_x: &[f64], key_y: &[f64]) -> f64 {
        self.sorter.sort(key_x, key_y, &mut self.order);
        debug_assert_eq!(self.order.len(), system.len());
        self.size_envelope(system)
    }

    /// As [`EnvelopeWorkspace::analyse`], keeping the unknowns in their own order.
    pub fn analyse_in_order(&mut self, system: &SparseSystem) -> f64 {
        self.order.clear();
        self.order.extend(0..system.len() as u32);
        self.size_envelope(system)
    }

    /// As [`EnvelopeWorkspace::analyse`], over the unknowns of `order` alone (in that order): the
    /// factor is that of the submatrix of A on those rows and columns.
    pub(super) fn analyse_subset(
        &mut self,
        system: &SparseSystem,
        order: impl Iterator<Item = u32>,
    ) -> f64 {
        self.order.clear();
        self.order.extend(order);
        self.size_envelope(system)
    }

    /// Sizes the envelope of `system` in the order `self.order`; returns Σ b_i².
    fn size_envelope(&mut self, system: &SparseSystem) -> f64 {
        // Unknowns outside the order (a slab's neighbours) have no position: their couplings are
        // left out of the envelope and of the factor.
        self.position.clear();
        self.position.resize(system.len(), u32::MAX);
        for (new, &old) in self.order.iter().enumerate() {
            self.position[old as usize] = new as u32;
        }
        self.first.clear();
        self.start.clear();
        self.start.push(0);
        let mut work = 0.0;
        for (new, &old) in self.order.iter().enumerate() {
            let old = old as usize;
            let range = system.row_offsets[old] as usize..system.row_offsets[old + 1] as usize;
            let first = system.columns[range]
                .iter()
                .map(|&c| self.position[c as usize])
                .fold(new as u32, u32::min);
            self.first.push(first);
            let width = new + 1 - first as usize;
            self.start.push(self.start[new] + width);
            work += (width * width) as f64;
        }
        work
    }

    /// Factors the system analysed last and solves it into `x` (unknown order). Errors when a pivot
    /// is not positive (the matrix is not positive definite).
    pub fn factor_and_solve(
        &mut self,
        system: &SparseSystem,
        x: &mut [f64],
    ) -> Result<(), LinearError> {
        self.factor(system)?;
        self.solve(system, x);
        Ok(())
    }

    /// Solves `system` (its right-hand side) into `x` (unknown order) with the last factor.
    pub fn solve(&mut self, system: &SparseSystem, x: &mut [f64]) {
        let mut rhs = std::mem::take(&mut self.rhs);
        self.solve_with(|i| system.rhs[i], |i, value| x[i] = value, &mut rhs);
        self.rhs = rhs;
    }

    /// Factors the system analysed last. Errors when a pivot is not positive (the matrix is not
    /// positive definite).
    pub fn factor(&mut self, system: &SparseSystem) -> Result<(), LinearError> {
        let n = self.order.len();
        let total = self.start[n];
        self.values.clear();
        self.values.resize(total, 0.0);
        // Scatter A's lower triangle into the envelope rows.
        for (new, &old) in self.order.iter().enumerate() {
            let old = old as usize;
            let row0 = self.start[new];
            let first = self.first[new] as usize;
            self.values[row0 + new - first] = system.diagonal[old];
            let range = system.row_offsets[old] as usize..system.row_offsets[old + 1] as usize;
            for (&c, &v) in system.columns[range.clone()]
                .iter()
                .zip(&system.values[range])
            {
                let col = self.position[c as usize] as usize;
                if col < new {
                    self.values[row0 + col - first] += v;
                }
            }
        }
        // Row-oriented Cholesky: L_ij = (A_ij − Σ_k L_ik L_jk) / L_jj, L_ii = √(A_ii − Σ_k L_ik²).
        // Each entry waits on the one before it in its row, so two rows are interleaved: row i + 1
        // needs row i only for its entry (i + 1, i), and the two chains overlap in the processor.
        // Every entry is computed exactly as row by row.
        let mut i = 0;
        while i < n {
            let (fa, row_a) = (self.first[i] as usize, self.start[i]);
            let (done, rest) = self.values.split_at_mut(row_a);
            let (current, rest) = rest.split_at_mut(i + 1 - fa);
            let mut next = (i + 1 < n).then(|| {
                let fb = self.first[i + 1] as usize;
                (&mut rest[..i + 2 - fb], fb)
            });
            let low = next.as_ref().map_or(fa, |&(_, fb)| fa.min(fb));
            for j in low..i {
                let (fj, row_j) = (self.first[j] as usize, self.start[j]);
                let row_j = &done[row_j..self.start[j + 1]];
                if j >= fa {
                    eliminate(current, fa, j, row_j, fj);
                }
                if let Some((row_b, fb)) = next.as_mut()
                    && j >= *fb
                {
                    eliminate(row_b, *fb, j, row_j, fj);
                }
            }
            finish_pivot(current, fa, i)?;
            if let Some((row_b, fb)) = next {
                if i >= fb {
                    eliminate(row_b, fb, i, current, fa);
                }
                finish_pivot(row_b, fb, i + 1)?;
                i += 2;
            } else {
                i += 1;
            }
        }
        Ok(())
    }

    /// Stored entries of the factor (Σ b_i + n).
    pub fn factor_entries(&self) -> usize {
        self.values.len()
    }

    /// x = A⁻¹ b with the last [`EnvelopeWorkspace::factor`]: `b(i)` gives b_i and `x(i, value)`
    /// receives x_i, both in unknown order; `scratch` holds the vector in the factor's order.
    pub fn solve_with(
        &self,
        b: impl Fn(usize) -> f64,
        mut x: impl FnMut(usize, f64),
        scratch: &mut Vec<f64>,
    ) {
        scratch.clear();
        scratch.extend(self.order.iter().map(|&old| b(old as usize)));
        self.forward(scratch);
        self.backward(scratch);
        for (new, &old) in self.order.iter().enumerate() {
            x(old as usize, scratch[new]);
        }
    }

    /// y = L⁻¹ y in place (the factor's order).
    pub(super) fn forward(&self, y: &mut [f64]) {
        forward_rows(y, |i| self.row(i));
    }

    /// y = L⁻ᵀ y in place (the factor's order).
    pub(super) fn backward(&self, y: &mut [f64]) {
        backward_rows(y, |i| self.row(i));
    }

    /// Rows of the factor's order.
    pub(super) fn len(&self) -> usize {
        self.order.len()
    }

    /// The unknowns in the factor's order.
    pub(super) fn order(&self) -> &[u32] {
        &self.order
    }

    /// Position of `unknown` in the factor's order, if it is one of its rows.
    #[inline(always)]
    pub(super) fn position(&self, unknown: u32) -> Option<usize> {
        let p = self.position[unknown as usize];
        (p != u32::MAX).then_some(p as usize)
    }

    /// Row k of L: its first column and its entries, columns first ..= k.
    #[inline(always)]
    pub(super) fn row(&self, k: usize) -> (usize, &[f64]) {
        (
            self.first[k] as usize,
            &self.values[self.start[k]..self.start[k + 1]],
        )
    }
}

/// y = L⁻¹ y in place, for the lower-triangular L whose row i is `row(i)`: its first column and
/// its entries, columns first ..= i (the envelope's rows, or a dense factor's with first = 0).
#[inline(always)]
pub(super) fn forward_rows<'a>(y: &mut [f64], row: impl Fn(usize) -> (usize, &'a [f64])) {
    for i in 0..y.len() {
        let (fi, l) = row(i);
        let s = dot_unrolled(&l[..i - fi], &y[fi..i]);
        y[i] = (y[i] - s) / l[i - fi];
    }
}

/// y = L⁻ᵀ y in place, L as in [`forward_rows`].
#[inline(always)]
pub(super) fn backward_rows<'a>(y: &mut [f64], row: impl Fn(usize) -> (usize, &'a [f64])) {
    for i in (0..y.len()).rev() {
        let (fi, l) = row(i);
        let yi = y[i] / l[i - fi];
        y[i] = yi;
        let (lower, _) = y.split_at_mut(i);
        for (r, &v) in lower[fi..].iter_mut().zip(&l[..i - fi]) {
            *r -= v * yi;
        }
    }
}

/// L_ij of row i (columns `first`..=i in `row`) from the finished row j (columns `first_j`..=j).
#[inline(always)]
pub(super) fn eliminate(row: &mut [f64], first: usize, j: usize, row_j: &[f64], first_j: usize) {
    let k0 = first.max(first_j);
    let s = dot_unrolled(
        &row[k0 - first..j - first],
        &row_j[k0 - first_j..j - first_j],
    );
    row[j - first] = (row[j - first] - s) / row_j[j - first_j];
}

/// L_ii of row i once its other entries are final. Errors when the pivot is not positive.
#[inline(always)]
pub(super) fn finish_pivot(row: &mut [f64], first: usize, i: usize) -> Result<(), LinearError> {
    let diagonal = i - first;
    let d = row[diagonal] - dot_unrolled(&row[..diagonal], &row[..diagonal]);
    if d.is_nan() || d <= 0.0 || !d.is_finite() {
        return Err(LinearError::Pivot { pivot: d, row: i });
    }
    row[diagonal] = d.sqrt();
    Ok(())
}

/// Sorts the unknowns by x, then y, then index (the order of [`f64::total_cmp`]), with reusable
/// buffers.
#[derive(Debug, Clone, Default)]
pub(super) struct SpatialOrder {
    keys: Vec<(u64, u64, u32)>,
    bucketed: Vec<(u64, u64, u32)>,
    bucket_of: Vec<u32>,
    bucket_start: Vec<u32>,
}

/// Unknowns per bucket of x, on average, in [`SpatialOrder::sort`].
const PER_BUCKET: usize = 8;

impl SpatialOrder {
    /// The unknowns at (`key_x`, `key_y`) in order, into `order`.
    ///
    /// The keys go first into buckets of equal width in x (a counting sort; a bucket's x range
    /// lies wholly below the next one's, so this is already the order of x up to each bucket),
    /// then each bucket is sorted on its own: the same order as one sort of all keys, in about a
    /// third of the time on the flume.
    pub(super) fn sort(&mut self, key_x: &[f64], key_y: &[f64], order: &mut Vec<u32>) {
        let n = key_x.len();
        // Sorting (x, y, index) as integers gives the order of `f64::total_cmp` on x, then y,
        // then the index, without an indirection per comparison.
        self.keys.clear();
        self.keys.extend((0..n).map(|i| {
            (
                total_order_key(key_x[i]),
                total_order_key(key_y[i]),
                i as u32,
            )
        }));
        let (low, high, finite) = key_x.iter().fold(
            (f64::INFINITY, f64::NEG_INFINITY, true),
            |(l, h, finite), &x| (l.min(x), h.max(x), finite && x.is_finite()),
        );
        let buckets = n / PER_BUCKET;
        order.clear();
        if buckets < 2 || !finite || high <= low {
            self.keys.sort_unstable();
            order.extend(self.keys.iter().map(|k| k.2));
            return;
        }
        // Monotone in x: (x − low) and the product round monotonically, and so does the cast.
        let scale = buckets as f64 / (high - low);
        self.bucket_of.clear();
        self.bucket_of.extend(
            key_x
                .iter()
                .map(|&x| (((x - low) * scale) as usize).min(buckets - 1) as u32),
        );
        crate::neighbours::counting_sort(&self.bucket_of, buckets, &mut self.bucket_start, order);
        self.bucketed.clear();
        self.bucketed
            .extend(order.iter().map(|&i| self.keys[i as usize]));
        for b in 0..buckets {
            let range = self.bucket_start[b] as usize..self.bucket_start[b + 1] as usize;
            self.bucketed[range].sort_unstable();
        }
        order.clear();
        order.extend(self.bucketed.iter().map(|k| k.2));
    }
}

/// An integer whose unsigned order is the order of [`f64::total_cmp`].
#[inline(always)]
fn total_order_key(value: f64) -> u64 {
    let bits = value.to_bits() as i64;
    // As `total_cmp`: flip the magnitude bits of negative values, then compare as signed; flipping
    // the sign bit turns the signed comparison into an unsigned one.
    let flipped = bits ^ ((((bits >> 63) as u64) >> 1) as i64);
    (flipped as u64) ^ (1 << 63)
}

/// Dot product with four accumulators (fixed order, so deterministic).
#[inline(always)]
pub(super) fn dot_unrolled(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ta, tb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    let tail: f64 = ta.iter().zip(tb).map(|(x, y)| x * y).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

#[cfg(test)]
mod tests {
    use super::super::test_systems::{laplacian_1d, laplacian_2d, max_difference, residual};
    use super::super::{EnvelopeWorkspace, LinearError, cholesky, dot};
    use super::{SpatialOrder, total_order_key};

    #[test]
    fn bucketed_order_is_the_order_of_one_sort() {
        let mut state = 3u64;
        let mut next = move || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut sorter = SpatialOrder::default();
        let mut order = Vec::new();
        for (n, spread) in [(5, 1.0), (300, 1.0), (3000, 6.0), (3000, 1e-9)] {
            // Clustered x (a flume's columns), repeated values, a negative zero and negatives.
            let mut x: Vec<f64> = (0..n)
                .map(|i| {
                    ((next() * spread * 50.0).floor() / 50.0) - 0.3 * (i % 7 == 0) as u8 as f64
                })
                .collect();
            let y: Vec<f64> = (0..n).map(|_| (next() * 10.0).floor()).collect();
            x[0] = -0.0;
            if n > 1 {
                x[1] = 0.0;
            }
            for with_infinity in [false, true] {
                if with_infinity {
                    x[n / 2] = f64::INFINITY;
                }
                sorter.sort(&x, &y, &mut order);
                let mut expected: Vec<u32> = (0..n as u32).collect();
                expected.sort_by(|&a, &b| {
                    let (a, b) = (a as usize, b as usize);
                    x[a].total_cmp(&x[b])
                        .then(y[a].total_cmp(&y[b]))
                        .then(a.cmp(&b))
                });
                assert_eq!(
                    order, expected,
                    "n {n}, spread {spread}, infinity {with_infinity}"
                );
            }
        }
    }

    #[test]
    fn integer_keys_order_as_total_cmp() {
        let values = [
            f64::NEG_INFINITY,
            -1e300,
            -2.5,
            -1e-300,
            -0.0,
            0.0,
            1e-300,
            0.3,
            0.30000000000000004,
            7.0,
            f64::INFINITY,
        ];
        for a in values {
            for b in values {
                assert_eq!(
                    total_order_key(a).cmp(&total_order_key(b)),
                    a.total_cmp(&b),
                    "{a} vs {b}"
                );
            }
        }
    }

    #[test]
    fn envelope_cholesky_solves_exactly_and_matches_faer() {
        let (s, kx, ky) = laplacian_2d(300, 12);
        let mut env = EnvelopeWorkspace::default();
        let work = env.analyse(&s, &kx, &ky);
        // Ordered by x, each row reaches back about one column of 12 unknowns.
        let n = s.len() as f64;
        assert!(work <= n * 14.0 * 14.0, "envelope work {work}");
        let mut x_env = vec![0.0; s.len()];
        env.factor_and_solve(&s, &mut x_env).unwrap();
        let norm_b = dot(&s.rhs, &s.rhs).sqrt();
        assert!(residual(&s, &x_env) < 1e-12 * norm_b);
        let mut x_ch = vec![0.0; s.len()];
        cholesky(&s, &mut x_ch).unwrap();
        let max_diff = max_difference(&x_env, &x_ch);
        assert!(max_diff < 1e-10, "max difference {max_diff:e}");
        // The workspace is reusable: a second, different system in the same buffers.
        let (s2, kx2, ky2) = laplacian_2d(7, 5);
        env.analyse(&s2, &kx2, &ky2);
        let mut x2 = vec![0.0; s2.len()];
        env.factor_and_solve(&s2, &mut x2).unwrap();
        assert!(residual(&s2, &x2) < 1e-12 * dot(&s2.rhs, &s2.rhs).sqrt());
    }

    #[test]
    fn envelope_cholesky_refuses_an_indefinite_matrix() {
        let mut s = laplacian_1d(10);
        s.diagonal[4] = -3.0;
        let keys: Vec<f64> = (0..10).map(|i| i as f64).collect();
        let mut env = EnvelopeWorkspace::default();
        env.analyse(&s, &keys, &keys);
        let err = env.factor_and_solve(&s, &mut [0.0; 10]).unwrap_err();
        assert!(
            matches!(err, LinearError::Pivot { row: 4, pivot } if pivot <= 0.0),
            "{err:?}"
        );
        assert!(err.to_string().contains("not positive definite"), "{err}");
    }
}
