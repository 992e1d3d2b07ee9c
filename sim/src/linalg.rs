//! Small dense linear algebra without heap allocation: in-place Cholesky factorisation
//! and triangular solves on preallocated `nalgebra` matrices.

use nalgebra::{DMatrix, Dim, Matrix, RawStorageMut, U1};

/// The matrix handed to [`cholesky_in_place`] is not symmetric positive definite.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("matrix is not positive definite: pivot {pivot} is {value:e}")]
pub struct NotPositiveDefinite {
    /// Index of the failing pivot.
    pub pivot: usize,
    /// The pivot's value (≤ 0 or NaN).
    pub value: f64,
}

/// Factor the symmetric positive-definite top-left `n × n` block of `a` (lower triangle
/// read) as `L Lᵀ`, writing `L` into the lower triangle of `l`.
pub fn cholesky_in_place(a: &DMatrix<f64>, l: &mut DMatrix<f64>, n: usize) -> Result<(), NotPositiveDefinite> {
    for j in 0..n {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if d.is_nan() || d <= 0.0 {
            return Err(NotPositiveDefinite { pivot: j, value: d });
        }
        let djj = d.sqrt();
        l[(j, j)] = djj;
        for i in (j + 1)..n {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / djj;
        }
        for i in 0..j {
            l[(i, j)] = 0.0;
        }
    }
    Ok(())
}

/// Solve `L Lᵀ x = b` in place for one column vector `b` (first `n` entries).
pub fn cholesky_solve_in_place<R: Dim, S: RawStorageMut<f64, R, U1>>(
    l: &DMatrix<f64>,
    n: usize,
    b: &mut Matrix<f64, R, U1, S>,
) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[(i, k)] * b[k];
        }
        b[i] = s / l[(i, i)];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in (i + 1)..n {
            s -= l[(k, i)] * b[k];
        }
        b[i] = s / l[(i, i)];
    }
}

/// Solve `L Lᵀ X = B` in place for every column of `b`.
pub fn cholesky_solve_columns(l: &DMatrix<f64>, n: usize, b: &mut DMatrix<f64>) {
    for c in 0..b.ncols() {
        let mut col = b.column_mut(c);
        cholesky_solve_in_place(l, n, &mut col);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;

    #[test]
    fn solves_spd_system() {
        let a = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0]);
        let mut l = DMatrix::zeros(3, 3);
        cholesky_in_place(&a, &mut l, 3).unwrap();
        assert!((&l * l.transpose() - &a).norm() < 1e-14);
        let mut b = DVector::from_vec(vec![1.0, -2.0, 0.5]);
        let rhs = b.clone();
        cholesky_solve_in_place(&l, 3, &mut b);
        assert!((&a * &b - rhs).norm() < 1e-14);
    }

    #[test]
    fn rejects_indefinite() {
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        let mut l = DMatrix::zeros(2, 2);
        let e = cholesky_in_place(&a, &mut l, 2).unwrap_err();
        assert_eq!(e.pivot, 1);
    }
}
