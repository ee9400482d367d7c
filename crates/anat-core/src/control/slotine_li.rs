//! Slotine-Li: the centralised sliding/passivity law the hierarchical one
//! decentralises: `τ = B(q) q̈_r + C(q, q̇) q̇_r + G(q) + F q̇ + F_c tanh(q̇_d / v_eps) + Kd s`
//! (the model's friction, [`crate::friction::compensation`]),
//! `q̇_r = q̇_d + Λ q̃`, `s = q̃̇ + Λ q̃`, `Λ = Kp/Kd`.

use super::{check_inputs, ControlOutput, Controller, Gains};
use crate::data::Data;
use crate::error::Result;
use crate::friction;
use crate::model::Model;
use crate::rnea::modified_rnea;
use nalgebra::SVector;

/// Slotine-Li baseline (same gains as the hierarchical law for a fair comparison).
#[derive(Clone, Debug)]
pub struct SlotineLi<const N: usize> {
    model: Model<N>,
    data: Data<N>,
    gains: Gains<N>,
    lambda: SVector<f64, N>,
}

impl<const N: usize> SlotineLi<N> {
    /// On `model` with `gains` (Λ = Kp/Kd, K_D = Kd).
    pub fn new(model: &Model<N>, gains: Gains<N>) -> Self {
        Self {
            model: model.clone(),
            data: Data::new(model),
            lambda: gains.gamma(),
            gains,
        }
    }
}

impl<const N: usize> Controller<N> for SlotineLi<N> {
    fn name(&self) -> &'static str {
        "slotine_li"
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
        let vr = v_d + self.lambda.component_mul(&e);
        let ar = a_d + self.lambda.component_mul(&ed);
        let s = ed + self.lambda.component_mul(&e);
        let eq = *modified_rnea(&self.model, &mut self.data, q, v, &vr, &ar)
            + friction::compensation_all(&self.model, v, v_d);
        let sw = self.gains.kd.component_mul(&s);
        Ok(ControlOutput {
            tau: eq + sw,
            equivalent: eq,
            switching: sw,
            sliding: s,
        })
    }
}
