//! 6 × 6 symmetric positive definite kernels for the pose information matrices the
//! classification inverts hundreds of thousands of times per solve (`gain`): a Cholesky
//! factor by hand, with the reciprocals of its diagonal kept so that no entry is divided.
//! nalgebra's LU inverse does twice the arithmetic for a matrix known to be symmetric,
//! and its Cholesky solves divide at every entry.

use nalgebra::Matrix6;

/// The inverse of the lower Cholesky factor L of a symmetric positive definite `m`
/// (m = L Lᵀ), lower triangular; None when a pivot is not positive.
pub(super) fn inverse_factor(m: &Matrix6<f64>) -> Option<Matrix6<f64>> {
    // Plain arrays, rows of L, and loops of fixed length whose triangular bounds are
    // conditions inside: the compiler unrolls them all and the conditions fold away.
    let mut l = [[0.0f64; 6]; 6];
    let mut inv_diag = [0.0f64; 6];
    for j in 0..6 {
        let d = m[(j, j)] - dot_below(&l[j], &l[j], j);
        // Not positive, or not finite: the matrix is not one this factor holds.
        if !d.is_finite() || d <= 0.0 {
            return None;
        }
        inv_diag[j] = 1.0 / d.sqrt();
        for i in 0..6 {
            if i > j {
                let v = m[(i, j)] - dot_below(&l[i], &l[j], j);
                l[i][j] = v * inv_diag[j];
            }
        }
    }
    // Forward substitution for L X = I, row by row: X's row i from rows 0..i.
    let mut x = [[0.0f64; 6]; 6];
    for i in 0..6 {
        let mut row = [0.0f64; 6];
        for k in 0..6 {
            if k < i {
                let lik = l[i][k];
                for c in 0..6 {
                    if c < i {
                        row[c] -= lik * x[k][c];
                    }
                }
            }
        }
        row[i] = 1.0;
        for (c, r) in row.iter_mut().enumerate() {
            if c <= i {
                *r *= inv_diag[i];
            }
        }
        x[i] = row;
    }
    Some(Matrix6::from_fn(|i, j| x[i][j]))
}

/// Σ_{k<n} a_k b_k, summed from −0 in order as `Iterator::sum` does.
#[inline(always)]
fn dot_below(a: &[f64; 6], b: &[f64; 6], n: usize) -> f64 {
    let mut s = -0.0;
    for k in 0..6 {
        if k < n {
            s += a[k] * b[k];
        }
    }
    s
}

/// m⁻¹ for a symmetric positive definite m, as L⁻ᵀ L⁻¹; None when it is not one.
pub(super) fn inverse(m: &Matrix6<f64>) -> Option<Matrix6<f64>> {
    let li = inverse_factor(m)?;
    Some(li.tr_mul(&li))
}

/// c m⁻¹ cᵀ for a symmetric positive definite m, as WᵀW with W = L⁻¹ cᵀ; None when m is
/// not one.
pub(super) fn sandwich_inverse(c: &Matrix6<f64>, m: &Matrix6<f64>) -> Option<Matrix6<f64>> {
    let w = inverse_factor(m)? * c.transpose();
    Some(w.tr_mul(&w))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spd() -> Matrix6<f64> {
        let b = Matrix6::from_fn(|i, j| ((i * 7 + j * 3) % 5) as f64 * 0.1 - 0.2);
        b * b.transpose() + Matrix6::identity() * 0.05
    }

    #[test]
    fn inverse_matches_lu() {
        let m = spd();
        let lu = m.try_inverse().unwrap();
        let ours = inverse(&m).unwrap();
        assert!((ours - lu).norm() < 1e-9 * lu.norm(), "{ours} vs {lu}");
        assert!((ours * m - Matrix6::identity()).norm() < 1e-9);
    }

    #[test]
    fn sandwich_matches_the_product() {
        let m = spd();
        let c = Matrix6::from_fn(|i, j| (i as f64 - 2.0 * j as f64).sin());
        let direct = c * m.try_inverse().unwrap() * c.transpose();
        let ours = sandwich_inverse(&c, &m).unwrap();
        assert!((ours - direct).norm() < 1e-9 * direct.norm());
    }

    #[test]
    fn indefinite_and_non_finite_matrices_are_refused() {
        let mut m = spd();
        m[(3, 3)] = -1.0;
        assert!(inverse(&m).is_none());
        let mut m = spd();
        m[(0, 0)] = f64::NAN;
        assert!(inverse(&m).is_none());
        assert!(inverse(&Matrix6::zeros()).is_none());
    }
}
