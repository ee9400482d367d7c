//! Joint friction: viscous `F q̇` (eq. 1) and Coulomb, kept apart from the
//! rigid-body terms so the controller and the simulator choose what they model.
//!
//! The model's friction is `F q̇ + F_c tanh(q̇ / v_eps)` with [`COULOMB_V_EPS`]:
//! the simulator's plant and the identification regressor use it as is. The
//! model-based control laws compensate it with [`compensation`]: viscous on the
//! measured velocity (eq. 24's `F_i q̇_i`), Coulomb on the *desired* velocity,
//! which is noise-free, so the compensation cannot chatter on sensor noise.

use crate::dof::{Dof, DofAlloc, VecD};
use crate::model::ModelOf;
use nalgebra::{DefaultAllocator, U1};

/// Viscous friction torque `F q̇` with `F` the URDF `<dynamics damping>`.
pub fn viscous<D: Dof>(model: &ModelOf<D>, v: &VecD<D>) -> VecD<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    model.damping.component_mul(v)
}

/// Velocity scale of the smooth Coulomb sign `tanh(q̇ / v_eps)` \[m/s or
/// rad/s\]: the default of [`crate::SimConfig::coulomb_v_eps`], of the
/// identification's Coulomb column and of the control laws' compensation.
pub const COULOMB_V_EPS: f64 = 1e-3;

/// The friction a model-based control law adds for joint `i`: viscous
/// `F_i q̇_i` on the measured velocity `v`, Coulomb `F_c,i tanh(q̇_d,i / v_eps)`
/// on the desired velocity `v_d` with `v_eps` = [`COULOMB_V_EPS`].
///
/// Why the desired velocity: the measured one is a filtered difference of
/// quantised positions (one count per control period is 0.16 rad/s on a
/// 40 000-count encoder at 1 kHz, 1 mm/s on the 1 µm lift: 160 and 1 times
/// `v_eps`), so while a joint is slow its sign follows the quantisation and
/// the Coulomb term would switch by up to `2 F_c` from one period to the next. `q̇_d` comes from the trajectory: its
/// Coulomb term is a feed-forward that changes sign once per reversal of the
/// desired motion, over `2 v_eps / |q̈_d|` seconds (a few ms on the
/// rectangle), whatever the sensing. Near a stop it fades with `q̇_d`, as the
/// plant's friction does with `q̇`.
#[inline]
pub fn compensation<D: Dof>(model: &ModelOf<D>, i: usize, v: f64, v_d: f64) -> f64
where
    DefaultAllocator: DofAlloc<D>,
{
    model.damping[i] * v + model.coulomb[i] * smooth_sign(v_d, COULOMB_V_EPS)
}

/// [`compensation`] for every joint.
pub fn compensation_all<D: Dof>(model: &ModelOf<D>, v: &VecD<D>, v_d: &VecD<D>) -> VecD<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    VecD::<D>::from_fn_generic(model.dim(), U1, |i, _| compensation(model, i, v[i], v_d[i]))
}

/// The smooth sign `tanh(q̇ / v_eps)` of [`coulomb_smooth`] (also the Coulomb
/// column of the identification regressor, so both use the same function).
#[inline]
pub fn smooth_sign(v: f64, v_eps: f64) -> f64 {
    libm::tanh(v / v_eps.max(f64::MIN_POSITIVE))
}

/// Smooth Coulomb friction `F_c tanh(q̇ / v_eps)`: continuous, so an RK4 step
/// stays accurate; `v_eps` \[rad/s\] sets the width of the transition.
pub fn coulomb_smooth<D: Dof>(model: &ModelOf<D>, v: &VecD<D>, v_eps: f64) -> VecD<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    VecD::<D>::from_fn_generic(model.dim(), U1, |i, _| {
        model.coulomb[i] * smooth_sign(v[i], v_eps)
    })
}

/// Stiction-aware Coulomb friction: while a joint is (nearly) at rest the
/// friction cancels the applied torque up to `F_c`; once moving it opposes motion.
/// `tau_other` is the torque the joint would feel without friction.
pub fn coulomb_stiction<D: Dof>(
    model: &ModelOf<D>,
    v: &VecD<D>,
    tau_other: &VecD<D>,
    v_stick: f64,
) -> VecD<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    VecD::<D>::from_fn_generic(model.dim(), U1, |i, _| {
        let fc = model.coulomb[i];
        if v[i].abs() < v_stick {
            tau_other[i].clamp(-fc, fc)
        } else {
            fc * v[i].signum()
        }
    })
}

/// Total friction torque of the simulator's plant: viscous + smooth Coulomb.
pub fn total<D: Dof>(model: &ModelOf<D>, v: &VecD<D>, v_eps: f64) -> VecD<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    viscous(model, v) + coulomb_smooth(model, v, v_eps)
}
