//! Sparse symmetric positive definite systems and their solvers: a preconditioned conjugate gradient
//! (Jacobi, block incomplete Cholesky or [`multigrid`]; run by a [`team`] of threads, deterministic),
//! an [`envelope`] Cholesky factor (also in two slabs factored side by side: [`split_envelope`]) and
//! a sparse Cholesky factorisation from faer.

use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{MatMut, Side};
use rayon::prelude::*;

pub mod envelope;
pub mod multigrid;
pub mod split_envelope;
pub mod team;
pub use envelope::EnvelopeWorkspace;
pub use multigrid::MultigridWorkspace;
pub use split_envelope::SplitEnvelopeWorkspace;
use team::{Entries, Member, SharedVector, block_rows};

/// Why a linear solve failed (the step reports it as `MpsError::PressureSolve`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinearError {
    /// A Cholesky pivot that is not positive (or not finite): the matrix is not positive
    /// definite in floating point.
    #[error("envelope Cholesky: pivot {pivot:e} at row {row}: the matrix is not positive definite")]
    Pivot {
        /// The pivot.
        pivot: f64,
        /// Its row, in the factor's order.
        row: usize,
    },
    /// The conjugate gradient met a direction p with pᵀAp ≤ 0 (or not finite).
    #[error("matrix is not positive definite (pᵀAp = {0:e})")]
    Indefinite(f64),
    /// The conjugate gradient did not reach its tolerance within the iteration cap.
    #[error(
        "conjugate gradient did not reach relative residual {tolerance:e} in {iterations} \
         iterations (reached {reached:e})"
    )]
    NotConverged {
        /// The relative residual asked for.
        tolerance: f64,
        /// The cap.
        iterations: usize,
        /// The relative residual reached.
        reached: f64,
    },
    /// faer's sparse Cholesky failed.
    #[error("{stage} Cholesky: {message}")]
    Faer {
        /// `symbolic` or `numeric`.
        stage: &'static str,
        /// faer's error.
        message: String,
    },
    /// A failure inside one part of a solver.
    #[error("{part}: {source}")]
    In {
        /// The part (the coarsest multigrid level, the border of the two-slab factor).
        part: &'static str,
        /// What failed there.
        #[source]
        source: Box<LinearError>,
    },
}

/// Rows per parallel task in vector kernels. Fixed, so that every partial sum — and so every result —
/// is the same for any number of threads.
const CHUNK: usize = 256;

/// A symmetric system A x = b: the diagonal apart, the off-diagonal entries in compressed rows.
#[derive(Debug, Clone, Default)]
pub struct SparseSystem {
    /// Row offsets into `columns` and `values`, length `n + 1`.
    pub row_offsets: Vec<u32>,
    /// Column of each off-diagonal entry.
    pub columns: Vec<u32>,
    /// Value of each off-diagonal entry.
    pub values: Vec<f64>,
    /// Diagonal entries, length n.
    pub diagonal: Vec<f64>,
    /// Right-hand side b, length n.
    pub rhs: Vec<f64>,
}

impl SparseSystem {
    /// Number of unknowns.
    pub fn len(&self) -> usize {
        self.diagonal.len()
    }

    /// True for a system with no unknown.
    pub fn is_empty(&self) -> bool {
        self.diagonal.is_empty()
    }

    /// Empties the system, keeping its buffers: no unknown, `row_offsets == [0]`.
    pub fn clear(&mut self) {
        self.row_offsets.clear();
        self.row_offsets.push(0);
        self.columns.clear();
        self.values.clear();
        self.diagonal.clear();
        self.rhs.clear();
    }

    /// Appends rows: row r has `lengths[r]` off-diagonal entries, taken in order from `columns` and
    /// `values`, and the diagonal entry `diagonal[r]` (the right-hand side is the caller's).
    pub fn append_rows(
        &mut self,
        lengths: &[u32],
        columns: &[u32],
        values: &[f64],
        diagonal: &[f64],
    ) {
        let mut total = self.row_offsets.last().copied().unwrap_or(0);
        for &length in lengths {
            total += length;
            self.row_offsets.push(total);
        }
        self.columns.extend_from_slice(columns);
        self.values.extend_from_slice(values);
        self.diagonal.extend_from_slice(diagonal);
    }

    /// (A x)_row.
    #[inline(always)]
    fn row_product<V: Entries + ?Sized>(&self, row: usize, x: &V) -> f64 {
        let range = self.row_offsets[row] as usize..self.row_offsets[row + 1] as usize;
        let (columns, values) = (&self.columns[range.clone()], &self.values[range]);
        // Four partial sums, so that consecutive multiply-adds do not wait on each other.
        let mut sums = [0.0; 4];
        let mut column_quads = columns.chunks_exact(4);
        let mut value_quads = values.chunks_exact(4);
        for (c, v) in (&mut column_quads).zip(&mut value_quads) {
            for k in 0..4 {
                sums[k] += v[k] * x.entry(c[k] as usize);
            }
        }
        let mut tail = self.diagonal[row] * x.entry(row);
        for (&c, &v) in column_quads.remainder().iter().zip(value_quads.remainder()) {
            tail += v * x.entry(c as usize);
        }
        (sums[0] + sums[1]) + (sums[2] + sums[3]) + tail
    }

    /// y = A x.
    pub fn multiply(&self, x: &[f64], y: &mut [f64]) {
        y.par_chunks_mut(CHUNK).enumerate().for_each(|(c, out)| {
            let start = c * CHUNK;
            for (k, value) in out.iter_mut().enumerate() {
                *value = self.row_product(start + k, x);
            }
        });
    }

    /// The dense matrix (tests and small problems).
    pub fn to_dense(&self) -> Vec<Vec<f64>> {
        let n = self.len();
        let mut a = vec![vec![0.0; n]; n];
        for (i, row) in a.iter_mut().enumerate() {
            row[i] = self.diagonal[i];
            for k in self.row_offsets[i] as usize..self.row_offsets[i + 1] as usize {
                row[self.columns[k] as usize] += self.values[k];
            }
        }
        a
    }
}

/// Deterministic dot product: fixed chunks, partial sums added in chunk order.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    dot_with(a, b, &mut Vec::new())
}

/// [`dot`] with `partials` (reused) for the per-chunk sums.
fn dot_with(a: &[f64], b: &[f64], partials: &mut Vec<f64>) -> f64 {
    a.par_chunks(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .map(|(x, y)| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>())
        .collect_into_vec(partials);
    partials.iter().sum()
}

/// Preconditioner of the conjugate gradient.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    Default,
    serde::Serialize,
    serde::Deserialize,
    schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Preconditioner {
    /// M = diag(A): cheap per iteration, but about 180 iterations per dam-break step.
    Jacobi,
    /// Block-Jacobi over fixed blocks of [`BLOCK`] consecutive unknowns, each block preconditioned by
    /// its diagonal-modified incomplete Cholesky factor M_b = (D + L) D⁻¹ (D + Lᵀ), with L the strict
    /// lower triangle of the block and d_i = a_ii − Σ_{j<i} a_ij² / d_j (the "D-ILU" of Pommerell;
    /// equal to IC(0) on a five-point stencil). Blocks are independent, so it runs in parallel, and they
    /// never depend on the thread count, so neither does the result.
    BlockIncompleteCholesky,
    /// One W-cycle of aggregation multigrid (see [`multigrid`]). The default: about 14 iterations
    /// per dam-break step, and 2.7 times faster per solve than Jacobi there.
    #[default]
    Multigrid,
}

/// Unknowns per block of [`Preconditioner::BlockIncompleteCholesky`].
pub const BLOCK: usize = 512;

/// Scratch vectors of the conjugate gradient, kept between steps to avoid allocation.
#[derive(Debug, Clone, Default)]
pub struct CgWorkspace {
    solution: SharedVector,
    residual: SharedVector,
    direction: SharedVector,
    product: SharedVector,
    /// Preconditioned residual z = M⁻¹ r.
    preconditioned: SharedVector,
    /// Per-block partial sums of pᵀAp, rᵀr and rᵀz.
    partial_pq: SharedVector,
    partial_rr: SharedVector,
    partial_rz: SharedVector,
    /// Per-chunk partial sums of bᵀb.
    partial_bb: Vec<f64>,
    /// 1/d_i of the preconditioner (Jacobi: 1/a_ii).
    inverse_diagonal: Vec<f64>,
    multigrid: MultigridWorkspace,
    /// The preconditioner the last setup built (None where it failed).
    chosen: Option<Preconditioner>,
}

impl CgWorkspace {
    /// Builds the preconditioner for `system` on this thread (the conjugate gradient builds the
    /// multigrid on its team instead, [`multigrid_setup_on_team`]).
    fn prepare(
        &mut self,
        system: &SparseSystem,
        preconditioner: Preconditioner,
    ) -> Result<(), LinearError> {
        // Every entry of the diagonal is written below.
        let n = system.len();
        match preconditioner {
            Preconditioner::Multigrid => return self.multigrid.setup(system),
            Preconditioner::Jacobi => {
                self.inverse_diagonal.resize(n, 0.0);
                self.inverse_diagonal
                    .par_iter_mut()
                    .zip(&system.diagonal)
                    .for_each(|(m, d)| *m = 1.0 / d);
            }
            Preconditioner::BlockIncompleteCholesky => {
                self.inverse_diagonal.resize(n, 0.0);
                self.inverse_diagonal
                    .par_chunks_mut(BLOCK)
                    .enumerate()
                    .for_each(|(b, inv)| {
                        let start = b * BLOCK;
                        let end = start + inv.len();
                        for i in start..end {
                            let mut d = system.diagonal[i];
                            for k in
                                system.row_offsets[i] as usize..system.row_offsets[i + 1] as usize
                            {
                                let j = system.columns[k] as usize;
                                if j >= start && j < i {
                                    let a = system.values[k];
                                    d -= a * a * inv[j - start];
                                }
                            }
                            inv[i - start] = 1.0 / d;
                        }
                    });
            }
        }
        Ok(())
    }

    /// z = M⁻¹ r by the members of a team; returns with z complete.
    fn apply(&self, m: Member<'_>, system: &SparseSystem, preconditioner: Preconditioner) {
        let (r, z, inv) = (&self.residual, &self.preconditioned, &self.inverse_diagonal);
        let n = system.len();
        match preconditioner {
            Preconditioner::Multigrid => self.multigrid.apply_shared(m, system, r, z),
            Preconditioner::Jacobi => {
                for i in m.rows(n) {
                    z.set(i, inv[i] * r.get(i));
                }
                m.sync();
            }
            Preconditioner::BlockIncompleteCholesky => {
                for b in m.share(n.div_ceil(BLOCK)) {
                    let start = b * BLOCK;
                    let end = (start + BLOCK).min(n);
                    // (D + L) u = r, forward.
                    for (i, &inverse) in (start..end).zip(&inv[start..end]) {
                        let mut sum = r.get(i);
                        for k in system.row_offsets[i] as usize..system.row_offsets[i + 1] as usize
                        {
                            let j = system.columns[k] as usize;
                            if j >= start && j < i {
                                sum -= system.values[k] * z.get(j);
                            }
                        }
                        z.set(i, sum * inverse);
                    }
                    // (D + Lᵀ) z = D u, backward (A is symmetric: row i holds column i's entries).
                    for i in (start..end).rev() {
                        let mut sum = 0.0;
                        for k in system.row_offsets[i] as usize..system.row_offsets[i + 1] as usize
                        {
                            let j = system.columns[k] as usize;
                            if j > i && j < end {
                                sum += system.values[k] * z.get(j);
                            }
                        }
                        z.set(i, z.get(i) - sum * inv[i]);
                    }
                }
                m.sync();
            }
        }
    }
}

/// Estimated cost (ns on the reference machine, see below) of an envelope solve with factorisation
/// work `sum_b2` = Σ b_i² over `unknowns` rows. Measured on this repository's 2-core machine, one
/// thread (`examples/ppe_solvers.rs`): about 0.21 ns per unit of Σ b² (dam-break matrices:
/// Σ b² = 4.7e7 in 9.5 ms, 2.5e7 in 5.4 ms), plus 140 ns per unknown for the ordering, the scatter
/// and the two triangular solves (flume case 8: Σ b² = 9.3e5, 2573 unknowns, 0.55 ms).
pub fn envelope_cost(sum_b2: f64, unknowns: usize) -> f64 {
    0.21 * sum_b2 + 140.0 * unknowns as f64
}

/// Estimated cost (ns, as [`envelope_cost`]) of a conjugate-gradient solve of `system` to 1e-8 with
/// `preconditioner`, per stored entry (off-diagonal and diagonal). Measured on the dam-break
/// benchmark (52 000 entries): the multigrid solve, setup included, about 70 ns per entry (14
/// iterations, 3.6 ms; flume case 8: 76 ns); Jacobi about 180 ns (180 iterations at 0.8 ns per entry
/// and iteration, 9.6 ms); the block incomplete Cholesky about 250 ns (103 iterations, 13 ms).
///
/// The estimate is still the one measured at 1e-8, although the default tolerance is 1e-6 since
/// `numerics.6` (about a quarter fewer iterations): so `auto` picks between the two solvers as
/// it did in `numerics.5`, and the envelope solver's results stay bit for bit. It now
/// overestimates the conjugate gradient; on case 8 at l0 = 0.01 m the two are about even
/// (envelope 6.3 ms, `examples/ppe_flume.rs`). Retuning it would move which systems each solver
/// gets, a change of results to measure first.
pub fn conjugate_gradient_cost(preconditioner: Preconditioner, system: &SparseSystem) -> f64 {
    let entries = (system.columns.len() + system.len()) as f64;
    let per_entry = match preconditioner {
        Preconditioner::Multigrid => 70.0,
        Preconditioner::Jacobi => 180.0,
        Preconditioner::BlockIncompleteCholesky => 250.0,
    };
    per_entry * entries
}

/// Outcome of an iterative solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveStats {
    /// Iterations taken (0 for a direct solve).
    pub iterations: usize,
    /// Final relative residual ‖b − Ax‖ / ‖b‖.
    pub relative_residual: f64,
}

/// Fewest unknowns per member of the team that runs a conjugate-gradient solve: below this a
/// member's share of a multigrid level costs less than keeping the members in step.
pub const UNKNOWNS_PER_MEMBER: usize = 1024;

/// Preconditioned conjugate gradient; `x` holds the initial guess (warm start) on entry and the
/// solution on return. Stops when ‖b − Ax‖ ≤ `tolerance` ‖b‖. Errors after `max_iterations`.
///
/// The step warm-starts it from the last step's pressure (what that gains, and the projections
/// tried and dropped: `docs/performance.md`, section "Warm start").
///
/// The iteration runs on a [`team`] of up to all of rayon's threads (one per
/// [`UNKNOWNS_PER_MEMBER`] unknowns); its result does not depend on the team's size.
pub fn conjugate_gradient(
    system: &SparseSystem,
    x: &mut [f64],
    tolerance: f64,
    max_iterations: usize,
    preconditioner: Preconditioner,
    work: &mut CgWorkspace,
) -> Result<SolveStats, LinearError> {
    let n = system.len();
    let b = &system.rhs;
    let norm_b = dot_with(b, b, &mut work.partial_bb).sqrt();
    if n == 0 || norm_b == 0.0 {
        x.fill(0.0);
        return Ok(SolveStats {
            iterations: 0,
            relative_residual: 0.0,
        });
    }
    for v in [
        &mut work.solution,
        &mut work.residual,
        &mut work.direction,
        &mut work.product,
        &mut work.preconditioned,
    ] {
        // Each is written in full before it is read (`solution` from `x`, the others by the
        // iteration), so no zeroing.
        v.resize(n);
    }
    for v in [
        &mut work.partial_pq,
        &mut work.partial_rr,
        &mut work.partial_rz,
    ] {
        v.resize(n.div_ceil(CHUNK));
    }
    work.solution.copy_from(x);
    let members = rayon::current_num_threads()
        .min(n / UNKNOWNS_PER_MEMBER)
        .max(1);
    // The team forms before the preconditioner's setup, which its first member does while the
    // others wait at the barrier (they stay awake for the iteration), all of them computing the
    // multigrid's Galerkin products.
    let shared = std::sync::RwLock::new(work);
    let outcome = team::run(members, |m| {
        let setup = (preconditioner == Preconditioner::Multigrid)
            .then(|| multigrid_setup_on_team(m, &shared, system));
        let mut chosen = Ok(preconditioner);
        if m.index() == 0 {
            let mut work = shared.write().unwrap_or_else(|e| e.into_inner());
            // The multigrid setup fails only when its coarsest matrix is not positive definite in
            // floating point; the diagonal then still preconditions (and the iteration reports a
            // matrix that is itself indefinite).
            chosen = match setup {
                Some(Ok(())) => Ok(Preconditioner::Multigrid),
                Some(Err(_)) => work
                    .prepare(system, Preconditioner::Jacobi)
                    .map(|()| Preconditioner::Jacobi),
                None => work
                    .prepare(system, preconditioner)
                    .map(|()| preconditioner),
            };
            work.chosen = chosen.as_ref().ok().copied();
        }
        m.sync();
        let work = shared.read().unwrap_or_else(|e| e.into_inner());
        let Some(preconditioner) = work.chosen else {
            return chosen.map(|_| (0, 0.0));
        };
        iterate(
            m,
            system,
            (tolerance, norm_b),
            max_iterations,
            preconditioner,
            &work,
        )
    });
    let work = shared.into_inner().unwrap_or_else(|e| e.into_inner());
    work.solution.copy_to(x);
    outcome.map(|(iterations, residual_norm)| SolveStats {
        iterations,
        relative_residual: residual_norm / norm_b,
    })
}

/// The multigrid setup by the members of a team: the first member does its serial parts, every
/// member a share of each Galerkin product. The first member's return is the setup's outcome.
fn multigrid_setup_on_team(
    m: Member<'_>,
    shared: &std::sync::RwLock<&mut CgWorkspace>,
    system: &SparseSystem,
) -> Result<(), LinearError> {
    let mut outcome = Ok(());
    if m.index() == 0 {
        let mut work = shared.write().unwrap_or_else(|e| e.into_inner());
        work.multigrid.begin(m.size());
    }
    loop {
        if m.index() == 0 {
            let mut work = shared.write().unwrap_or_else(|e| e.into_inner());
            if let Err(message) = work.multigrid.advance(system) {
                outcome = Err(message);
            }
        }
        m.sync();
        let work = shared.read().unwrap_or_else(|e| e.into_inner());
        if !work.multigrid.pending() {
            break;
        }
        work.multigrid.galerkin_share(m, system);
        drop(work);
        m.sync();
    }
    // Every member has let go of its read access before the first one writes again.
    m.sync();
    outcome
}

/// Sum of the per-block partial sums, in block order.
fn total(partials: &SharedVector) -> f64 {
    (0..partials.len()).map(|b| partials.get(b)).sum()
}

/// One member's part of the conjugate gradient (every member takes the same decisions, from the
/// same sums) to ‖r‖ ≤ tolerance ‖b‖. Returns the iterations and the final ‖r‖.
fn iterate(
    m: Member<'_>,
    system: &SparseSystem,
    (tolerance, norm_b): (f64, f64),
    max_iterations: usize,
    preconditioner: Preconditioner,
    work: &CgWorkspace,
) -> Result<(usize, f64), LinearError> {
    let n = system.len();
    let b = &system.rhs;
    let (x, r, p, q, z) = (
        &work.solution,
        &work.residual,
        &work.direction,
        &work.product,
        &work.preconditioned,
    );
    let (rows, blocks) = (m.rows(n), m.blocks(n));
    for i in rows.clone() {
        r.set(i, b[i] - system.row_product(i, x));
    }
    m.sync();
    work.apply(m, system, preconditioner);
    // p = z, with rᵀz and rᵀr.
    for block in blocks.clone() {
        let (mut rz, mut rr) = (0.0, 0.0);
        for i in block_rows(block, n) {
            let (ri, zi) = (r.get(i), z.get(i));
            p.set(i, zi);
            rz += ri * zi;
            rr += ri * ri;
        }
        work.partial_rz.set(block, rz);
        work.partial_rr.set(block, rr);
    }
    m.sync();
    let mut rz = total(&work.partial_rz);
    let mut residual_norm = total(&work.partial_rr).sqrt();
    let jacobi = preconditioner == Preconditioner::Jacobi;
    let inverse = &work.inverse_diagonal;
    let threshold = tolerance * norm_b;
    let mut iterations = 0;
    while residual_norm > threshold {
        if iterations == max_iterations {
            return Err(LinearError::NotConverged {
                tolerance,
                iterations: max_iterations,
                reached: residual_norm / norm_b,
            });
        }
        iterations += 1;
        // q = A p and pᵀq in one pass.
        for block in blocks.clone() {
            let mut pq = 0.0;
            for i in block_rows(block, n) {
                let value = system.row_product(i, p);
                q.set(i, value);
                pq += value * p.get(i);
            }
            work.partial_pq.set(block, pq);
        }
        m.sync();
        let pq = total(&work.partial_pq);
        if pq <= 0.0 || !pq.is_finite() {
            return Err(LinearError::Indefinite(pq));
        }
        let alpha = rz / pq;
        // x += α p; r −= α q, with ‖r‖² in the same pass — and for Jacobi also z = M⁻¹ r and rᵀz.
        for block in blocks.clone() {
            let (mut rr, mut rz) = (0.0, 0.0);
            for i in block_rows(block, n) {
                x.set(i, x.get(i) + alpha * p.get(i));
                let ri = r.get(i) - alpha * q.get(i);
                r.set(i, ri);
                rr += ri * ri;
                if jacobi {
                    let zi = inverse[i] * ri;
                    z.set(i, zi);
                    rz += ri * zi;
                }
            }
            work.partial_rr.set(block, rr);
            if jacobi {
                work.partial_rz.set(block, rz);
            }
        }
        m.sync();
        residual_norm = total(&work.partial_rr).sqrt();
        if residual_norm <= threshold {
            break;
        }
        if !jacobi {
            work.apply(m, system, preconditioner);
            for block in blocks.clone() {
                let rz: f64 = block_rows(block, n).map(|i| r.get(i) * z.get(i)).sum();
                work.partial_rz.set(block, rz);
            }
            m.sync();
        }
        let rz_new = total(&work.partial_rz);
        let beta = rz_new / rz;
        rz = rz_new;
        for i in rows.clone() {
            p.set(i, z.get(i) + beta * p.get(i));
        }
        m.sync();
    }
    Ok((iterations, residual_norm))
}

/// Direct solve by sparse Cholesky (faer: AMD ordering, supernodal or simplicial by its heuristics).
/// The pattern changes every MPS step, so the symbolic factorisation is redone each call.
pub fn cholesky(system: &SparseSystem, x: &mut [f64]) -> Result<SolveStats, LinearError> {
    let n = system.len();
    if n == 0 {
        return Ok(SolveStats {
            iterations: 0,
            relative_residual: 0.0,
        });
    }
    // Lower triangle by columns = upper triangle by rows of a symmetric matrix; faer wants the row
    // indices of each column sorted.
    let mut column_offsets = Vec::with_capacity(n + 1);
    let mut row_indices = Vec::with_capacity(system.columns.len() / 2 + n);
    let mut values = Vec::with_capacity(system.columns.len() / 2 + n);
    let mut entries: Vec<(u32, f64)> = Vec::new();
    column_offsets.push(0usize);
    for j in 0..n {
        entries.clear();
        entries.push((j as u32, system.diagonal[j]));
        for k in system.row_offsets[j] as usize..system.row_offsets[j + 1] as usize {
            if system.columns[k] as usize > j {
                entries.push((system.columns[k], system.values[k]));
            }
        }
        entries.sort_unstable_by_key(|e| e.0);
        for &(i, v) in &entries {
            row_indices.push(i as usize);
            values.push(v);
        }
        column_offsets.push(row_indices.len());
    }
    let symbolic = SymbolicSparseColMatRef::new_checked(n, n, &column_offsets, None, &row_indices);
    let matrix = SparseColMatRef::new(symbolic, &values);
    let factor_symbolic =
        SymbolicLlt::try_new(symbolic, Side::Lower).map_err(|e| LinearError::Faer {
            stage: "symbolic",
            message: format!("{e:?}"),
        })?;
    let factor = Llt::try_new_with_symbolic(factor_symbolic, matrix, Side::Lower).map_err(|e| {
        LinearError::Faer {
            stage: "numeric",
            message: format!("{e:?}"),
        }
    })?;
    x.copy_from_slice(&system.rhs);
    factor.solve_in_place(MatMut::from_column_major_slice_mut(x, n, 1));
    Ok(SolveStats {
        iterations: 0,
        relative_residual: 0.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 1D Laplacian with a small shift: tridiagonal, SPD.
    fn laplacian_1d(n: usize) -> SparseSystem {
        let mut s = SparseSystem {
            row_offsets: vec![0],
            ..Default::default()
        };
        for i in 0..n {
            if i > 0 {
                s.columns.push(i as u32 - 1);
                s.values.push(-1.0);
            }
            if i + 1 < n {
                s.columns.push(i as u32 + 1);
                s.values.push(-1.0);
            }
            s.row_offsets.push(s.columns.len() as u32);
            s.diagonal.push(2.01);
            s.rhs.push((i as f64 * 0.37).sin());
        }
        s
    }

    fn residual(s: &SparseSystem, x: &[f64]) -> f64 {
        let mut ax = vec![0.0; s.len()];
        s.multiply(x, &mut ax);
        ax.iter()
            .zip(&s.rhs)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    #[test]
    fn cg_and_cholesky_agree_on_a_laplacian() {
        let s = laplacian_1d(3000);
        for preconditioner in [
            Preconditioner::Jacobi,
            Preconditioner::BlockIncompleteCholesky,
        ] {
            let mut x = vec![0.0; s.len()];
            let stats = conjugate_gradient(
                &s,
                &mut x,
                1e-12,
                10_000,
                preconditioner,
                &mut CgWorkspace::default(),
            )
            .unwrap();
            println!("{preconditioner:?}: {} iterations", stats.iterations);
            assert!(residual(&s, &x) <= 1e-12 * dot(&s.rhs, &s.rhs).sqrt() * 1.01);
        }
        let mut x_cg = vec![0.0; s.len()];
        let stats = conjugate_gradient(
            &s,
            &mut x_cg,
            1e-12,
            10_000,
            Preconditioner::Jacobi,
            &mut CgWorkspace::default(),
        )
        .unwrap();
        assert!(stats.iterations > 0 && stats.relative_residual <= 1e-12);
        let mut x_ch = vec![0.0; s.len()];
        cholesky(&s, &mut x_ch).unwrap();
        let norm_b = dot(&s.rhs, &s.rhs).sqrt();
        assert!(residual(&s, &x_ch) < 1e-10 * norm_b);
        let max_diff = max_difference(&x_cg, &x_ch);
        assert!(max_diff < 1e-9, "max difference {max_diff:e}");
    }

    /// Largest |a_i − b_i|.
    fn max_difference(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }

    /// A 2D five-point Laplacian on an nx × ny grid, numbered row by row, with a Dirichlet shift.
    fn laplacian_2d(nx: usize, ny: usize) -> (SparseSystem, Vec<f64>, Vec<f64>) {
        let mut s = SparseSystem {
            row_offsets: vec![0],
            ..Default::default()
        };
        let (mut kx, mut ky) = (Vec::new(), Vec::new());
        for j in 0..ny {
            for i in 0..nx {
                let k = j * nx + i;
                for (di, dj) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                    let (a, b) = (i as i64 + di, j as i64 + dj);
                    if a >= 0 && b >= 0 && (a as usize) < nx && (b as usize) < ny {
                        s.columns.push((b as usize * nx + a as usize) as u32);
                        s.values.push(-1.0);
                    }
                }
                s.row_offsets.push(s.columns.len() as u32);
                s.diagonal.push(4.0 + if j + 1 == ny { 1.0 } else { 0.0 });
                s.rhs.push(((k * 37) % 11) as f64 - 5.0);
                kx.push(i as f64);
                ky.push(j as f64);
            }
        }
        (s, kx, ky)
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

    #[test]
    fn multigrid_cycle_is_symmetric_and_preconditions_a_2d_laplacian() {
        let (s, _, _) = laplacian_2d(90, 45);
        let mut mg = MultigridWorkspace::default();
        mg.setup(&s).unwrap();
        let sizes = mg.level_sizes(&s);
        println!("levels {sizes:?}");
        assert_eq!(sizes[0], 90 * 45);
        assert!(sizes.len() >= 3 && *sizes.last().unwrap() <= multigrid::COARSEST_UNKNOWNS);
        assert!(
            sizes.windows(2).all(|w| w[1] * 3 < w[0]),
            "coarsening {sizes:?}"
        );
        // (B u, v) = (u, B v): the conjugate gradient needs a symmetric preconditioner.
        let n = s.len();
        let u: Vec<f64> = (0..n).map(|i| ((i * 7919) % 101) as f64 - 50.0).collect();
        let v: Vec<f64> = (0..n).map(|i| ((i * 104_729) % 37) as f64 - 18.0).collect();
        let (mut bu, mut bv) = (vec![0.0; n], vec![0.0; n]);
        mg.apply(&s, &u, &mut bu);
        mg.apply(&s, &v, &mut bv);
        let (left, right) = (dot(&bu, &v), dot(&u, &bv));
        assert!(
            (left - right).abs() <= 1e-12 * left.abs().max(right.abs()),
            "{left} vs {right}"
        );
        assert!(dot(&bu, &u) > 0.0);
        let mut iterations = Vec::new();
        for preconditioner in [Preconditioner::Jacobi, Preconditioner::Multigrid] {
            let mut x = vec![0.0; n];
            let stats = conjugate_gradient(
                &s,
                &mut x,
                1e-10,
                10_000,
                preconditioner,
                &mut CgWorkspace::default(),
            )
            .unwrap();
            assert!(residual(&s, &x) <= 1e-10 * dot(&s.rhs, &s.rhs).sqrt() * 1.01);
            println!("{preconditioner:?}: {} iterations", stats.iterations);
            iterations.push(stats.iterations);
        }
        assert!(
            iterations[1] * 5 < iterations[0],
            "multigrid {} vs Jacobi {} iterations",
            iterations[1],
            iterations[0]
        );
    }

    /// The team's result does not depend on its size: the same bits from teams of one, two and
    /// three threads, for every preconditioner.
    #[test]
    fn conjugate_gradient_gives_the_same_bits_on_any_team() {
        let (s, _, _) = laplacian_2d(90, 40);
        assert!(s.len() >= 3 * UNKNOWNS_PER_MEMBER);
        for preconditioner in [
            Preconditioner::Jacobi,
            Preconditioner::BlockIncompleteCholesky,
            Preconditioner::Multigrid,
        ] {
            let solutions: Vec<(Vec<f64>, usize)> = (1..=3)
                .map(|threads| {
                    let pool = rayon::ThreadPoolBuilder::new()
                        .num_threads(threads)
                        .build()
                        .unwrap();
                    let mut x: Vec<f64> = (0..s.len()).map(|i| (i % 5) as f64 * 0.1).collect();
                    let mut work = CgWorkspace::default();
                    let stats = pool
                        .install(|| {
                            conjugate_gradient(&s, &mut x, 1e-10, 5000, preconditioner, &mut work)
                        })
                        .unwrap();
                    (x, stats.iterations)
                })
                .collect();
            println!("{preconditioner:?}: {} iterations", solutions[0].1);
            for (x, iterations) in &solutions[1..] {
                assert_eq!(*iterations, solutions[0].1);
                assert!(
                    x.iter()
                        .zip(&solutions[0].0)
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                    "{preconditioner:?}: a team changed the solution"
                );
            }
        }
    }

    #[test]
    fn multigrid_on_a_tiny_system_is_an_exact_solve() {
        let s = laplacian_1d(40);
        let mut x = vec![0.0; s.len()];
        let stats = conjugate_gradient(
            &s,
            &mut x,
            1e-12,
            100,
            Preconditioner::Multigrid,
            &mut CgWorkspace::default(),
        )
        .unwrap();
        assert!(stats.iterations <= 2, "{} iterations", stats.iterations);
    }

    /// Regression guard: a large matrix that aggregation cannot coarsen (no off-diagonal entry) must
    /// not get a dense n × n factor (it once had one: 200 MB).
    #[test]
    fn multigrid_on_an_uncoupled_matrix_does_not_factor_it_densely() {
        let n = 5000;
        let s = SparseSystem {
            row_offsets: vec![0; n + 1],
            diagonal: (0..n).map(|i| 1.0 + (i % 7) as f64).collect(),
            rhs: (0..n).map(|i| (i as f64 * 0.1).sin()).collect(),
            ..Default::default()
        };
        let mut x = vec![0.0; n];
        let mut work = CgWorkspace::default();
        let stats =
            conjugate_gradient(&s, &mut x, 1e-12, 100, Preconditioner::Multigrid, &mut work)
                .unwrap();
        assert!(stats.iterations <= 2, "{} iterations", stats.iterations);
        assert!(work.multigrid.level_sizes(&s).last().unwrap() > &multigrid::COARSEST_UNKNOWNS);
        let entries = work.multigrid.coarsest_factor_entries();
        assert!(entries > 0 && entries <= 2 * n, "{entries} factor entries");
        assert!(residual(&s, &x) <= 1e-12 * dot(&s.rhs, &s.rhs).sqrt() * 1.01);
    }

    /// A star (one unknown coupled to all others) stalls the aggregation on a coupled level whose
    /// envelope is full: it must be smoothed, not factored.
    #[test]
    fn multigrid_does_not_factor_a_wide_stalled_level() {
        let leaves = 2000;
        let mut s = SparseSystem {
            row_offsets: vec![0],
            ..Default::default()
        };
        s.columns.extend(1..=leaves as u32);
        s.values.extend(std::iter::repeat_n(-1.0, leaves));
        s.row_offsets.push(leaves as u32);
        s.diagonal.push(leaves as f64 + 1.0);
        s.rhs.push(1.0);
        for i in 1..=leaves {
            s.columns.push(0);
            s.values.push(-1.0);
            s.row_offsets.push(s.columns.len() as u32);
            s.diagonal.push(2.0);
            s.rhs.push((i as f64 * 0.3).cos());
        }
        let mut x = vec![0.0; s.len()];
        let mut work = CgWorkspace::default();
        let stats =
            conjugate_gradient(&s, &mut x, 1e-10, 200, Preconditioner::Multigrid, &mut work)
                .unwrap();
        println!(
            "levels {:?}, {} iterations",
            work.multigrid.level_sizes(&s),
            stats.iterations
        );
        assert!(work.multigrid.level_sizes(&s).last().unwrap() > &multigrid::COARSEST_UNKNOWNS);
        assert_eq!(work.multigrid.coarsest_factor_entries(), 0);
        assert!(residual(&s, &x) <= 1e-10 * dot(&s.rhs, &s.rhs).sqrt() * 1.01);
    }

    #[test]
    fn multigrid_on_an_indefinite_matrix_falls_back_and_reports_it() {
        let mut s = laplacian_1d(30);
        s.diagonal[4] = -3.0;
        let mut x = vec![0.0; s.len()];
        let err = conjugate_gradient(
            &s,
            &mut x,
            1e-10,
            1000,
            Preconditioner::Multigrid,
            &mut CgWorkspace::default(),
        )
        .unwrap_err();
        // The iteration's own check, not the multigrid setup's, reports it.
        assert!(matches!(err, LinearError::Indefinite(_)), "{err:?}");
        assert!(err.to_string().contains("pᵀAp"), "{err}");
    }

    #[test]
    fn cg_reports_non_convergence() {
        let s = laplacian_1d(500);
        let mut x = vec![0.0; s.len()];
        let err = conjugate_gradient(
            &s,
            &mut x,
            1e-14,
            3,
            Preconditioner::Jacobi,
            &mut CgWorkspace::default(),
        )
        .unwrap_err();
        assert!(
            matches!(err, LinearError::NotConverged { iterations: 3, reached, .. } if reached > 1e-14),
            "{err:?}"
        );
        assert!(err.to_string().contains("did not reach"), "{err}");
    }
}
