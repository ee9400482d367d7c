//! Mass-matrix factorisation for users who want `B⁻¹`.

use crate::error::{Error, Result};
use nalgebra::{Cholesky, SMatrix, SVector};

/// Cholesky factor of a mass matrix (stack only, no allocation).
#[derive(Clone, Debug)]
pub struct MassFactor<const N: usize> {
    chol: Cholesky<f64, nalgebra::Const<N>>,
}

impl<const N: usize> MassFactor<N> {
    /// Factor `B = L Lᵀ`; fails if `B` is not positive definite.
    pub fn new(b: &SMatrix<f64, N, N>) -> Result<Self> {
        let pivot = (0..N).map(|i| b[(i, i)]).fold(f64::INFINITY, f64::min);
        Cholesky::new(*b)
            .map(|chol| Self { chol })
            .ok_or(Error::Singular {
                what: "mass matrix",
                value: pivot,
            })
    }
    /// Solve `B x = rhs`.
    pub fn solve(&self, rhs: &SVector<f64, N>) -> SVector<f64, N> {
        self.chol.solve(rhs)
    }
    /// `B⁻¹`.
    pub fn inverse(&self) -> SMatrix<f64, N, N> {
        self.chol.inverse()
    }
}
