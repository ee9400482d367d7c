//! Validation: torques predicted by an identified model against measured ones.

use crate::error::{IdentError, Result};
use crate::process::Processed;
use anat_core::{friction, rnea, Data, Model};
use nalgebra::{DMatrix, SVector};

/// Predicted against measured torque, per joint.
#[derive(Clone, Debug, PartialEq)]
pub struct Validation {
    /// RMS of predicted − measured per joint \[N·m or N\].
    pub rms_error: Vec<f64>,
    /// RMS of the measured torque per joint \[N·m or N\].
    pub rms_measured: Vec<f64>,
    /// `100 rms_error / rms_measured` per joint \[%\].
    pub percent: Vec<f64>,
    /// Over all joints: `100 ‖error‖ / ‖measured‖` \[%\].
    pub total_percent: f64,
    /// Predicted torques (rows as the samples).
    pub predicted: DMatrix<f64>,
}

/// Predict the torques of `samples` with `model` (RNEA with armature, viscous
/// and smooth Coulomb friction of width `v_eps`) and compare.
pub fn validate<const N: usize>(
    model: &Model<N>,
    samples: &Processed,
    v_eps: f64,
) -> Result<Validation> {
    if samples.tau.ncols() != N {
        return Err(IdentError::Shape {
            what: "tau",
            got: samples.tau.ncols(),
            expected: N,
            unit: "columns",
        });
    }
    let rows = samples.len();
    let mut d = Data::new(model);
    let mut predicted = DMatrix::zeros(rows, N);
    let row = |m: &DMatrix<f64>, r: usize| SVector::<f64, N>::from_fn(|j, _| m[(r, j)]);
    for r in 0..rows {
        let (q, v, a) = (
            row(&samples.q, r),
            row(&samples.qd, r),
            row(&samples.qdd, r),
        );
        let tau = *rnea(model, &mut d, &q, &v, &a) + friction::total(model, &v, v_eps);
        predicted.set_row(r, &tau.transpose());
    }
    let err = &predicted - &samples.tau;
    let rms = |m: &DMatrix<f64>, j: usize| (m.column(j).norm_squared() / rows.max(1) as f64).sqrt();
    let rms_error: Vec<f64> = (0..N).map(|j| rms(&err, j)).collect();
    let rms_measured: Vec<f64> = (0..N).map(|j| rms(&samples.tau, j)).collect();
    let percent = (0..N)
        .map(|j| 100.0 * rms_error[j] / rms_measured[j].max(f64::MIN_POSITIVE))
        .collect();
    let total_percent = 100.0 * err.norm() / samples.tau.norm().max(f64::MIN_POSITIVE);
    Ok(Validation {
        rms_error,
        rms_measured,
        percent,
        total_percent,
        predicted,
    })
}
