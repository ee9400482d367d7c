//! Inverse kinematics: the paper's pseudo-inverse `q̇ = J⁺ ẋ`, `J⁺ = Jᵀ(JJᵀ)⁻¹`
//! (eq. 4), and the closed-loop, singularity-robust, posture-keeping IK a real
//! controller needs to turn `x_d(t)` into a consistent `(q_d, q̇_d, q̈_d)`.

use crate::data::Data;
use crate::error::{Error, Result};
use crate::kinematics::{forward_kinematics, jacobian_from_poses, jdot_qdot};
use crate::model::Model;
use crate::trajectory::WorkspaceSample;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// The paper's generalized inverse `J⁺ = Jᵀ(JJᵀ)⁻¹` (eq. 4) of a 3×N Jacobian.
/// Fails with [`Error::Singular`] when `JJᵀ` is not invertible.
pub fn pseudo_inverse<const N: usize>(j: &SMatrix<f64, 3, N>) -> Result<SMatrix<f64, N, 3>> {
    let jjt = j * j.transpose();
    let sigma = smallest_singular_value(&jjt);
    let inv = jjt
        .try_inverse()
        .filter(|_| sigma > 1e-12)
        .ok_or(Error::Singular {
            what: "J Jᵀ (eq. 4)",
            value: sigma,
        })?;
    Ok(j.transpose() * inv)
}

/// Damped least-squares inverse `Jᵀ(JJᵀ + λ²I)⁻¹`, with `λ² = λ_max²(1 − (σ/ε)²)`
/// when the smallest singular value σ of J falls below ε, else 0 (exactly eq. 4).
/// Returns the inverse, σ and λ.
pub fn damped_pseudo_inverse<const N: usize>(
    j: &SMatrix<f64, 3, N>,
    epsilon: f64,
    lambda_max: f64,
) -> Result<(SMatrix<f64, N, 3>, f64, f64)> {
    let jjt = j * j.transpose();
    let sigma = smallest_singular_value(&jjt);
    let lambda2 = if sigma < epsilon {
        lambda_max * lambda_max * (1.0 - (sigma / epsilon) * (sigma / epsilon))
    } else {
        0.0
    };
    let m = jjt + Matrix3::identity() * lambda2;
    let inv = m.cholesky().map(|c| c.inverse()).ok_or(Error::Singular {
        what: "J Jᵀ + λ² I",
        value: sigma,
    })?;
    Ok((j.transpose() * inv, sigma, libm::sqrt(lambda2)))
}

/// σ_min(J) from `JJᵀ` (3×3, symmetric).
fn smallest_singular_value(jjt: &Matrix3<f64>) -> f64 {
    let e = jjt.symmetric_eigenvalues();
    libm::sqrt(e.min().max(0.0))
}

/// Joint velocity `q̇ = J⁺ ẋ` of eq. (4) at `q`.
pub fn velocity_ik<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &SVector<f64, N>,
    xd: &Vector3<f64>,
) -> Result<SVector<f64, N>> {
    forward_kinematics(model, data, q);
    jacobian_from_poses(model, data)?;
    let j = data.jacobian.fixed_rows::<3>(0).into_owned();
    Ok(pseudo_inverse(&j)? * xd)
}

/// Gains of the closed-loop IK.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkConfig<const N: usize> {
    /// Task-space position gain \[1/s²\] (error dynamics ë + kd ė + kp e = 0).
    pub kp: f64,
    /// Task-space velocity gain \[1/s\].
    pub kd: f64,
    /// Singular-value threshold ε below which damping starts \[m\].
    pub epsilon: f64,
    /// Largest damping λ_max \[m\].
    pub lambda_max: f64,
    /// Null-space posture stiffness \[1/s²\]; 0 disables the posture term.
    pub k_null: f64,
    /// Null-space damping \[1/s\].
    pub d_null: f64,
    /// Rest posture the redundant joints are pulled towards.
    pub q_rest: SVector<f64, N>,
}

impl<const N: usize> IkConfig<N> {
    /// Defaults (ωn = 30 rad/s task error, ωn = 5 rad/s posture) around `q_rest`.
    pub fn new(q_rest: SVector<f64, N>) -> Self {
        Self {
            kp: 900.0,
            kd: 60.0,
            epsilon: 0.02,
            lambda_max: 0.05,
            k_null: 25.0,
            d_null: 10.0,
            q_rest,
        }
    }
}

/// A desired joint-space sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointSample<const N: usize> {
    /// q_d.
    pub q: SVector<f64, N>,
    /// q̇_d.
    pub v: SVector<f64, N>,
    /// q̈_d.
    pub a: SVector<f64, N>,
}

/// Diagnostics of the last IK step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct IkStatus {
    /// |x_d − FK(q_d)| \[m\].
    pub position_error: f64,
    /// Smallest singular value of J \[m\].
    pub sigma_min: f64,
    /// Damping used \[m\].
    pub lambda: f64,
}

/// Second-order closed-loop IK. It integrates
/// `q̈ = J⁺(ẍ_d + kd(ẋ_d − J q̇) + kp(x_d − x) − J̇q̇) + (I − J⁺J)(k_null(q_rest − q) − d_null q̇)`
/// so `q̈_d` is exactly the derivative of the `q̇_d` it reports, the task error
/// cannot drift, and repeated laps return the redundant joints to the same path.
/// Allocation-free.
#[derive(Clone, Debug)]
pub struct Ik<const N: usize> {
    cfg: IkConfig<N>,
    data: Data<N>,
    q: SVector<f64, N>,
    v: SVector<f64, N>,
    status: IkStatus,
}

impl<const N: usize> Ik<N> {
    /// Start at rest at `q0`.
    /// [`Error::NoTip`] for a model without a tip (the IK tracks the tip).
    pub fn new(model: &Model<N>, q0: SVector<f64, N>, cfg: IkConfig<N>) -> Result<Self> {
        model.require_tip()?;
        crate::error::check_finite("q0", q0.as_slice())?;
        crate::error::check_finite("q_rest", cfg.q_rest.as_slice())?;
        for (what, v) in [
            ("ik kp", cfg.kp),
            ("ik kd", cfg.kd),
            ("ik epsilon", cfg.epsilon),
            ("ik k_null", cfg.k_null),
            ("ik d_null", cfg.d_null),
            ("ik lambda_max", cfg.lambda_max),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::OutOfRange {
                    what,
                    value: v,
                    expected: "finite and >= 0",
                });
            }
        }
        Ok(Self {
            cfg,
            data: Data::new(model),
            q: q0,
            v: SVector::zeros(),
            status: IkStatus::default(),
        })
    }

    /// Restart at rest at `q0`.
    pub fn reset(&mut self, q0: SVector<f64, N>) {
        self.q = q0;
        self.v = SVector::zeros();
    }

    /// The configuration.
    pub fn config(&self) -> &IkConfig<N> {
        &self.cfg
    }

    /// Diagnostics of the last step.
    pub fn status(&self) -> IkStatus {
        self.status
    }

    /// The joint sample at the current time for the workspace sample `x`, then
    /// advance the internal state by `dt` \[s\].
    pub fn step(
        &mut self,
        model: &Model<N>,
        x: &WorkspaceSample,
        dt: f64,
    ) -> Result<JointSample<N>> {
        let (q, v) = (self.q, self.v);
        let jdqd = jdot_qdot(model, &mut self.data, &q, &v)?;
        jacobian_from_poses(model, &mut self.data)?;
        let j = self.data.jacobian.fixed_rows::<3>(0).into_owned();
        let pos = self.data.o_m_tip.trans;
        let (jp, sigma, lambda) = damped_pseudo_inverse(&j, self.cfg.epsilon, self.cfg.lambda_max)?;
        let e = x.x - pos;
        let ed = x.xd - j * v;
        let xdd_ref = x.xdd + ed * self.cfg.kd + e * self.cfg.kp - jdqd.fixed_rows::<3>(0);
        let mut a = jp * xdd_ref;
        if self.cfg.k_null > 0.0 || self.cfg.d_null > 0.0 {
            let z = (self.cfg.q_rest - q) * self.cfg.k_null - v * self.cfg.d_null;
            a += z - jp * (j * z);
        }
        if a.iter().any(|x| !x.is_finite()) {
            return Err(Error::Singular {
                what: "closed-loop IK",
                value: sigma,
            });
        }
        self.status = IkStatus {
            position_error: e.norm(),
            sigma_min: sigma,
            lambda,
        };
        self.q = q + v * dt + a * (0.5 * dt * dt);
        self.v = v + a * dt;
        Ok(JointSample { q, v, a })
    }
}
