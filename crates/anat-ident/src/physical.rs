//! A physically consistent full parameter set reproducing the estimated base
//! parameters: log-Cholesky parametrisation of each body's pseudo-inertia
//! (Rucker & Wensing 2022) — `J = U Uᵀ`, U upper triangular with positive
//! (exponential) diagonal, so every mass is positive and every pseudo-inertia
//! positive definite (the triangle inequality holds) — and logarithms of the
//! drive parameters, fitted by Levenberg–Marquardt with the nominal model as
//! prior for what the data do not determine.

use crate::base::BaseParams;
use crate::error::{IdentError, Result};
use crate::estimate::Estimate;
use anat_core::regressor::{param_count, pseudo_inertia, Params, BODY_PARAMS, JOINT_PARAMS};
use anat_core::Model;
use nalgebra::{DMatrix, DVector, Matrix4, SVector};

/// Settings of [`physical_fit`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhysicalConfig {
    /// Weight of the prior `‖θ − θ_nominal‖²` against the base-parameter misfit
    /// (in standard deviations).
    pub prior_weight: f64,
    /// Floor of a base parameter's standard deviation, relative to its value
    /// (noise-free data would otherwise give infinite weights).
    pub rel_std_floor: f64,
    /// Levenberg–Marquardt iterations.
    pub iterations: usize,
    /// Drive parameters (viscous, Coulomb, armature) below this are treated as
    /// this value in the nominal prior (their logarithm must exist).
    pub drive_floor: f64,
}

impl Default for PhysicalConfig {
    fn default() -> Self {
        Self {
            prior_weight: 1e-4,
            rel_std_floor: 1e-6,
            iterations: 200,
            drive_floor: 1e-8,
        }
    }
}

/// The consistent parameter set and how well it reproduces the estimate.
#[derive(Clone, Debug)]
pub struct PhysicalFit<const N: usize> {
    /// The full parameters.
    pub params: Params<N>,
    /// The nominal model carrying them.
    pub model: Model<N>,
    /// Largest `|P π − β̂| / σ` over the base parameters.
    pub max_base_misfit_sigma: f64,
    /// Largest `|P π − β̂| / |β̂|` over the base parameters.
    pub max_base_misfit_rel: f64,
    /// Iterations used.
    pub iterations: usize,
}

const THETA_BODY: usize = BODY_PARAMS;

/// θ (10 per body, 3 per joint) → π.
fn theta_to_pi(n: usize, theta: &DVector<f64>) -> DVector<f64> {
    let mut pi = DVector::zeros(param_count(n));
    for i in 0..n {
        let t = &theta.as_slice()[THETA_BODY * i..THETA_BODY * (i + 1)];
        let e = exp_body(t[0]);
        let u = Matrix4::new(
            exp_body(t[1]),
            t[4],
            t[6],
            t[7],
            0.0,
            exp_body(t[2]),
            t[5],
            t[8],
            0.0,
            0.0,
            exp_body(t[3]),
            t[9],
            0.0,
            0.0,
            0.0,
            1.0,
        ) * e;
        let j = u * u.transpose();
        let sigma = j.fixed_view::<3, 3>(0, 0);
        let tr = sigma.trace();
        let io = nalgebra::Matrix3::identity() * tr - sigma;
        let p = [
            j[(3, 3)],
            j[(0, 3)],
            j[(1, 3)],
            j[(2, 3)],
            io[(0, 0)],
            io[(0, 1)],
            io[(1, 1)],
            io[(0, 2)],
            io[(1, 2)],
            io[(2, 2)],
        ];
        for k in 0..BODY_PARAMS {
            pi[BODY_PARAMS * i + k] = p[k];
        }
    }
    for c in BODY_PARAMS * n..param_count(n) {
        pi[c] = exp_clamped(theta[c]);
    }
    pi
}

/// `exp` of a drive log-parameter, kept finite.
fn exp_clamped(x: f64) -> f64 {
    x.clamp(-LOG_BOUND, LOG_BOUND).exp()
}

/// `exp` of a body's log-Cholesky diagonal, within ±`BODY_LOG_BOUND`: a fit
/// pulled towards an infeasible target (a negative moment) stops at a body
/// e⁻¹² m ≈ 6 µm thin, whose pseudo-inertia is still numerically definite,
/// instead of running to a singular one.
fn exp_body(x: f64) -> f64 {
    x.clamp(-BODY_LOG_BOUND, BODY_LOG_BOUND).exp()
}

const LOG_BOUND: f64 = 30.0;
const BODY_LOG_BOUND: f64 = 12.0;

/// π of a valid model → θ (bodies with a singular pseudo-inertia are nudged
/// to a definite one).
fn pi_to_theta<const N: usize>(p: &Params<N>, drive_floor: f64) -> DVector<f64> {
    let mut theta = DVector::zeros(param_count(N));
    for i in 0..N {
        let mut j = pseudo_inertia(&p.inertial[i]);
        let eps = 1e-9 * (j.trace().abs() + 1e-9);
        // Reverse order, Cholesky, reverse back: J = U Uᵀ with U upper.
        let rev = |m: &Matrix4<f64>| Matrix4::from_fn(|r, c| m[(3 - r, 3 - c)]);
        let mut chol = rev(&j).cholesky();
        while chol.is_none() {
            j += Matrix4::identity() * eps;
            chol = rev(&j).cholesky();
        }
        let l = chol.map(|c| c.l()).unwrap_or_else(Matrix4::identity);
        let u = rev(&l);
        let e = u[(3, 3)];
        let un = u / e;
        let t = [
            e.ln(),
            un[(0, 0)].ln(),
            un[(1, 1)].ln(),
            un[(2, 2)].ln(),
            un[(0, 1)],
            un[(1, 2)],
            un[(0, 2)],
            un[(0, 3)],
            un[(1, 3)],
            un[(2, 3)],
        ];
        for k in 0..THETA_BODY {
            theta[THETA_BODY * i + k] = t[k];
        }
    }
    for j in 0..N {
        let d = [p.viscous[j], p.coulomb[j], p.armature[j]];
        for t in 0..JOINT_PARAMS {
            theta[BODY_PARAMS * N + JOINT_PARAMS * j + t] = d[t].max(drive_floor).ln();
        }
    }
    theta
}

/// Fit the physically consistent parameters closest (in θ) to `nominal`
/// whose base parameters match `est` within its standard deviations.
pub fn physical_fit<const N: usize>(
    nominal: &Model<N>,
    base: &BaseParams,
    est: &Estimate,
    cfg: &PhysicalConfig,
) -> Result<PhysicalFit<N>> {
    let np = param_count(N);
    let nb = base.len();
    let theta0 = pi_to_theta(&Params::from_model(nominal), cfg.drive_floor);
    let sig: Vec<f64> = (0..nb)
        .map(|k| {
            est.std[k]
                .max(cfg.rel_std_floor * est.beta[k].abs())
                .max(1e-12)
        })
        .collect();
    let lam = cfg.prior_weight.sqrt();
    let resid = |theta: &DVector<f64>| -> DVector<f64> {
        let b = &base.combination * theta_to_pi(N, theta);
        let mut r = DVector::zeros(nb + np);
        for k in 0..nb {
            r[k] = (b[k] - est.beta[k]) / sig[k];
        }
        for c in 0..np {
            r[nb + c] = lam * (theta[c] - theta0[c]);
        }
        r
    };
    let mut theta = theta0.clone();
    let mut r = resid(&theta);
    let mut cost = r.norm_squared();
    let mut mu = 1e-3;
    let mut it = 0;
    while it < cfg.iterations {
        it += 1;
        let mut jac = DMatrix::zeros(nb + np, np);
        for c in 0..np {
            let h = 1e-6 * theta[c].abs().max(1.0);
            let mut tp = theta.clone();
            tp[c] += h;
            let mut tm = theta.clone();
            tm[c] -= h;
            jac.set_column(c, &((resid(&tp) - resid(&tm)) / (2.0 * h)));
        }
        let jtj = jac.transpose() * &jac;
        let g = jac.transpose() * &r;
        let mut improved = false;
        for _ in 0..20 {
            let mut a = jtj.clone();
            for c in 0..np {
                a[(c, c)] += mu * jtj[(c, c)].max(1e-12);
            }
            let Some(step) = a.cholesky().map(|ch| ch.solve(&(-&g))) else {
                mu *= 10.0;
                continue;
            };
            let cand = &theta + &step;
            let rc = resid(&cand);
            let cc = rc.norm_squared();
            if cc.is_finite() && cc < cost {
                let rel = (cost - cc) / cost.max(f64::MIN_POSITIVE);
                theta = cand;
                r = rc;
                cost = cc;
                mu = (mu / 3.0).max(1e-12);
                improved = rel > 1e-10;
                break;
            }
            mu *= 10.0;
        }
        if !improved {
            break;
        }
    }
    let pi = theta_to_pi(N, &theta);
    let params = Params::<N>::from_slice(pi.as_slice())?;
    let model = nominal
        .with_params(&params)
        .map_err(|e| IdentError::Physical {
            reason: format!("the fitted parameters do not make a valid model: {e}"),
        })?;
    let b = &base.combination * &pi;
    let mut max_sigma = 0.0f64;
    let mut max_rel = 0.0f64;
    for k in 0..nb {
        let d = (b[k] - est.beta[k]).abs();
        max_sigma = max_sigma.max(d / sig[k]);
        max_rel = max_rel.max(d / est.beta[k].abs().max(f64::MIN_POSITIVE));
    }
    Ok(PhysicalFit {
        params,
        model,
        max_base_misfit_sigma: max_sigma,
        max_base_misfit_rel: max_rel,
        iterations: it,
    })
}

/// Whether every body of `p` is physically consistent (mass > 0 and a
/// positive-definite pseudo-inertia) and every drive parameter ≥ 0.
pub fn is_consistent<const N: usize>(p: &Params<N>) -> bool {
    p.inertial.iter().all(|b: &SVector<f64, BODY_PARAMS>| {
        b[0] > 0.0 && pseudo_inertia(b).symmetric_eigenvalues().min() > 0.0
    }) && p
        .viscous
        .iter()
        .chain(p.coulomb.iter())
        .chain(p.armature.iter())
        .all(|x| *x >= 0.0)
}
