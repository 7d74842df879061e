//! Tiny dense linear algebra on row-major `n × n` matrices stored in `Vec<f64>`.
//!
//! The LQR tasks have n ≤ a handful, so a dependency on a linear-algebra crate would buy
//! nothing; these few routines are all the Riccati solver needs.

/// `n × n` identity.
pub(crate) fn identity(n: usize) -> Vec<f64> {
    let mut m = vec![0.0; n * n];
    for i in 0..n {
        m[i * n + i] = 1.0;
    }
    m
}

/// Diagonal matrix with `d` on the diagonal.
pub(crate) fn diag(d: &[f64]) -> Vec<f64> {
    let n = d.len();
    let mut m = vec![0.0; n * n];
    for (i, &v) in d.iter().enumerate() {
        m[i * n + i] = v;
    }
    m
}

/// `a · b`.
pub(crate) fn matmul(a: &[f64], b: &[f64], n: usize) -> Vec<f64> {
    let mut c = vec![0.0; n * n];
    for i in 0..n {
        for k in 0..n {
            let aik = a[i * n + k];
            if aik == 0.0 {
                continue;
            }
            for j in 0..n {
                c[i * n + j] += aik * b[k * n + j];
            }
        }
    }
    c
}

/// `aᵀ`.
pub(crate) fn transpose(a: &[f64], n: usize) -> Vec<f64> {
    let mut t = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            t[j * n + i] = a[i * n + j];
        }
    }
    t
}

/// `a + s · b`.
pub(crate) fn add_scaled(a: &[f64], s: f64, b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x + s * y).collect()
}

/// `out = a · x`.
pub(crate) fn mat_vec_into(a: &[f64], x: &[f64], out: &mut [f64]) {
    let n = x.len();
    for (i, o) in out.iter_mut().enumerate() {
        *o = a[i * n..(i + 1) * n]
            .iter()
            .zip(x)
            .map(|(m, v)| m * v)
            .sum();
    }
}

/// `xᵀ a x`.
pub(crate) fn quad_form(a: &[f64], x: &[f64]) -> f64 {
    let n = x.len();
    let mut s = 0.0;
    for i in 0..n {
        let row: f64 = a[i * n..(i + 1) * n]
            .iter()
            .zip(x)
            .map(|(m, v)| m * v)
            .sum();
        s += x[i] * row;
    }
    s
}

/// Replaces `a` by `(a + aᵀ)/2`: Riccati iterates drift from symmetry by round-off, and
/// the Cholesky solve below relies on symmetry.
pub(crate) fn symmetrize(a: &mut [f64], n: usize) {
    for i in 0..n {
        for j in (i + 1)..n {
            let m = 0.5 * (a[i * n + j] + a[j * n + i]);
            a[i * n + j] = m;
            a[j * n + i] = m;
        }
    }
}

/// Solves `s · x = b` for `x` (`b` is `n × n`), `s` symmetric positive definite, by
/// Cholesky. `None` if `s` is not positive definite.
pub(crate) fn spd_solve(s: &[f64], b: &[f64], n: usize) -> Option<Vec<f64>> {
    // Cholesky factor L (lower), s = L Lᵀ.
    let mut l = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..=i {
            let mut sum = s[i * n + j];
            for k in 0..j {
                sum -= l[i * n + k] * l[j * n + k];
            }
            if i == j {
                if sum <= 0.0 || !sum.is_finite() {
                    return None;
                }
                l[i * n + i] = sum.sqrt();
            } else {
                l[i * n + j] = sum / l[j * n + j];
            }
        }
    }
    let mut x = b.to_vec();
    for col in 0..n {
        // Forward: L y = b.
        for i in 0..n {
            let mut v = x[i * n + col];
            for k in 0..i {
                v -= l[i * n + k] * x[k * n + col];
            }
            x[i * n + col] = v / l[i * n + i];
        }
        // Backward: Lᵀ x = y.
        for i in (0..n).rev() {
            let mut v = x[i * n + col];
            for k in (i + 1)..n {
                v -= l[k * n + i] * x[k * n + col];
            }
            x[i * n + col] = v / l[i * n + i];
        }
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spd_solve_inverts() {
        let s = vec![4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0];
        let x = spd_solve(&s, &identity(3), 3).unwrap();
        let p = matmul(&s, &x, 3);
        for (a, b) in p.iter().zip(identity(3)) {
            assert!((a - b).abs() < 1e-12);
        }
        assert!(spd_solve(&[1.0, 2.0, 2.0, 1.0], &identity(2), 2).is_none());
    }

    #[test]
    fn quad_form_and_transpose() {
        let a = vec![1.0, 2.0, 3.0, 4.0];
        assert_eq!(transpose(&a, 2), vec![1.0, 3.0, 2.0, 4.0]);
        assert_eq!(quad_form(&a, &[1.0, 1.0]), 10.0);
        let mut out = [0.0; 2];
        mat_vec_into(&a, &[1.0, -1.0], &mut out);
        assert_eq!(out, [-1.0, -1.0]);
        assert_eq!(diag(&[2.0, 3.0]), vec![2.0, 0.0, 0.0, 3.0]);
        assert_eq!(add_scaled(&a, 2.0, &a), vec![3.0, 6.0, 9.0, 12.0]);
    }
}
