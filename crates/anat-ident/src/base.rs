//! Base parameters: the identifiable linear combinations of the full
//! parameters, found numerically from regressors stacked at random states.

use crate::error::{IdentError, Result};
use crate::linalg::qr;
use crate::names::param_name;
use anat_core::regressor::param_count;
use anat_core::rng::SplitMix64;
use anat_core::{regressor, Data, Model, Regressor};
use nalgebra::{DMatrix, DVector, SVector};

/// How [`BaseParams::find`] samples and decides rank.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaseConfig {
    /// Random states stacked (each adds N rows).
    pub states: usize,
    /// Relative rank tolerance on `|R_kk| / |R_00|` of the column-normalised
    /// stacked regressor.
    pub rank_tol: f64,
    /// Width of the smooth Coulomb sign \[rad/s or m/s\] (the simulator's
    /// `coulomb_v_eps`).
    pub v_eps: f64,
    /// Seed of the random states.
    pub seed: u64,
}

impl Default for BaseConfig {
    fn default() -> Self {
        Self {
            states: 100,
            rank_tol: 1e-8,
            v_eps: 1e-3,
            seed: 7,
        }
    }
}

/// The regrouping: which full parameters are base, which are regrouped into
/// them, which have no effect, and each base parameter as a linear combination
/// of the full ones (`β = P π`).
#[derive(Clone, Debug, PartialEq)]
pub struct BaseParams {
    /// Number of joints.
    pub dof: usize,
    /// Full-parameter columns kept as base parameters (ascending).
    pub base: Vec<usize>,
    /// Columns in the span of the base columns: regrouped into them.
    pub regrouped: Vec<usize>,
    /// Columns that are identically zero: no effect on any torque.
    pub dropped: Vec<usize>,
    /// `P` (base × full): `β = P π`. Row k has 1 at `base[k]` and the
    /// regrouping coefficients at the regrouped columns.
    pub combination: DMatrix<f64>,
    /// Name of each base parameter: the name of its base column.
    pub names: Vec<String>,
    /// Numerical rank found by the pivoted QR.
    pub rank: usize,
}

/// Coefficients within this of a whole number (0 included) are snapped to it.
const COEFF_TOL: f64 = 1e-9;

impl BaseParams {
    /// Find the base parameters of `model` from `cfg.states` random states
    /// (positions uniform within the limits, or ±π where unlimited; velocities
    /// and accelerations standard normal).
    ///
    /// The rank comes from a Householder QR with column pivoting of the
    /// column-normalised stacked regressor; the base columns are then chosen in
    /// model order (a column is base when it is independent of the earlier
    /// ones), so child parameters regroup into parent ones and the names read
    /// as in the classical regrouping (`m_1` carries the masses of the bodies it
    /// lifts).
    pub fn find<const N: usize>(model: &Model<N>, cfg: &BaseConfig) -> Result<Self> {
        if cfg.states == 0 || !(cfg.rank_tol > 0.0 && cfg.rank_tol < 1.0) {
            return Err(IdentError::Config {
                what: "base states / rank_tol",
                value: cfg.rank_tol,
                expected: "states >= 1 and 0 < rank_tol < 1",
            });
        }
        let w = random_stack(model, cfg);
        Self::from_stack(N, &w, cfg.rank_tol)
    }

    /// The regrouping of a given stacked regressor (`rows × 13 N`).
    pub fn from_stack(dof: usize, w: &DMatrix<f64>, rank_tol: f64) -> Result<Self> {
        let np = param_count(dof);
        if w.ncols() != np {
            return Err(IdentError::Shape {
                what: "stacked regressor",
                got: w.ncols(),
                expected: np,
                unit: "columns",
            });
        }
        let norms: Vec<f64> = (0..np).map(|c| w.column(c).norm()).collect();
        let max_norm = norms.iter().cloned().fold(0.0, f64::max);
        let dropped: Vec<usize> = (0..np)
            .filter(|&c| norms[c] <= 1e-12 * max_norm.max(f64::MIN_POSITIVE))
            .collect();
        let live: Vec<usize> = (0..np).filter(|c| !dropped.contains(c)).collect();
        let mut ws = DMatrix::zeros(w.nrows(), live.len());
        for (k, &c) in live.iter().enumerate() {
            ws.set_column(k, &(w.column(c) / norms[c]));
        }
        let piv = qr(&ws, true);
        let r00 = piv.r[(0, 0)].abs();
        let rank = (0..live.len().min(w.nrows()))
            .take_while(|&k| piv.r[(k, k)].abs() > rank_tol * r00)
            .count();
        // Base columns in model order: a column is base when its residual
        // after projecting out the earlier base columns is above tolerance
        // (Gram-Schmidt, orthogonalised twice for accuracy).
        let mut basis: Vec<DVector<f64>> = Vec::new();
        let mut base_live: Vec<usize> = Vec::new();
        for k in 0..live.len() {
            let mut x = ws.column(k).clone_owned();
            for _ in 0..2 {
                for b in &basis {
                    let d = b.dot(&x);
                    x.axpy(-d, b, 1.0);
                }
            }
            let nx = x.norm();
            if nx > rank_tol * r00 {
                basis.push(x / nx);
                base_live.push(k);
            }
        }
        if base_live.len() != rank {
            // Model order disagrees with the pivoted rank (near-dependence):
            // trust the pivoting.
            base_live = piv.perm[..rank].to_vec();
            base_live.sort_unstable();
        }
        let base: Vec<usize> = base_live.iter().map(|&k| live[k]).collect();
        let regrouped: Vec<usize> = live.iter().copied().filter(|c| !base.contains(c)).collect();
        // Regrouping coefficients K: W_D = W_B K (least squares, exact in the span).
        let wb = select_columns(w, &base);
        let mut combination = DMatrix::zeros(base.len(), np);
        for (k, &b) in base.iter().enumerate() {
            combination[(k, b)] = 1.0;
        }
        if !regrouped.is_empty() {
            // Normal equations of the column-normalised base block: its
            // condition is small (columns independent by construction).
            let wd = select_columns(w, &regrouped);
            let mut wbn = wb.clone();
            for (k, &b) in base.iter().enumerate() {
                wbn.column_mut(k).scale_mut(1.0 / norms[b]);
            }
            let g = wbn.transpose() * &wbn;
            let rhs = wbn.transpose() * &wd;
            let k = g
                .cholesky()
                .map(|c| c.solve(&rhs))
                .ok_or(IdentError::PoorExcitation {
                    condition: f64::INFINITY,
                    threshold: 1.0 / rank_tol,
                    unidentifiable: base.iter().map(|&c| param_name(dof, c)).collect(),
                })?;
            for (d, &c) in regrouped.iter().enumerate() {
                for (r, &b) in base.iter().enumerate() {
                    let x = k[(r, d)] / norms[b];
                    // Round-off around exact regroupings (0, ±1, whole
                    // numbers) is snapped so the table reads as derived.
                    let snapped = x.round();
                    combination[(r, c)] = if (x - snapped).abs() < COEFF_TOL {
                        snapped
                    } else {
                        x
                    };
                }
            }
        }
        let names = base.iter().map(|&c| param_name(dof, c)).collect();
        Ok(Self {
            dof,
            base,
            regrouped,
            dropped,
            combination,
            names,
            rank,
        })
    }

    /// Number of base parameters.
    pub fn len(&self) -> usize {
        self.base.len()
    }

    /// True when no parameter is identifiable.
    pub fn is_empty(&self) -> bool {
        self.base.is_empty()
    }

    /// Base parameters of a full parameter vector: `β = P π`.
    pub fn project(&self, pi: &DVector<f64>) -> DVector<f64> {
        &self.combination * pi
    }

    /// The base regressor rows of a full regressor block (`rows × 13 N`):
    /// its base columns.
    pub fn base_columns(&self, w: &DMatrix<f64>) -> DMatrix<f64> {
        select_columns(w, &self.base)
    }

    /// Base parameter `k` written out, e.g. `m_1 + m_2 + m_3` or
    /// `I_zz_2 + 0.04 m_3`.
    pub fn describe(&self, k: usize) -> String {
        let mut s = String::new();
        for c in 0..self.combination.ncols() {
            let x = self.combination[(k, c)];
            if x == 0.0 {
                continue;
            }
            let name = param_name(self.dof, c);
            if s.is_empty() {
                if x == 1.0 {
                    s.push_str(&name);
                } else {
                    s.push_str(&format!("{x:.6} {name}"));
                }
            } else if x == 1.0 {
                s.push_str(&format!(" + {name}"));
            } else if x == -1.0 {
                s.push_str(&format!(" - {name}"));
            } else if x < 0.0 {
                s.push_str(&format!(" - {:.6} {name}", -x));
            } else {
                s.push_str(&format!(" + {x:.6} {name}"));
            }
        }
        s
    }
}

/// The listed columns of `w`.
pub(crate) fn select_columns(w: &DMatrix<f64>, cols: &[usize]) -> DMatrix<f64> {
    let mut out = DMatrix::zeros(w.nrows(), cols.len());
    for (k, &c) in cols.iter().enumerate() {
        out.set_column(k, &w.column(c));
    }
    out
}

/// Append the N rows of one regressor to a row-major buffer.
pub(crate) fn push_rows<const N: usize>(reg: &Regressor<N>, w: &mut DMatrix<f64>, row0: usize) {
    for j in 0..N {
        for c in 0..param_count(N) {
            w[(row0 + j, c)] = reg.get(j, c);
        }
    }
}

fn random_stack<const N: usize>(model: &Model<N>, cfg: &BaseConfig) -> DMatrix<f64> {
    let mut rng = SplitMix64::new(cfg.seed);
    let mut d = Data::new(model);
    let mut reg = Regressor::<N>::new();
    let mut w = DMatrix::zeros(cfg.states * N, param_count(N));
    for s in 0..cfg.states {
        let q = SVector::<f64, N>::from_fn(|i, _| {
            let l = &model.limits()[i];
            let (lo, hi) = if l.lower.is_finite() && l.upper.is_finite() {
                (l.lower, l.upper)
            } else {
                (-std::f64::consts::PI, std::f64::consts::PI)
            };
            lo + (hi - lo) * rng.uniform()
        });
        let v = SVector::<f64, N>::from_fn(|_, _| rng.normal());
        let a = SVector::<f64, N>::from_fn(|_, _| rng.normal());
        regressor(model, &mut d, &mut reg, &q, &v, &a, cfg.v_eps);
        push_rows(&reg, &mut w, s * N);
    }
    w
}
