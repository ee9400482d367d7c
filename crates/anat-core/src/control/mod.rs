//! Joint-space controllers behind one trait: the paper's hierarchical
//! sliding-mode law (eq. 24) and the baselines it is compared with.

mod computed_torque;
mod hierarchical;
mod pd_gravity;
pub mod registry;
mod slotine_li;

pub use computed_torque::ComputedTorque;
pub use hierarchical::{Evaluation, Hierarchical, Robust};
pub use pd_gravity::PdGravity;
pub use registry::{build, AnyController, Law, LawParams};
pub use slotine_li::SlotineLi;

use crate::error::{check_finite, Error, Result};
use nalgebra::SVector;

/// Per-joint gains `Kp`, `Kd` (SI: N·m/rad, N·m·s/rad; N/m, N·s/m for prismatic).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gains<const N: usize> {
    /// Proportional gains.
    pub kp: SVector<f64, N>,
    /// Derivative gains.
    pub kd: SVector<f64, N>,
}

impl<const N: usize> Gains<N> {
    /// Validated gains: all finite and strictly positive (γ = Kp/Kd must exist).
    pub fn new(kp: SVector<f64, N>, kd: SVector<f64, N>) -> Result<Self> {
        for (what, g) in [("kp", &kp), ("kd", &kd)] {
            check_finite(what, g.as_slice())?;
            if let Some(v) = g.iter().find(|v| **v <= 0.0) {
                return Err(Error::OutOfRange {
                    what,
                    value: *v,
                    expected: "every gain > 0",
                });
            }
        }
        Ok(Self { kp, kd })
    }

    /// From slices (checked lengths).
    pub fn from_slices(kp: &[f64], kd: &[f64]) -> Result<Self> {
        crate::error::check_len("kp", kp, N)?;
        crate::error::check_len("kd", kd, N)?;
        Self::new(
            SVector::from_column_slice(kp),
            SVector::from_column_slice(kd),
        )
    }

    /// `γ_i = Kp_i / Kd_i`.
    pub fn gamma(&self) -> SVector<f64, N> {
        self.kp.component_div(&self.kd)
    }
}

impl Gains<5> {
    /// The paper's gains for joints 1–5: Kp = \[100, 35, 20, 25, 20\],
    /// Kd = \[100, 1.85, 2, 4, 4\].
    pub fn paper() -> Self {
        Self {
            kp: SVector::from([100.0, 35.0, 20.0, 25.0, 20.0]),
            kd: SVector::from([100.0, 1.85, 2.0, 4.0, 4.0]),
        }
    }
}

/// What a controller computed, term by term, so users can plot each share.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlOutput<const N: usize> {
    /// Total torque command τ.
    pub tau: SVector<f64, N>,
    /// Model-based ("equivalent") part.
    pub equivalent: SVector<f64, N>,
    /// Feedback / switching part (Kd S, plus the robust reaching term).
    pub switching: SVector<f64, N>,
    /// Sliding variables `S_i = q̃̇_i + γ_i q̃_i` (eq. 12).
    pub sliding: SVector<f64, N>,
}

/// A joint-space tracking controller. `update` never allocates.
pub trait Controller<const N: usize> {
    /// Short name (`hierarchical`, `pd_gravity`, …).
    fn name(&self) -> &'static str;
    /// The torque for measured `(q, v)` and desired `(q_d, v_d, a_d)`.
    /// Non-finite inputs are rejected with [`Error::NonFinite`].
    fn update(
        &mut self,
        q: &SVector<f64, N>,
        v: &SVector<f64, N>,
        q_d: &SVector<f64, N>,
        v_d: &SVector<f64, N>,
        a_d: &SVector<f64, N>,
    ) -> Result<ControlOutput<N>>;
}

pub(crate) fn check_inputs<const N: usize>(
    q: &SVector<f64, N>,
    v: &SVector<f64, N>,
    q_d: &SVector<f64, N>,
    v_d: &SVector<f64, N>,
    a_d: &SVector<f64, N>,
) -> Result<()> {
    check_finite("q", q.as_slice())?;
    check_finite("v", v.as_slice())?;
    check_finite("q_d", q_d.as_slice())?;
    check_finite("v_d", v_d.as_slice())?;
    check_finite("a_d", a_d.as_slice())
}
