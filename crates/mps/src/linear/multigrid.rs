//! Aggregation multigrid preconditioner for the pressure Poisson system.
//!
//! Notay (2010), "An aggregation-based algebraic multigrid method", ETNA 37: each coarse level groups
//! the unknowns of the finer one by two passes of pairwise aggregation — every unknown pairs with its
//! strongest still-free neighbour (the most negative a_ij, at least β = 0.25 of the row's strongest)
//! — so an aggregate holds about four unknowns. The prolongation P is piecewise constant, hence the
//! Galerkin matrix A_c = Pᵀ A P just sums the entries between aggregates, stays sparse (about as many
//! entries per row as A) and keeps A's M-matrix sign pattern. Coarsening stops at
//! [`COARSEST_UNKNOWNS`], which a dense Cholesky factor solves exactly.
//!
//! One application is a W(1,1)-cycle: one damped-Jacobi step from zero, restriction of the residual,
//! two coarse corrections (the second from the first one's residual; a V-cycle took 22 iterations
//! per step where this takes 14), an over-corrected prolongation and one more Jacobi step. Jacobi
//! from zero costs no product with A, so a cycle costs about three products on the finest level —
//! measured cheaper per step than symmetric Gauss–Seidel (26 iterations, but 5.7 products per
//! cycle, as its rows depend on each other). The cycle is a fixed symmetric positive definite
//! operator, as the conjugate gradient needs, and every entry is computed alike on any number of
//! threads.
//!
//! Aggregation and the Galerkin products are serial and visit rows in index order.
//!
//! Measured on the dam-break matrix (4030 unknowns; levels 4030, 1016, 260, 72, 24): setup 0.56 ms;
//! a cycle 130 µs on one thread, of which 52 µs below the finest level, and 105 µs on two, where the
//! finest level speeds up 1.5× and the coarse part not at all (its loops are a few µs each, the size
//! of a fork–join's cost). This, and the serial setup, is why the solve barely gains from a second
//! thread. Tried and dropped, for no measured gain: reusing the aggregation over several steps
//! (Galerkin products redone), freezing the whole hierarchy (17 instead of 14 iterations), a W-cycle
//! on the top two levels only (15 iterations), a parallel Galerkin product, and a K-cycle (Notay &
//! Vassilevski 2008: two flexible-CG steps per coarse level, with a flexible outer CG) — the same
//! 15 iterations from zero as this W-cycle, at a dearer cycle (145 against 128 µs).

use rayon::prelude::*;

use super::{CHUNK, SparseSystem};

/// Coarsening stops once a level has at most this many unknowns; it is then solved densely.
pub const COARSEST_UNKNOWNS: usize = 40;

/// Largest coarsest level solved by a dense Cholesky factor; a larger one (when aggregation stalls
/// on a nearly uncoupled matrix, such as a spray of droplets) is smoothed by one Jacobi step.
pub const MAX_DENSE_UNKNOWNS: usize = 400;

/// Strong-coupling threshold β of the pairing: j may pair with i only if −a_ij ≥ β max_k(−a_ik).
const STRONG_COUPLING: f64 = 0.25;

/// A level that shrinks by less than this factor ends the hierarchy (aggregation has stalled).
const MIN_COARSENING: f64 = 0.8;

/// Damping ω of the Jacobi smoother, x += ω D⁻¹ (b − A x). Measured on the dam-break benchmark
/// (with [`COARSE_CORRECTION_SCALE`] = 1.7): 13.9, 13.7, 14.3 iterations per step at ω = 0.8, 0.9, 1.0.
const JACOBI_WEIGHT: f64 = 0.9;

/// Over-correction α of the coarse-grid correction x += α P x_c. A piecewise-constant prolongation
/// under-estimates smooth errors; α > 1 compensates (Notay 2010, §3; Braess 1995) and keeps the
/// cycle symmetric positive definite for any α > 0. Measured on the dam-break benchmark (ω = 0.9):
/// 14.7, 14.0, 13.7, 13.8, 14.8 iterations per step at α = 1.3, 1.5, 1.7, 2.0, 2.5.
const COARSE_CORRECTION_SCALE: f64 = 1.7;

/// Levels with fewer unknowns run their loops serially. Measured with two threads on the dam-break
/// matrix: a cycle takes 101 µs with 512, 120 µs with 128 or 1024 (one thread: 133 µs).
const PARALLEL_UNKNOWNS: usize = 512;

const FREE: u32 = u32::MAX;

/// One coarse level: the aggregation that forms it from the finer level, and its Galerkin matrix.
#[derive(Debug, Clone, Default)]
struct Level {
    /// Coarse unknown of each unknown of the finer level.
    aggregate: Vec<u32>,
    /// `members[member_start[c]..member_start[c + 1]]`: the finer unknowns of coarse unknown c, in
    /// increasing order.
    member_start: Vec<u32>,
    members: Vec<u32>,
    /// A_c = Pᵀ A P (its `rhs` is unused).
    matrix: SparseSystem,
}

/// The vectors of one level during a cycle.
#[derive(Debug, Clone, Default)]
struct Vectors {
    /// Right-hand side.
    rhs: Vec<f64>,
    /// Correction.
    x: Vec<f64>,
    /// Residual b − A x after the pre-smoothing.
    residual: Vec<f64>,
    /// The first correction of a W-cycle's coarse level.
    saved: Vec<f64>,
    /// 1/a_ii of the level's matrix.
    inverse_diagonal: Vec<f64>,
}

/// Reusable hierarchy and buffers; rebuilt by [`MultigridWorkspace::setup`] for each matrix.
#[derive(Debug, Clone, Default)]
pub struct MultigridWorkspace {
    /// Coarse levels in use (the buffers beyond are kept for reuse).
    depth: usize,
    levels: Vec<Level>,
    /// `vectors[k]` for level k; level 0 is the system itself.
    vectors: Vec<Vectors>,
    /// Dense lower Cholesky factor of the coarsest matrix, row-major.
    coarsest_factor: Vec<f64>,
    /// Intermediate level between the two pairing passes.
    half: Level,
    /// Scratch of the Galerkin product: the output slot of each coarse column in the current row.
    slot: Vec<u32>,
}

impl MultigridWorkspace {
    /// Unknowns on each level, finest first.
    pub fn level_sizes(&self, system: &SparseSystem) -> Vec<usize> {
        std::iter::once(system.len())
            .chain(self.levels[..self.depth].iter().map(|l| l.matrix.len()))
            .collect()
    }

    /// Builds the hierarchy for `system`. Errors when the coarsest matrix is not positive definite.
    pub fn setup(&mut self, system: &SparseSystem) -> Result<(), String> {
        self.depth = 0;
        loop {
            if self.levels.len() == self.depth {
                self.levels.push(Level::default());
            }
            let (built, rest) = self.levels.split_at_mut(self.depth);
            let finer = built.last().map_or(system, |l| &l.matrix);
            let n = finer.len();
            if n <= COARSEST_UNKNOWNS {
                break;
            }
            // Two pairing passes; the second pairs the pairs.
            let (half, level) = (&mut self.half, &mut rest[0]);
            let pairs = pair(finer, &mut half.aggregate);
            galerkin(finer, half, pairs, &mut self.slot);
            let quads = pair(&half.matrix, &mut level.aggregate);
            galerkin(&half.matrix, level, quads, &mut self.slot);
            // Compose the two maps and regroup the members by final aggregate.
            for a in half.aggregate.iter_mut() {
                *a = level.aggregate[*a as usize];
            }
            std::mem::swap(&mut level.aggregate, &mut half.aggregate);
            group_members(
                &level.aggregate,
                quads,
                &mut level.member_start,
                &mut level.members,
            );
            self.depth += 1;
            if quads as f64 > MIN_COARSENING * n as f64 {
                break;
            }
        }
        self.vectors.resize_with(self.depth + 1, Vectors::default);
        for k in 0..=self.depth {
            let matrix = level_matrix(&self.levels, system, k);
            let v = &mut self.vectors[k];
            for buffer in [&mut v.rhs, &mut v.x, &mut v.residual, &mut v.saved] {
                buffer.clear();
                buffer.resize(matrix.len(), 0.0);
            }
            v.inverse_diagonal.clear();
            v.inverse_diagonal
                .extend(matrix.diagonal.iter().map(|d| 1.0 / d));
        }
        let coarsest = level_matrix(&self.levels, system, self.depth);
        if coarsest.len() > MAX_DENSE_UNKNOWNS {
            // Aggregation stalled on a large, nearly uncoupled level: a dense factor would cost
            // O(n²) memory and O(n³) time, so the coarsest level gets a Jacobi step instead.
            self.coarsest_factor.clear();
            return Ok(());
        }
        dense_cholesky(coarsest, &mut self.coarsest_factor)
    }

    /// z = B r, B the cycle built by the last [`MultigridWorkspace::setup`] for `system`.
    pub fn apply(&mut self, system: &SparseSystem, r: &[f64], z: &mut [f64]) {
        self.vectors[0].rhs.copy_from_slice(r);
        self.cycle(system, 0);
        z.copy_from_slice(&self.vectors[0].x);
    }

    /// x_k ≈ A_k⁻¹ b_k on level k, from x_k = 0.
    fn cycle(&mut self, system: &SparseSystem, k: usize) {
        if k == self.depth {
            let v = &mut self.vectors[k];
            if self.coarsest_factor.is_empty() {
                for ((x, b), inverse) in v.x.iter_mut().zip(&v.rhs).zip(&v.inverse_diagonal) {
                    *x = b * inverse;
                }
            } else {
                dense_solve(&self.coarsest_factor, &v.rhs, &mut v.x);
            }
            return;
        }
        let weight = JACOBI_WEIGHT;
        let matrix = level_matrix(&self.levels, system, k);
        let (this, rest) = self.vectors[k..].split_first_mut().expect("level vectors");
        // Pre-smoothing from zero, x = ω D⁻¹ b, then the residual, restricted.
        for_each_block(&mut this.x, |start, xs| {
            for (i, x) in (start..).zip(xs) {
                *x = weight * this.inverse_diagonal[i] * this.rhs[i];
            }
        });
        residual(matrix, &this.rhs, &this.x, &mut this.residual);
        let level = &self.levels[k];
        let fine_residual = &this.residual;
        for_each_block(&mut rest[0].rhs, |start, out| {
            for (c, value) in (start..).zip(out) {
                let members = level.member_start[c] as usize..level.member_start[c + 1] as usize;
                *value = level.members[members]
                    .iter()
                    .map(|&i| fine_residual[i as usize])
                    .sum();
            }
        });
        self.cycle(system, k + 1);
        if k + 1 < self.depth {
            // W-cycle: a second coarse correction, from the first one's residual.
            let coarse_matrix = &self.levels[k].matrix;
            let v = &mut self.vectors[k + 1];
            std::mem::swap(&mut v.x, &mut v.saved);
            residual(coarse_matrix, &v.rhs, &v.saved, &mut v.residual);
            std::mem::swap(&mut v.rhs, &mut v.residual);
            self.cycle(system, k + 1);
            let v = &mut self.vectors[k + 1];
            for (x, s) in v.x.iter_mut().zip(&v.saved) {
                *x += s;
            }
        }
        let matrix = level_matrix(&self.levels, system, k);
        let (this, rest) = self.vectors[k..].split_first_mut().expect("level vectors");
        let (coarse, aggregate) = (&rest[0].x, &self.levels[k].aggregate);
        for_each_block(&mut this.x, |start, xs| {
            for (i, x) in (start..).zip(xs) {
                *x += COARSE_CORRECTION_SCALE * coarse[aggregate[i] as usize];
            }
        });
        // Post-smoothing, x += ω D⁻¹ (b − A x).
        residual(matrix, &this.rhs, &this.x, &mut this.residual);
        let (inverse, r) = (&this.inverse_diagonal, &this.residual);
        for_each_block(&mut this.x, |start, xs| {
            for (i, x) in (start..).zip(xs) {
                *x += weight * inverse[i] * r[i];
            }
        });
    }
}

/// The matrix of level k: the system itself for k = 0, else coarse level k's Galerkin matrix.
fn level_matrix<'a>(levels: &'a [Level], system: &'a SparseSystem, k: usize) -> &'a SparseSystem {
    if k == 0 {
        system
    } else {
        &levels[k - 1].matrix
    }
}

/// Runs `f(start, block)` over blocks of [`CHUNK`] entries: in parallel on the larger levels,
/// serially below [`PARALLEL_UNKNOWNS`], where a parallel region costs more than the work. No entry
/// depends on how the blocks are formed or shared out (none of these kernels sums across rows), so
/// neither does the result.
fn for_each_block(values: &mut [f64], f: impl Fn(usize, &mut [f64]) + Sync) {
    if values.len() < PARALLEL_UNKNOWNS {
        f(0, values);
    } else {
        values
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, block)| f(c * CHUNK, block));
    }
}

/// One pass of pairwise aggregation: `aggregate[i]` receives the pair of unknown i. Returns the number
/// of pairs (singletons included).
fn pair(matrix: &SparseSystem, aggregate: &mut Vec<u32>) -> usize {
    let n = matrix.len();
    aggregate.clear();
    aggregate.resize(n, FREE);
    let mut count = 0u32;
    for i in 0..n {
        if aggregate[i] != FREE {
            continue;
        }
        let range = matrix.row_offsets[i] as usize..matrix.row_offsets[i + 1] as usize;
        let strongest = matrix.values[range.clone()]
            .iter()
            .fold(0.0f64, |m, &v| m.max(-v));
        let threshold = STRONG_COUPLING * strongest;
        let mut best: Option<usize> = None;
        let mut best_coupling = 0.0;
        for (&j, &v) in matrix.columns[range.clone()]
            .iter()
            .zip(&matrix.values[range])
        {
            let (j, coupling) = (j as usize, -v);
            if aggregate[j] == FREE && coupling >= threshold && coupling > best_coupling {
                best = Some(j);
                best_coupling = coupling;
            }
        }
        aggregate[i] = count;
        if let Some(j) = best {
            aggregate[j] = count;
        }
        count += 1;
    }
    count as usize
}

/// Counting sort of the finer unknowns by aggregate (stable, so members are in increasing order).
fn group_members(aggregate: &[u32], count: usize, start: &mut Vec<u32>, members: &mut Vec<u32>) {
    start.clear();
    start.resize(count + 1, 0);
    for &a in aggregate {
        start[a as usize + 1] += 1;
    }
    for c in 0..count {
        start[c + 1] += start[c];
    }
    members.clear();
    members.resize(aggregate.len(), 0);
    let mut next: Vec<u32> = start[..count].to_vec();
    for (i, &a) in aggregate.iter().enumerate() {
        members[next[a as usize] as usize] = i as u32;
        next[a as usize] += 1;
    }
}

/// A_c = Pᵀ A P for the piecewise-constant P of `level.aggregate`: entry (I, J) is the sum of a_ij
/// over i in I and j in J. Columns of a row appear in the order first met.
fn galerkin(fine: &SparseSystem, level: &mut Level, count: usize, slot: &mut Vec<u32>) {
    group_members(
        &level.aggregate,
        count,
        &mut level.member_start,
        &mut level.members,
    );
    let coarse = &mut level.matrix;
    coarse.clear();
    slot.clear();
    slot.resize(count, FREE);
    for c in 0..count {
        let row_start = coarse.columns.len();
        let mut diagonal = 0.0;
        for &i in &level.members[level.member_start[c] as usize..level.member_start[c + 1] as usize]
        {
            let i = i as usize;
            diagonal += fine.diagonal[i];
            for k in fine.row_offsets[i] as usize..fine.row_offsets[i + 1] as usize {
                let target = level.aggregate[fine.columns[k] as usize] as usize;
                let value = fine.values[k];
                if target == c {
                    diagonal += value;
                } else if (slot[target] as usize) < row_start || slot[target] == FREE {
                    slot[target] = coarse.columns.len() as u32;
                    coarse.columns.push(target as u32);
                    coarse.values.push(value);
                } else {
                    coarse.values[slot[target] as usize] += value;
                }
            }
        }
        coarse.diagonal.push(diagonal);
        coarse.row_offsets.push(coarse.columns.len() as u32);
    }
}

/// r = b − A x.
fn residual(matrix: &SparseSystem, b: &[f64], x: &[f64], r: &mut [f64]) {
    for_each_block(r, |start, out| {
        for (i, value) in (start..).zip(out) {
            *value = b[i] - matrix.row_product(i, x);
        }
    });
}

/// Dense lower Cholesky factor of a small system, row-major in `factor`.
fn dense_cholesky(matrix: &SparseSystem, factor: &mut Vec<f64>) -> Result<(), String> {
    let n = matrix.len();
    factor.clear();
    factor.resize(n * n, 0.0);
    for i in 0..n {
        factor[i * n + i] = matrix.diagonal[i];
        for k in matrix.row_offsets[i] as usize..matrix.row_offsets[i + 1] as usize {
            factor[i * n + matrix.columns[k] as usize] += matrix.values[k];
        }
    }
    for i in 0..n {
        for j in 0..=i {
            let (row_i, row_j) = (&factor[i * n..i * n + j], &factor[j * n..j * n + j]);
            let s = factor[i * n + j] - row_i.iter().zip(row_j).map(|(a, b)| a * b).sum::<f64>();
            if i == j {
                if s <= 0.0 || !s.is_finite() {
                    return Err(format!(
                        "coarsest multigrid matrix is not positive definite (pivot {s:e} at {i})"
                    ));
                }
                factor[i * n + i] = s.sqrt();
            } else {
                factor[i * n + j] = s / factor[j * n + j];
            }
        }
    }
    Ok(())
}

/// x = (L Lᵀ)⁻¹ b with the factor of [`dense_cholesky`].
fn dense_solve(factor: &[f64], b: &[f64], x: &mut [f64]) {
    let n = b.len();
    for i in 0..n {
        let row = &factor[i * n..i * n + i];
        x[i] =
            (b[i] - row.iter().zip(&x[..i]).map(|(a, b)| a * b).sum::<f64>()) / factor[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = x[i];
        for j in i + 1..n {
            s -= factor[j * n + i] * x[j];
        }
        x[i] = s / factor[i * n + i];
    }
}
