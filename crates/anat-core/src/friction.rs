//! Joint friction: viscous `F q̇` (eq. 1) and Coulomb, kept apart from the
//! rigid-body terms so the controller and the simulator choose what they model.

use crate::model::Model;
use nalgebra::SVector;

/// Viscous friction torque `F q̇` with `F` the URDF `<dynamics damping>`.
pub fn viscous<const N: usize>(model: &Model<N>, v: &SVector<f64, N>) -> SVector<f64, N> {
    model.damping.component_mul(v)
}

/// The smooth sign `tanh(q̇ / v_eps)` of [`coulomb_smooth`] (also the Coulomb
/// column of the identification regressor, so both use the same function).
#[inline]
pub fn smooth_sign(v: f64, v_eps: f64) -> f64 {
    libm::tanh(v / v_eps.max(f64::MIN_POSITIVE))
}

/// Smooth Coulomb friction `F_c tanh(q̇ / v_eps)`: continuous, so an RK4 step
/// stays accurate; `v_eps` \[rad/s\] sets the width of the transition.
pub fn coulomb_smooth<const N: usize>(
    model: &Model<N>,
    v: &SVector<f64, N>,
    v_eps: f64,
) -> SVector<f64, N> {
    SVector::from_fn(|i, _| model.coulomb[i] * smooth_sign(v[i], v_eps))
}

/// Stiction-aware Coulomb friction: while a joint is (nearly) at rest the
/// friction cancels the applied torque up to `F_c`; once moving it opposes motion.
/// `tau_other` is the torque the joint would feel without friction.
pub fn coulomb_stiction<const N: usize>(
    model: &Model<N>,
    v: &SVector<f64, N>,
    tau_other: &SVector<f64, N>,
    v_stick: f64,
) -> SVector<f64, N> {
    SVector::from_fn(|i, _| {
        let fc = model.coulomb[i];
        if v[i].abs() < v_stick {
            tau_other[i].clamp(-fc, fc)
        } else {
            fc * v[i].signum()
        }
    })
}

/// Total friction torque of the simulator's plant: viscous + smooth Coulomb.
pub fn total<const N: usize>(model: &Model<N>, v: &SVector<f64, N>, v_eps: f64) -> SVector<f64, N> {
    viscous(model, v) + coulomb_smooth(model, v, v_eps)
}
