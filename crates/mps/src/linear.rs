//! Sparse symmetric positive definite systems and their solvers: a Jacobi-preconditioned conjugate
//! gradient (parallel, deterministic) and a sparse Cholesky factorisation from faer.

use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{MatMut, Side};
use rayon::prelude::*;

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

    #[inline(always)]
    fn row_product(&self, row: usize, x: &[f64]) -> f64 {
        let range = self.row_offsets[row] as usize..self.row_offsets[row + 1] as usize;
        let mut sum = self.diagonal[row] * x[row];
        for (&c, &v) in self.columns[range.clone()].iter().zip(&self.values[range]) {
            sum += v * x[c as usize];
        }
        sum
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
    let partial: Vec<f64> = a
        .par_chunks(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .map(|(x, y)| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>())
        .collect();
    partial.iter().sum()
}

/// Scratch vectors of the conjugate gradient, kept between steps to avoid allocation.
#[derive(Debug, Clone, Default)]
pub struct CgWorkspace {
    residual: Vec<f64>,
    direction: Vec<f64>,
    product: Vec<f64>,
    inverse_diagonal: Vec<f64>,
}

/// Outcome of an iterative solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveStats {
    /// Iterations taken (0 for a direct solve).
    pub iterations: usize,
    /// Final relative residual ‖b − Ax‖ / ‖b‖.
    pub relative_residual: f64,
}

/// Jacobi-preconditioned conjugate gradient; `x` holds the initial guess (warm start) on entry and the
/// solution on return. Stops when ‖b − Ax‖ ≤ `tolerance` ‖b‖. Errors after `max_iterations`.
pub fn conjugate_gradient(
    system: &SparseSystem,
    x: &mut [f64],
    tolerance: f64,
    max_iterations: usize,
    work: &mut CgWorkspace,
) -> Result<SolveStats, String> {
    let n = system.len();
    let b = &system.rhs;
    let norm_b = dot(b, b).sqrt();
    if n == 0 || norm_b == 0.0 {
        x.fill(0.0);
        return Ok(SolveStats {
            iterations: 0,
            relative_residual: 0.0,
        });
    }
    for v in [
        &mut work.residual,
        &mut work.direction,
        &mut work.product,
        &mut work.inverse_diagonal,
    ] {
        v.clear();
        v.resize(n, 0.0);
    }
    work.inverse_diagonal
        .par_iter_mut()
        .zip(&system.diagonal)
        .for_each(|(m, d)| *m = 1.0 / d);
    system.multiply(x, &mut work.product);
    // r = b − A x, p = M⁻¹ r, rz = r·p.
    let rz_parts: Vec<f64> = work
        .residual
        .par_chunks_mut(CHUNK)
        .zip(work.direction.par_chunks_mut(CHUNK))
        .enumerate()
        .map(|(c, (r, p))| {
            let start = c * CHUNK;
            let mut rz = 0.0;
            for k in 0..r.len() {
                let i = start + k;
                r[k] = b[i] - work.product[i];
                p[k] = work.inverse_diagonal[i] * r[k];
                rz += r[k] * p[k];
            }
            rz
        })
        .collect();
    let mut rz: f64 = rz_parts.iter().sum();
    let threshold = tolerance * norm_b;
    let mut residual_norm = dot(&work.residual, &work.residual).sqrt();
    let mut iterations = 0;
    while residual_norm > threshold {
        if iterations == max_iterations {
            return Err(format!(
                "conjugate gradient did not reach relative residual {tolerance:e} in {max_iterations} \
                 iterations (reached {:e})",
                residual_norm / norm_b
            ));
        }
        iterations += 1;
        // q = A p and pᵀq in one pass.
        let direction = &work.direction;
        let pq_parts: Vec<f64> = work
            .product
            .par_chunks_mut(CHUNK)
            .enumerate()
            .map(|(c, out)| {
                let start = c * CHUNK;
                let mut pq = 0.0;
                for (k, value) in out.iter_mut().enumerate() {
                    *value = system.row_product(start + k, direction);
                    pq += *value * direction[start + k];
                }
                pq
            })
            .collect();
        let pq: f64 = pq_parts.iter().sum();
        if pq <= 0.0 || !pq.is_finite() {
            return Err(format!("matrix is not positive definite (pᵀAp = {pq:e})"));
        }
        let alpha = rz / pq;
        // x += α p; r −= α q; then the preconditioned residual's dot products, fused.
        let parts: Vec<(f64, f64)> = x
            .par_chunks_mut(CHUNK)
            .zip(work.residual.par_chunks_mut(CHUNK))
            .enumerate()
            .map(|(c, (xs, r))| {
                let start = c * CHUNK;
                let (mut rz_new, mut rr) = (0.0, 0.0);
                for k in 0..r.len() {
                    let i = start + k;
                    xs[k] += alpha * work.direction[i];
                    r[k] -= alpha * work.product[i];
                    rz_new += r[k] * r[k] * work.inverse_diagonal[i];
                    rr += r[k] * r[k];
                }
                (rz_new, rr)
            })
            .collect();
        let (rz_new, rr) = parts
            .iter()
            .fold((0.0, 0.0), |(a, b), (c, d)| (a + c, b + d));
        residual_norm = rr.sqrt();
        let beta = rz_new / rz;
        rz = rz_new;
        let residual = &work.residual;
        let inverse_diagonal = &work.inverse_diagonal;
        work.direction
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, p)| {
                let start = c * CHUNK;
                for (k, pk) in p.iter_mut().enumerate() {
                    let i = start + k;
                    *pk = inverse_diagonal[i] * residual[i] + beta * *pk;
                }
            });
    }
    Ok(SolveStats {
        iterations,
        relative_residual: residual_norm / norm_b,
    })
}

/// Direct solve by sparse Cholesky (faer: AMD ordering, supernodal or simplicial by its heuristics).
/// The pattern changes every MPS step, so the symbolic factorisation is redone each call.
pub fn cholesky(system: &SparseSystem, x: &mut [f64]) -> Result<SolveStats, String> {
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
    let factor_symbolic = SymbolicLlt::try_new(symbolic, Side::Lower)
        .map_err(|e| format!("symbolic Cholesky: {e:?}"))?;
    let factor = Llt::try_new_with_symbolic(factor_symbolic, matrix, Side::Lower)
        .map_err(|e| format!("numeric Cholesky: {e:?}"))?;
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
        let mut x_cg = vec![0.0; s.len()];
        let stats =
            conjugate_gradient(&s, &mut x_cg, 1e-12, 10_000, &mut CgWorkspace::default()).unwrap();
        assert!(stats.iterations > 0 && stats.relative_residual <= 1e-12);
        let mut x_ch = vec![0.0; s.len()];
        cholesky(&s, &mut x_ch).unwrap();
        let norm_b = dot(&s.rhs, &s.rhs).sqrt();
        assert!(residual(&s, &x_ch) < 1e-10 * norm_b);
        let max_diff = x_cg
            .iter()
            .zip(&x_ch)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(max_diff < 1e-9, "max difference {max_diff:e}");
    }

    #[test]
    fn cg_reports_non_convergence() {
        let s = laplacian_1d(500);
        let mut x = vec![0.0; s.len()];
        let err =
            conjugate_gradient(&s, &mut x, 1e-14, 3, &mut CgWorkspace::default()).unwrap_err();
        assert!(err.contains("did not reach"), "{err}");
    }
}
