//! The paper's hierarchical sliding-mode law, eq. (24) as docs/control-law.md states it.

use super::{check_inputs, ControlOutput, Controller, Gains};
use crate::data::Data;
use crate::error::{check_finite, Error, Result};
use crate::model::Model;
use crate::rnea::{
    backward, forward_body_kinematics, modified_forward_body, modified_forward_body_at,
};
use crate::spatial::{Motion, Se3};
use nalgebra::SVector;

/// Optional robust reaching term `k_i sat(S_i / φ_i)` (boundary layer φ).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Robust<const N: usize> {
    /// Switching gains k_i ≥ 0 \[N·m or N\].
    pub k: SVector<f64, N>,
    /// Boundary-layer widths φ_i > 0 \[rad/s or m/s\].
    pub phi: SVector<f64, N>,
}

/// Eq. (24) for every joint i, with every other joint at its desired value:
///
/// `τ_i = [B(q̄_i) a*_i + C(q̄_i, q̄̇_i) v*_i + G(q̄_i)]_i + F_i q̇_i + Kd_i S_i`
///
/// Each bracket is one modified Newton-Euler pass; since `q̄_i` equals `q_d` on
/// every body before i, one shared forward pass at the desired state serves all
/// joints and each joint only re-runs its own subtree — N(N+1)/2 body steps for
/// a chain instead of N².
#[derive(Clone, Debug)]
pub struct Hierarchical<const N: usize> {
    model: Model<N>,
    data: Data<N>,
    gains: Gains<N>,
    gamma: SVector<f64, N>,
    robust: Option<Robust<N>>,
    li_d: [Se3; N],
}

impl<const N: usize> Hierarchical<N> {
    /// The law on `model` (F = the model's viscous damping) with `gains`.
    pub fn new(model: &Model<N>, gains: Gains<N>) -> Self {
        Self {
            model: model.clone(),
            data: Data::new(model),
            gamma: gains.gamma(),
            gains,
            robust: None,
            li_d: [Se3::IDENTITY; N],
        }
    }

    /// Add the robust switching term `k_i sat(S_i/φ_i)`.
    pub fn with_robust(mut self, robust: Robust<N>) -> Result<Self> {
        check_finite("robust k", robust.k.as_slice())?;
        check_finite("robust phi", robust.phi.as_slice())?;
        if let Some(k) = robust.k.iter().find(|k| **k < 0.0) {
            return Err(Error::OutOfRange {
                what: "robust k",
                value: *k,
                expected: ">= 0",
            });
        }
        if let Some(p) = robust.phi.iter().find(|p| **p <= 0.0) {
            return Err(Error::OutOfRange {
                what: "robust phi",
                value: *p,
                expected: "> 0",
            });
        }
        self.robust = Some(robust);
        Ok(self)
    }

    /// The gains.
    pub fn gains(&self) -> &Gains<N> {
        &self.gains
    }

    /// The robust term, if any.
    pub fn robust(&self) -> Option<&Robust<N>> {
        self.robust.as_ref()
    }

    /// The controller's model.
    pub fn model(&self) -> &Model<N> {
        &self.model
    }
}

impl<const N: usize> Controller<N> for Hierarchical<N> {
    fn name(&self) -> &'static str {
        if self.robust.is_some() {
            "hierarchical_robust"
        } else {
            "hierarchical"
        }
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
        let (m, d) = (&self.model, &mut self.data);
        let e = q_d - q;
        let ed = v_d - v;
        let s = ed + self.gamma.component_mul(&e);
        let a0 = Motion::new(-m.gravity, nalgebra::Vector3::zeros());
        // Shared pass: every body at the desired state. Its wrenches are never
        // used (each joint's pass recomputes its own subtree), so skip them.
        for i in 0..N {
            forward_body_kinematics(m, d, i, q_d[i], v_d[i], a_d[i], &a0);
            self.li_d[i] = d.li_m_i[i];
        }
        let mut eq = SVector::<f64, N>::zeros();
        // Descending i: the pass for joint i only writes bodies ≥ i, so the
        // desired-state values of its ancestors are still in place.
        for i in (0..N).rev() {
            let g = self.gamma[i];
            modified_forward_body(
                m,
                d,
                i,
                q[i],
                v[i],
                v_d[i] + g * e[i],
                a_d[i] + g * ed[i],
                &a0,
            );
            let end = m.subtree_end[i];
            for j in i + 1..end {
                modified_forward_body_at(m, d, j, self.li_d[j], v_d[j], v_d[j], a_d[j], &a0);
            }
            backward(m, d, i, end);
            // Row i of diag(armature)·a*_i: only joint i's own reference acceleration.
            eq[i] = d.tau[i] + m.armature[i] * (a_d[i] + g * ed[i]) + m.damping[i] * v[i];
        }
        let mut sw = self.gains.kd.component_mul(&s);
        if let Some(r) = &self.robust {
            for i in 0..N {
                sw[i] += r.k[i] * (s[i] / r.phi[i]).clamp(-1.0, 1.0);
            }
        }
        Ok(ControlOutput {
            tau: eq + sw,
            equivalent: eq,
            switching: sw,
            sliding: s,
        })
    }
}
