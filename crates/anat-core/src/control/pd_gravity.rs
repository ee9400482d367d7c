//! PD with gravity compensation: `τ = G(q) + Kp q̃ + Kd q̃̇`.

use super::{check_inputs, ControlOutput, Controller, Gains};
use crate::data::Data;
use crate::error::Result;
use crate::model::Model;
use crate::rnea::gravity_torque;
use nalgebra::SVector;

/// PD + gravity baseline.
#[derive(Clone, Debug)]
pub struct PdGravity<const N: usize> {
    model: Model<N>,
    data: Data<N>,
    gains: Gains<N>,
}

impl<const N: usize> PdGravity<N> {
    /// On `model` with `gains`.
    pub fn new(model: &Model<N>, gains: Gains<N>) -> Self {
        Self {
            model: model.clone(),
            data: Data::new(model),
            gains,
        }
    }
}

impl<const N: usize> Controller<N> for PdGravity<N> {
    fn name(&self) -> &'static str {
        "pd_gravity"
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
        let g = *gravity_torque(&self.model, &mut self.data, q);
        let fb = self.gains.kp.component_mul(&e) + self.gains.kd.component_mul(&ed);
        let s = ed + self.gains.gamma().component_mul(&e);
        Ok(ControlOutput {
            tau: g + fb,
            equivalent: g,
            switching: fb,
            sliding: s,
        })
    }
}
