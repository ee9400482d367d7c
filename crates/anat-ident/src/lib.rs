#![doc = include_str!("../README.md")]
#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]
#![allow(clippy::needless_range_loop)]

pub mod base;
pub mod error;
pub mod estimate;
pub mod excitation;
mod linalg;
pub mod names;
pub mod physical;
pub mod process;
pub mod simulate;
pub mod urdf;
pub mod validate;

pub use base::{BaseConfig, BaseParams};
pub use error::{IdentError, Result};
pub use estimate::{estimate, stack, Estimate, DEFAULT_CONDITION_LIMIT};
pub use excitation::{optimise_excitation, Excitation, ExcitationConfig, Fourier};
pub use names::{param_name, param_names};
pub use physical::{is_consistent, physical_fit, PhysicalConfig, PhysicalFit};
pub use process::{process, Butterworth, Log, ProcessConfig, Processed};
pub use simulate::log_excitation;
pub use urdf::to_urdf;
pub use validate::{validate, Validation};

use anat_core::Model;

/// Settings of [`identify`].
#[derive(Clone, Debug, PartialEq)]
pub struct IdentConfig {
    /// Base-parameter search (also sets the Coulomb width `v_eps`).
    pub base: BaseConfig,
    /// Filtering, differentiation, decimation, averaging.
    pub process: ProcessConfig,
    /// Parallel filtering: when set, the regressor is built at the full rate
    /// from the processed states and its columns and the torques are
    /// low-passed again at this cut-off \[Hz\] before `process.decimate` is
    /// applied ([`estimate::stack_filtered`]).
    pub parallel_cutoff_hz: Option<f64>,
    /// Largest accepted condition number of the column-normalised base
    /// regressor ([`DEFAULT_CONDITION_LIMIT`]).
    pub condition_limit: f64,
    /// Weighted least squares (per-joint noise) instead of ordinary.
    pub weighted: bool,
    /// Physically consistent fit.
    pub physical: PhysicalConfig,
}

impl Default for IdentConfig {
    fn default() -> Self {
        Self {
            base: BaseConfig::default(),
            process: ProcessConfig::default(),
            parallel_cutoff_hz: None,
            condition_limit: DEFAULT_CONDITION_LIMIT,
            weighted: true,
            physical: PhysicalConfig::default(),
        }
    }
}

/// Everything [`identify`] found.
#[derive(Clone, Debug)]
pub struct Identification<const N: usize> {
    /// The regrouping.
    pub base: BaseParams,
    /// Base-parameter estimate with standard deviations.
    pub estimate: Estimate,
    /// Physically consistent full parameters and the identified model.
    pub physical: PhysicalFit<N>,
    /// The identified model's torque prediction on the identification data.
    pub fit: Validation,
    /// Processed samples used.
    pub samples: usize,
}

/// One line of the base-parameter table.
#[derive(Clone, Debug, PartialEq)]
pub struct BaseRow {
    /// Name of the base parameter (its leading full parameter), e.g. `m_1`.
    pub name: String,
    /// The linear combination of full parameters it stands for.
    pub combination: String,
    /// Estimated value (SI units of the leading parameter).
    pub value: f64,
    /// Standard deviation.
    pub std: f64,
    /// Relative standard deviation \[%\].
    pub rel_std_percent: f64,
    /// Value of the identified (physically consistent) model.
    pub consistent_value: f64,
}

impl<const N: usize> Identification<N> {
    /// The base-parameter table: estimate, standard deviation and the value the
    /// consistent model gives, per base parameter.
    pub fn table(&self) -> Vec<BaseRow> {
        let mut pi = vec![0.0; anat_core::regressor::param_count(N)];
        // `pi` has the length `write_to` expects, so this cannot fail.
        let _ = self.physical.params.write_to(&mut pi);
        let consistent = self.base.project(&nalgebra::DVector::from_vec(pi));
        (0..self.base.len())
            .map(|k| BaseRow {
                name: self.base.names[k].clone(),
                combination: self.base.describe(k),
                value: self.estimate.beta[k],
                std: self.estimate.std[k],
                rel_std_percent: self.estimate.rel_std_percent[k],
                consistent_value: consistent[k],
            })
            .collect()
    }
}

/// Identify `nominal`'s parameters from a logged run: process the log, stack
/// the base regressor, check the excitation, estimate (OLS or WLS), fit a
/// physically consistent parameter set (nominal as prior), and report the fit.
/// The kinematics, limits and tip stay the nominal model's.
pub fn identify<const N: usize>(
    nominal: &Model<N>,
    log: &Log,
    cfg: &IdentConfig,
) -> Result<Identification<N>> {
    log.validate(N)?;
    let base = BaseParams::find(nominal, &cfg.base)?;
    let (samples, (w, y)) = match cfg.parallel_cutoff_hz {
        None => {
            let s = process(log, &cfg.process)?;
            let wy = stack(nominal, &s, cfg.base.v_eps)?;
            (s, wy)
        }
        Some(fc) => {
            let full = ProcessConfig {
                decimate: 1,
                ..cfg.process.clone()
            };
            let s = process(log, &full)?;
            let filter = Butterworth::lowpass(cfg.process.order, fc, 1.0 / log.dt)?;
            let settle = (3.0 / (fc * log.dt)).ceil() as usize;
            let wy = estimate::stack_filtered(
                nominal,
                &s,
                cfg.base.v_eps,
                &filter,
                settle,
                cfg.process.period.is_some(),
                cfg.process.decimate,
            )?;
            (s, wy)
        }
    };
    let wb = base.base_columns(&w);
    let est = estimate(&wb, &y, &base, cfg.condition_limit, cfg.weighted)?;
    let physical = physical_fit(nominal, &base, &est, &cfg.physical)?;
    let fit = validate(&physical.model, &samples, cfg.base.v_eps)?;
    Ok(Identification {
        base,
        estimate: est,
        physical,
        fit,
        samples: samples.len(),
    })
}
