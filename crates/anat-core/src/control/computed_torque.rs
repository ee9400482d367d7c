//! Centralised computed torque: `τ = B(q)(q̈_d + Kd q̃̇ + Kp q̃) + C(q, q̇)q̇ + G(q) + F q̇ + F_c tanh(q̇_d / v_eps)`
//! (the model's friction, [`crate::friction::compensation`]).

use super::{check_inputs, ControlOutput, Controller, Gains};
use crate::data::Data;
use crate::error::Result;
use crate::friction;
use crate::model::Model;
use crate::rnea::rnea;
use nalgebra::SVector;

/// Computed-torque (feedback linearisation) baseline. Its gains are
/// accelerations per error (1/s², 1/s), not torques.
#[derive(Clone, Debug)]
pub struct ComputedTorque<const N: usize> {
    model: Model<N>,
    data: Data<N>,
    gains: Gains<N>,
}

impl<const N: usize> ComputedTorque<N> {
    /// On `model` with `gains` (Kp \[1/s²\], Kd \[1/s\]).
    pub fn new(model: &Model<N>, gains: Gains<N>) -> Self {
        Self {
            model: model.clone(),
            data: Data::new(model),
            gains,
        }
    }

    /// Critically damped error dynamics with natural frequency `wn` \[rad/s\].
    pub fn critically_damped(model: &Model<N>, wn: f64) -> Result<Self> {
        let g = Gains::new(SVector::repeat(wn * wn), SVector::repeat(2.0 * wn))?;
        Ok(Self::new(model, g))
    }
}

impl<const N: usize> Controller<N> for ComputedTorque<N> {
    fn name(&self) -> &'static str {
        "computed_torque"
    }

    fn update(
        &mut self,
        q: &SVector<f64, N>,
        v: &SVector<f64, N>,
        q_d: &SVector<f64, N>,
        v_d: &SVector<f64, N>,
        a_d: &SVector<f64, N>,
    ) -> Result<ControlOutput<N>> {
        check_inputs(q, v, q_d, v_d, a_d)?;
        let e = q_d - q;
        let ed = v_d - v;
        let fb_acc = self.gains.kp.component_mul(&e) + self.gains.kd.component_mul(&ed);
        let f = friction::compensation_all(&self.model, v, v_d);
        let tau = *rnea(&self.model, &mut self.data, q, v, &(a_d + fb_acc)) + f;
        let eq = *rnea(&self.model, &mut self.data, q, v, a_d) + f;
        let s = ed + self.gains.gamma().component_mul(&e);
        Ok(ControlOutput {
            tau,
            equivalent: eq,
            switching: tau - eq,
            sliding: s,
        })
    }
}
