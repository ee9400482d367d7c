//! Householder QR with column pivoting (rank-revealing), on dense matrices.

use nalgebra::DMatrix;

/// `A P = Q R` of an m × n matrix: `r` (m × n upper trapezoidal, `|R_kk|`
/// non-increasing when pivoting) and the column order `perm` (`perm[k]` is
/// the original column at position k).
pub(crate) struct PivotedQr {
    pub r: DMatrix<f64>,
    pub perm: Vec<usize>,
}

/// Householder QR; with `pivot`, the column of largest remaining norm is
/// brought forward at each step (Businger–Golub).
pub(crate) fn qr(a: &DMatrix<f64>, pivot: bool) -> PivotedQr {
    let (m, n) = a.shape();
    let mut r = a.clone();
    let mut perm: Vec<usize> = (0..n).collect();
    let steps = m.min(n);
    for k in 0..steps {
        if pivot {
            let (mut best, mut best_norm) = (k, -1.0);
            for j in k..n {
                let s = r.view((k, j), (m - k, 1)).norm_squared();
                if s > best_norm {
                    best = j;
                    best_norm = s;
                }
            }
            if best != k {
                r.swap_columns(k, best);
                perm.swap(k, best);
            }
        }
        let x = r.view((k, k), (m - k, 1)).clone_owned();
        let alpha = x.norm();
        if alpha == 0.0 {
            continue;
        }
        let sign = if x[0] >= 0.0 { 1.0 } else { -1.0 };
        let mut v = x;
        v[0] += sign * alpha;
        let vn = v.norm_squared();
        if vn == 0.0 {
            continue;
        }
        // R ← (I − 2 v vᵀ / vᵀv) R on rows k.., columns k..
        for j in k..n {
            let d = 2.0 * v.dot(&r.view((k, j), (m - k, 1))) / vn;
            for i in 0..m - k {
                r[(k + i, j)] -= d * v[i];
            }
        }
        for i in k + 1..m {
            r[(i, k)] = 0.0;
        }
    }
    PivotedQr { r, perm }
}
