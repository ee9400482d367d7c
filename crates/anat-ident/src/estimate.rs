//! Least squares for the base parameters: stacking, OLS, WLS, standard
//! deviations and the excitation check.

use crate::base::{push_rows, BaseParams};
use crate::error::{IdentError, Result};
use crate::process::Processed;
use anat_core::regressor::param_count;
use anat_core::{regressor, Data, Model, Regressor};
use nalgebra::{DMatrix, DVector, SVector};

/// Condition number above which [`estimate`] refuses to fit: the
/// column-normalised base regressor must have `σ_max / σ_min` at most this.
pub const DEFAULT_CONDITION_LIMIT: f64 = 1e4;

/// The stacked full regressor `W` (rows: sample-major, joint-minor) and torques
/// `y` of processed samples.
pub fn stack<const N: usize>(
    model: &Model<N>,
    samples: &Processed,
    v_eps: f64,
) -> Result<(DMatrix<f64>, DVector<f64>)> {
    for (what, m) in [
        ("q", &samples.q),
        ("qd", &samples.qd),
        ("qdd", &samples.qdd),
        ("tau", &samples.tau),
    ] {
        if m.ncols() != N || m.nrows() != samples.len() {
            return Err(IdentError::Shape {
                what,
                got: m.ncols(),
                expected: N,
                unit: "columns",
            });
        }
    }
    let rows = samples.len();
    let mut w = DMatrix::zeros(rows * N, param_count(N));
    let mut y = DVector::zeros(rows * N);
    let mut d = Data::new(model);
    let mut reg = Regressor::<N>::new();
    for r in 0..rows {
        let q = SVector::<f64, N>::from_fn(|j, _| samples.q[(r, j)]);
        let v = SVector::<f64, N>::from_fn(|j, _| samples.qd[(r, j)]);
        let a = SVector::<f64, N>::from_fn(|j, _| samples.qdd[(r, j)]);
        for (signal, x) in [("q", &q), ("qd", &v), ("qdd", &a)] {
            if let Some(j) = x.iter().position(|x| !x.is_finite()) {
                return Err(IdentError::NonFinite {
                    signal: if signal == "q" { "q" } else { "q (derivative)" },
                    row: r + 1,
                    joint: j + 1,
                    value: x[j],
                });
            }
        }
        regressor(model, &mut d, &mut reg, &q, &v, &a, v_eps);
        push_rows(&reg, &mut w, r * N);
        for j in 0..N {
            let t = samples.tau[(r, j)];
            if !t.is_finite() {
                return Err(IdentError::NonFinite {
                    signal: "tau",
                    row: r + 1,
                    joint: j + 1,
                    value: t,
                });
            }
            y[r * N + j] = t;
        }
    }
    Ok((w, y))
}

/// Parallel filtering (Gautier): the stacked regressor and torques of
/// full-rate `samples`, every column of `W` and `y` low-passed forward-backward
/// by `filter` (periodically when the samples are one averaged period), then
/// every `decimate`-th sample kept. Filtering `Y` and `τ` alike keeps
/// `y = W π` exact whatever the filter does to the non-linear terms — the
/// Coulomb sign above all. Without `periodic`, the filter's settling length is
/// dropped at both ends.
pub fn stack_filtered<const N: usize>(
    model: &Model<N>,
    samples: &Processed,
    v_eps: f64,
    filter: &crate::process::Butterworth,
    settle: usize,
    periodic: bool,
    decimate: usize,
) -> Result<(DMatrix<f64>, DVector<f64>)> {
    if decimate == 0 {
        return Err(IdentError::Config {
            what: "decimate",
            value: 0.0,
            expected: ">= 1",
        });
    }
    let (w, y) = stack(model, samples, v_eps)?;
    let rows = samples.len();
    let (start, end) = if periodic {
        (0, rows)
    } else {
        (settle.min(rows), rows.saturating_sub(settle))
    };
    if end <= start {
        return Err(IdentError::Shape {
            what: "samples",
            got: rows,
            expected: 2 * settle + 1,
            unit: "rows (more than twice the parallel filter's settling length)",
        });
    }
    let keep: Vec<usize> = (start..end).step_by(decimate).collect();
    let mut wf = DMatrix::zeros(keep.len() * N, w.ncols());
    let mut yf = DVector::zeros(keep.len() * N);
    let run = |x: Vec<f64>| {
        if periodic {
            filter.filtfilt_periodic(&x)
        } else {
            filter.filtfilt(&x, settle)
        }
    };
    for j in 0..N {
        for c in 0..w.ncols() {
            let x: Vec<f64> = (0..rows).map(|r| w[(r * N + j, c)]).collect();
            if x.iter().all(|v| *v == 0.0) {
                continue;
            }
            let f = run(x);
            for (k, &r) in keep.iter().enumerate() {
                wf[(k * N + j, c)] = f[r];
            }
        }
        let f = run((0..rows).map(|r| y[r * N + j]).collect());
        for (k, &r) in keep.iter().enumerate() {
            yf[k * N + j] = f[r];
        }
    }
    Ok((wf, yf))
}

/// Condition number of `w` with its columns scaled to unit norm (the
/// parameters' units do not matter), and the right singular vectors.
pub fn scaled_condition(w: &DMatrix<f64>) -> (f64, DMatrix<f64>, DVector<f64>) {
    let mut ws = w.clone();
    for mut c in ws.column_iter_mut() {
        let n = c.norm();
        if n > 0.0 {
            c /= n;
        }
    }
    let svd = ws.svd(false, true);
    let s = svd.singular_values.clone();
    let vt = svd.v_t.unwrap_or_else(|| DMatrix::zeros(0, 0));
    let max = s.max();
    let min = s.min();
    let cond = if min > 0.0 { max / min } else { f64::INFINITY };
    (cond, vt, s)
}

/// A base-parameter estimate.
#[derive(Clone, Debug, PartialEq)]
pub struct Estimate {
    /// Base parameter names (as [`BaseParams::names`]).
    pub names: Vec<String>,
    /// Estimated base parameters `β̂`.
    pub beta: DVector<f64>,
    /// Standard deviations of `β̂` (from the residual variance).
    pub std: DVector<f64>,
    /// Relative standard deviations `100 σ / |β̂|` \[%\].
    pub rel_std_percent: DVector<f64>,
    /// Residual RMS per joint \[N·m or N\].
    pub residual_rms: Vec<f64>,
    /// Torque noise level per joint used as weight (WLS) \[N·m or N\].
    pub sigma_joint: Vec<f64>,
    /// Condition number of the column-normalised base regressor.
    pub condition: f64,
    /// Weighted least squares (otherwise ordinary).
    pub weighted: bool,
}

/// Refuse badly excited data: rank-deficient or `cond > limit` base regressor
/// → [`IdentError::PoorExcitation`] naming the base parameters that dominate
/// the weak directions.
pub fn check_excitation(wb: &DMatrix<f64>, base: &BaseParams, limit: f64) -> Result<f64> {
    if wb.nrows() < wb.ncols() {
        return Err(IdentError::PoorExcitation {
            condition: f64::INFINITY,
            threshold: limit,
            unidentifiable: base.names.clone(),
        });
    }
    let (cond, vt, s) = scaled_condition(wb);
    if cond <= limit {
        return Ok(cond);
    }
    let max = s.max();
    let mut names: Vec<String> = Vec::new();
    for (k, sv) in s.iter().enumerate() {
        // Directions weaker than the limit allows (at least the weakest one).
        if *sv * limit >= max && *sv != s.min() {
            continue;
        }
        let row = vt.row(k);
        let big = row.iter().map(|x| x.abs()).fold(0.0, f64::max);
        for (c, x) in row.iter().enumerate() {
            if x.abs() >= 0.3 * big && !names.contains(&base.names[c]) {
                names.push(base.names[c].clone());
            }
        }
    }
    Err(IdentError::PoorExcitation {
        condition: cond,
        threshold: limit,
        unidentifiable: names,
    })
}

/// Ordinary (`weighted = false`) or weighted least squares of `y = W_b β`,
/// rows sample-major with `dof` joints per sample. WLS weighs each joint's
/// rows by `1 / σ_j`, with `σ_j` the RMS of that joint's OLS residuals.
pub fn estimate(
    wb: &DMatrix<f64>,
    y: &DVector<f64>,
    base: &BaseParams,
    condition_limit: f64,
    weighted: bool,
) -> Result<Estimate> {
    let dof = base.dof;
    if wb.nrows() != y.len() || wb.ncols() != base.len() || !y.len().is_multiple_of(dof) {
        return Err(IdentError::Shape {
            what: "base regressor",
            got: wb.ncols(),
            expected: base.len(),
            unit: "columns",
        });
    }
    let condition = check_excitation(wb, base, condition_limit)?;
    let (beta, resid) = lstsq(wb, y)?;
    let rows = y.len() / dof;
    let rms = |r: &DVector<f64>| -> Vec<f64> {
        (0..dof)
            .map(|j| ((0..rows).map(|k| r[k * dof + j].powi(2)).sum::<f64>() / rows as f64).sqrt())
            .collect()
    };
    let ols_rms = rms(&resid);
    let (beta, resid, sigma_joint, wscaled, yscaled) = if weighted {
        // A joint with an exactly zero residual (noise-free) keeps a tiny floor.
        let floor = ols_rms.iter().cloned().fold(0.0, f64::max) * 1e-9 + f64::MIN_POSITIVE;
        let sig: Vec<f64> = ols_rms.iter().map(|s| s.max(floor)).collect();
        let mut ww = wb.clone();
        let mut yw = y.clone();
        for k in 0..rows {
            for j in 0..dof {
                let r = k * dof + j;
                ww.row_mut(r).scale_mut(1.0 / sig[j]);
                yw[r] /= sig[j];
            }
        }
        let (b, _) = lstsq(&ww, &yw)?;
        let r = y - wb * &b;
        (b, r, sig, ww, yw)
    } else {
        (beta, resid, ols_rms.clone(), wb.clone(), y.clone())
    };
    // Covariance σ² (WᵀW)⁻¹ of the (weighted) problem.
    let p = wb.ncols();
    let dofree = (y.len() as f64 - p as f64).max(1.0);
    let rw = &yscaled - &wscaled * &beta;
    let s2 = rw.norm_squared() / dofree;
    let wtw = wscaled.transpose() * &wscaled;
    let inv = wtw
        .clone()
        .cholesky()
        .map(|c| c.inverse())
        .or_else(|| wtw.clone().pseudo_inverse(1e-300).ok())
        .ok_or(IdentError::PoorExcitation {
            condition: f64::INFINITY,
            threshold: condition_limit,
            unidentifiable: base.names.clone(),
        })?;
    let std = DVector::from_fn(p, |k, _| (s2 * inv[(k, k)]).max(0.0).sqrt());
    let rel = DVector::from_fn(p, |k, _| {
        100.0 * std[k] / beta[k].abs().max(f64::MIN_POSITIVE)
    });
    Ok(Estimate {
        names: base.names.clone(),
        beta,
        std,
        rel_std_percent: rel,
        residual_rms: rms(&resid),
        sigma_joint,
        condition,
        weighted,
    })
}

/// Least squares by SVD; returns the solution and the residual.
fn lstsq(w: &DMatrix<f64>, y: &DVector<f64>) -> Result<(DVector<f64>, DVector<f64>)> {
    let svd = w.clone().svd(true, true);
    let tol = svd.singular_values.max() * 1e-13;
    let beta = svd.solve(y, tol).map_err(|e| IdentError::Physical {
        reason: format!("least squares: {e}"),
    })?;
    let r = y - w * &beta;
    Ok((beta, r))
}
