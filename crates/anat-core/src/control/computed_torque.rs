//! Centralised computed torque: `τ = B(q)(q̈_d + Kd q̃̇ + Kp q̃) + C(q, q̇)q̇ + G(q) + F q̇ + F_c tanh(q̇_d / v_eps)`
//! (the model's friction, [`crate::friction::compensation`]).

use super::{check_inputs, ControlLaw, ControlOutputOf, GainsOf};
use crate::data::DataOf;
use crate::dof::{Dof, DofAlloc, VecD};
use crate::error::Result;
use crate::friction;
use crate::model::ModelOf;
use crate::rnea::rnea;
use nalgebra::{Const, DefaultAllocator};

/// Computed-torque (feedback linearisation) baseline, for `D` joints. Its
/// gains are accelerations per error (1/s², 1/s), not torques.
#[derive(Clone, Debug)]
pub struct ComputedTorqueOf<D: Dof>
where
    DefaultAllocator: DofAlloc<D>,
{
    model: ModelOf<D>,
    data: DataOf<D>,
    gains: GainsOf<D>,
    /// The commanded acceleration of the step.
    acc: VecD<D>,
}

/// [`ComputedTorqueOf`] for `N` joints fixed at compile time.
pub type ComputedTorque<const N: usize> = ComputedTorqueOf<Const<N>>;

impl<D: Dof> ComputedTorqueOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// On `model` with `gains` (Kp \[1/s²\], Kd \[1/s\]).
    pub fn new(model: &ModelOf<D>, gains: GainsOf<D>) -> Self {
        Self {
            model: model.clone(),
            data: DataOf::new(model),
            gains,
            acc: model.zero_vector(),
        }
    }

    /// Critically damped error dynamics with natural frequency `wn` \[rad/s\].
    pub fn critically_damped(model: &ModelOf<D>, wn: f64) -> Result<Self> {
        let g = GainsOf::uniform(model.dim(), wn * wn, 2.0 * wn)?;
        Ok(Self::new(model, g))
    }
}

impl<D: Dof> ControlLaw<D> for ComputedTorqueOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    fn name(&self) -> &'static str {
        "computed_torque"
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
        let (kp, kd) = (&self.gains.kp, &self.gains.kd);
        for i in 0..n {
            let e = q_d[i] - q[i];
            let ed = v_d[i] - v[i];
            self.acc[i] = a_d[i] + (kp[i] * e + kd[i] * ed);
            out.sliding[i] = ed + kp[i] / kd[i] * e;
        }
        let m = &self.model;
        let tau = rnea(m, &mut self.data, q, v, &self.acc);
        out.tau.copy_from(tau);
        let eq = rnea(m, &mut self.data, q, v, a_d);
        for i in 0..n {
            let f = friction::compensation(m, i, v[i], v_d[i]);
            out.tau[i] += f;
            out.equivalent[i] = eq[i] + f;
            out.switching[i] = out.tau[i] - out.equivalent[i];
        }
        Ok(())
    }
}
