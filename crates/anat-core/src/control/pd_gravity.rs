//! PD with gravity compensation: `τ = G(q) + Kp q̃ + Kd q̃̇`.

use super::{check_inputs, ControlLaw, ControlOutputOf, GainsOf};
use crate::data::DataOf;
use crate::dof::{Dof, DofAlloc, VecD};
use crate::error::Result;
use crate::model::ModelOf;
use crate::rnea::gravity_torque;
use nalgebra::{Const, DefaultAllocator};

/// PD + gravity baseline, for `D` joints.
#[derive(Clone, Debug)]
pub struct PdGravityOf<D: Dof>
where
    DefaultAllocator: DofAlloc<D>,
{
    model: ModelOf<D>,
    data: DataOf<D>,
    gains: GainsOf<D>,
}

/// [`PdGravityOf`] for `N` joints fixed at compile time.
pub type PdGravity<const N: usize> = PdGravityOf<Const<N>>;

impl<D: Dof> PdGravityOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// On `model` with `gains` (of the model's joint count: checked at each update).
    pub fn new(model: &ModelOf<D>, gains: GainsOf<D>) -> Self {
        Self {
            model: model.clone(),
            data: DataOf::new(model),
            gains,
        }
    }
}

impl<D: Dof> ControlLaw<D> for PdGravityOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    fn name(&self) -> &'static str {
        "pd_gravity"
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
        let g = gravity_torque(&self.model, &mut self.data, q);
        let (kp, kd) = (&self.gains.kp, &self.gains.kd);
        for i in 0..n {
            let e = q_d[i] - q[i];
            let ed = v_d[i] - v[i];
            let fb = kp[i] * e + kd[i] * ed;
            out.tau[i] = g[i] + fb;
            out.equivalent[i] = g[i];
            out.switching[i] = fb;
            out.sliding[i] = ed + kp[i] / kd[i] * e;
        }
        Ok(())
    }
}
