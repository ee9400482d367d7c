//! Errors of the identification pipeline: each carries the evidence.

/// What went wrong, with the element (sample row and joint counted from 1,
/// parameter names) and the value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum IdentError {
    /// A logged value is NaN or infinite.
    #[error("log `{signal}` row {row}, joint {joint}: value {value} is not finite")]
    NonFinite {
        /// `"q"` or `"tau"`.
        signal: &'static str,
        /// Sample row, counted from 1.
        row: usize,
        /// Joint (column), counted from 1.
        joint: usize,
        /// The value found.
        value: f64,
    },
    /// Logged arrays do not fit together or the model.
    #[error("log `{what}`: {got} {unit}, expected {expected}")]
    Shape {
        /// Which array or dimension.
        what: &'static str,
        /// What was found.
        got: usize,
        /// What was required.
        expected: usize,
        /// "columns", "rows", "samples".
        unit: &'static str,
    },
    /// A setting is out of its valid range.
    #[error("`{what}` = {value} is out of range: {expected}")]
    Config {
        /// The setting.
        what: &'static str,
        /// Its value.
        value: f64,
        /// What is required.
        expected: &'static str,
    },
    /// The data do not excite some base parameters: the stacked base regressor
    /// is rank deficient or its (column-scaled) condition number is above the
    /// threshold. `unidentifiable` names the base parameters that dominate the
    /// weakest directions.
    #[error("poor excitation: condition number {condition:.3e} > {threshold:.1e}; cannot identify {}", unidentifiable.join(", "))]
    PoorExcitation {
        /// Condition number of the column-scaled base regressor (∞ if singular).
        condition: f64,
        /// The threshold.
        threshold: f64,
        /// Base parameters along the poorly excited directions.
        unidentifiable: Vec<String>,
    },
    /// No excitation trajectory met the limits.
    #[error("no excitation within the limits: {reason}")]
    NoExcitation {
        /// Why (joint counted from 1, quantity, value, limit).
        reason: String,
    },
    /// The physically consistent fit did not converge.
    #[error("physically consistent fit failed: {reason}")]
    Physical {
        /// What happened.
        reason: String,
    },
    /// An anat-core call failed.
    #[error(transparent)]
    Core(#[from] anat_core::Error),
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, IdentError>;
