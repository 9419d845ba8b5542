//! In-place dense Cholesky for the small normal equations of the IK (no allocation).

/// Solves `a x = b` for symmetric positive definite `a` (n×n, row-major), overwriting
/// `a` with its Cholesky factor and `b` with `x`. Returns false if `a` is not positive
/// definite.
pub fn cholesky_solve(a: &mut [f64], b: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if !(d > 0.0) {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i * n + k] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= a[k * n + i] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    true
}

#[cfg(test)]
mod tests {
    #[test]
    fn solves_spd_system() {
        let mut a = vec![4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 2.0];
        let a0 = a.clone();
        let mut b = vec![1.0, 2.0, 3.0];
        assert!(super::cholesky_solve(&mut a, &mut b, 3));
        for i in 0..3 {
            let r: f64 = (0..3).map(|k| a0[i * 3 + k] * b[k]).sum();
            assert!((r - [1.0, 2.0, 3.0][i]).abs() < 1e-12);
        }
        let mut bad = vec![1.0, 2.0, 2.0, 1.0];
        assert!(!super::cholesky_solve(&mut bad, &mut [1.0, 1.0], 2));
    }
}
