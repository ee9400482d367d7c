//! The number of joints as a type: [`Const<N>`] (fixed at compile time, every
//! buffer on the stack) or, with the `alloc` feature, [`Dyn`] (fixed once at
//! load, every buffer on the heap). The algorithms are written once, generic
//! over [`Dof`]; the `Const` instances compile to the same code as before.
//!
//! ```
//! use anat_core::dof::{Dof, DofAlloc};
//! use anat_core::{DataOf, ModelOf};
//! use nalgebra::DefaultAllocator;
//! // One function for every DOF, fixed or dynamic.
//! fn total<D: Dof>(m: &ModelOf<D>) -> f64
//! where
//!     DefaultAllocator: DofAlloc<D>,
//! {
//!     m.total_mass()
//! }
//! ```

use core::fmt::Debug;
use core::ops::{Index, IndexMut};
use nalgebra::allocator::Allocator;
use nalgebra::{Const, Dim, U3, U6};

/// A joint count: nalgebra's [`Const<N>`] or (feature `alloc`) [`Dyn`].
pub trait Dof: Dim {
    /// One `T` per body: `[T; N]` for `Const<N>`, `Vec<T>` for `Dyn`.
    type Buf<T: Clone + Debug>: Clone
        + Debug
        + AsRef<[T]>
        + AsMut<[T]>
        + Index<usize, Output = T>
        + IndexMut<usize>;

    /// A buffer of `self.value()` elements, element `i` being `f(i)`.
    fn buf_from_fn<T: Clone + Debug>(self, f: impl FnMut(usize) -> T) -> Self::Buf<T>;
}

impl<const N: usize> Dof for Const<N> {
    type Buf<T: Clone + Debug> = [T; N];

    #[inline]
    fn buf_from_fn<T: Clone + Debug>(self, f: impl FnMut(usize) -> T) -> [T; N] {
        core::array::from_fn(f)
    }
}

#[cfg(feature = "alloc")]
pub use nalgebra::Dyn;

#[cfg(feature = "alloc")]
impl Dof for Dyn {
    type Buf<T: Clone + Debug> = alloc::vec::Vec<T>;

    fn buf_from_fn<T: Clone + Debug>(self, f: impl FnMut(usize) -> T) -> alloc::vec::Vec<T> {
        (0..self.0).map(f).collect()
    }
}

/// The storage every model and data buffer of `D` joints needs: vectors
/// (`D`), square matrices (`D×D`), Jacobians (`6×D`, `3×D`) and their
/// transposes. Implemented for every `D` nalgebra can allocate; write
/// `where DefaultAllocator: DofAlloc<D>` on code generic over [`Dof`].
pub trait DofAlloc<D: Dim>:
    Allocator<D> + Allocator<D, D> + Allocator<U6, D> + Allocator<U3, D> + Allocator<D, U3>
{
}

impl<D: Dim, A> DofAlloc<D> for A where
    A: Allocator<D> + Allocator<D, D> + Allocator<U6, D> + Allocator<U3, D> + Allocator<D, U3>
{
}

/// A joint-space vector (`SVector<f64, N>` for `Const<N>`).
pub type VecD<D> = nalgebra::OVector<f64, D>;
/// A joint-space square matrix (`SMatrix<f64, N, N>` for `Const<N>`).
pub type MatD<D> = nalgebra::OMatrix<f64, D, D>;
/// A 6×DOF Jacobian (`SMatrix<f64, 6, N>` for `Const<N>`).
pub type Mat6D<D> = nalgebra::OMatrix<f64, U6, D>;
/// A 3×DOF Jacobian (`SMatrix<f64, 3, N>` for `Const<N>`).
pub type Mat3D<D> = nalgebra::OMatrix<f64, U3, D>;
