//! Small systems the solvers' tests share.

use super::SparseSystem;

/// 1D Laplacian with a small shift: tridiagonal, SPD.
pub(super) fn laplacian_1d(n: usize) -> SparseSystem {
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

pub(super) fn residual(s: &SparseSystem, x: &[f64]) -> f64 {
    let mut ax = vec![0.0; s.len()];
    s.multiply(x, &mut ax);
    ax.iter()
        .zip(&s.rhs)
        .map(|(a, b)| (a - b).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Largest |a_i − b_i|.
pub(super) fn max_difference(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

/// A 2D five-point Laplacian on an nx × ny grid, numbered row by row, with a Dirichlet shift.
pub(super) fn laplacian_2d(nx: usize, ny: usize) -> (SparseSystem, Vec<f64>, Vec<f64>) {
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
