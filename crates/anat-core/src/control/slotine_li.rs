//! Slotine-Li: the centralised sliding/passivity law the hierarchical one
//! decentralises: `τ = B(q) q̈_r + C(q, q̇) q̇_r + G(q) + F q̇ + F_c tanh(q̇_d / v_eps) + Kd s`
//! (the model's friction, [`crate::friction::compensation`]),
//! `q̇_r = q̇_d + Λ q̃`, `s = q̃̇ + Λ q̃`, `Λ = Kp/Kd`.

use super::{check_inputs, ControlLaw, ControlOutputOf, GainsOf};
use crate::data::DataOf;
use crate::dof::{Dof, DofAlloc, VecD};
use crate::error::Result;
use crate::friction;
use crate::model::ModelOf;
use crate::rnea::modified_rnea;
use nalgebra::{Const, DefaultAllocator};

/// Slotine-Li baseline (same gains as the hierarchical law for a fair
/// comparison), for `D` joints.
#[derive(Clone, Debug)]
pub struct SlotineLiOf<D: Dof>
where
    DefaultAllocator: DofAlloc<D>,
{
    model: ModelOf<D>,
    data: DataOf<D>,
    gains: GainsOf<D>,
    lambda: VecD<D>,
    /// Reference velocity and acceleration of the step.
    vr: VecD<D>,
    ar: VecD<D>,
}

/// [`SlotineLiOf`] for `N` joints fixed at compile time.
pub type SlotineLi<const N: usize> = SlotineLiOf<Const<N>>;

impl<D: Dof> SlotineLiOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// On `model` with `gains` (Λ = Kp/Kd, K_D = Kd).
    pub fn new(model: &ModelOf<D>, gains: GainsOf<D>) -> Self {
        Self {
            model: model.clone(),
            data: DataOf::new(model),
            lambda: gains.gamma(),
            gains,
            vr: model.zero_vector(),
            ar: model.zero_vector(),
        }
    }
}

impl<D: Dof> ControlLaw<D> for SlotineLiOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    fn name(&self) -> &'static str {
        "slotine_li"
    }

    fn dof(&self) -> usize {
        self.model.dof()
    }

    fn update_into(
        &mut self,
        q: &VecD<D>,
        v: &VecD<D>,
        q_d: &VecD<D>,
        v_d: &VecD<D>,
        a_d: &VecD<D>,
        out: &mut ControlOutputOf<D>,
    ) -> Result<()> {
        let n = self.model.dof();
        check_inputs(n, q, v, q_d, v_d, a_d, out)?;
        self.gains.check_dof(n)?;
        for i in 0..n {
            let e = q_d[i] - q[i];
            let ed = v_d[i] - v[i];
            self.vr[i] = v_d[i] + self.lambda[i] * e;
            self.ar[i] = a_d[i] + self.lambda[i] * ed;
            out.sliding[i] = ed + self.lambda[i] * e;
        }
        let m = &self.model;
        let tau = modified_rnea(m, &mut self.data, q, v, &self.vr, &self.ar);
        for i in 0..n {
            let eq = tau[i] + friction::compensation(m, i, v[i], v_d[i]);
            let sw = self.gains.kd[i] * out.sliding[i];
            out.tau[i] = eq + sw;
            out.equivalent[i] = eq;
            out.switching[i] = sw;
        }
        Ok(())
    }
}
