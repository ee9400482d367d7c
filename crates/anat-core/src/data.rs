//! Scratch buffers for the algorithms (Pinocchio's `Data`).

use crate::model::Model;
use crate::spatial::{Force, Inertia, Motion, Se3};
use nalgebra::{SMatrix, SVector, Vector6};

/// Every buffer the algorithms need, sized at compile time: creating a `Data` is
/// the only "allocation" there is, and it lives wherever the caller puts it.
///
/// Fields are public for reading results (`o_m_i`, `mass_matrix`, …); each
/// algorithm documents which fields it fills.
#[derive(Clone, Debug)]
pub struct Data<const N: usize> {
    /// Pose of body `i` in its parent body (`liMi`).
    pub li_m_i: [Se3; N],
    /// Pose of body `i` in the base frame (`oMi`).
    pub o_m_i: [Se3; N],
    /// Pose of the tip in the base frame.
    pub o_m_tip: Se3,
    /// Body twists, body frame.
    pub v: [Motion; N],
    /// Second velocity argument of the modified RNEA, body frame.
    pub w: [Motion; N],
    /// Body spatial accelerations, body frame.
    pub a: [Motion; N],
    /// Body wrenches, body frame.
    pub f: [Force; N],
    /// Composite rigid-body inertias (CRBA), body frame.
    pub y_crb: [Inertia; N],
    /// Articulated-body inertias (ABA), body frame, 6×6.
    pub y_a: [SMatrix<f64, 6, 6>; N],
    /// Articulated bias forces (ABA).
    pub p_a: [Vector6<f64>; N],
    /// `U = I_A S` (ABA).
    pub u_a: [Vector6<f64>; N],
    /// `1 / (Sᵀ I_A S)` (ABA).
    pub d_inv: [f64; N],
    /// `τ − Sᵀ p_A` (ABA).
    pub u: [f64; N],
    /// Joint torques/forces written by the inverse-dynamics algorithms.
    pub tau: SVector<f64, N>,
    /// Joint accelerations written by forward dynamics.
    pub ddq: SVector<f64, N>,
    /// Joint-space mass matrix (CRBA; both triangles filled).
    pub mass_matrix: SMatrix<f64, N, N>,
    /// Coriolis matrix (Christoffel-consistent).
    pub coriolis: SMatrix<f64, N, N>,
    /// Tip Jacobian 6×N, base axes at the tip origin, `[linear; angular]` rows.
    pub jacobian: SMatrix<f64, 6, N>,
}

impl<const N: usize> Data<N> {
    /// Buffers for `model` (all zero).
    pub fn new(_model: &Model<N>) -> Self {
        Self {
            li_m_i: [Se3::IDENTITY; N],
            o_m_i: [Se3::IDENTITY; N],
            o_m_tip: Se3::IDENTITY,
            v: [Motion::ZERO; N],
            w: [Motion::ZERO; N],
            a: [Motion::ZERO; N],
            f: [Force::ZERO; N],
            y_crb: [Inertia::ZERO; N],
            y_a: [SMatrix::zeros(); N],
            p_a: [Vector6::zeros(); N],
            u_a: [Vector6::zeros(); N],
            d_inv: [0.0; N],
            u: [0.0; N],
            tau: SVector::zeros(),
            ddq: SVector::zeros(),
            mass_matrix: SMatrix::zeros(),
            coriolis: SMatrix::zeros(),
            jacobian: SMatrix::zeros(),
        }
    }
}
